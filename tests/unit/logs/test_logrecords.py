"""The typed JSON-lines records: written and read back alike, unknown fields kept, the agent's
untyped calls and the stub's truth dicts accepted, torn lines skipped."""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path

import pytest

from companion.flightlog import FlightLog, read_flight_log
from companion.vehicle.tlog import TlogWriter
from sim_vehicle_stub.truth import TruthLog, read_truth_log
from swarmcore.logrecords import (
    EndRecord,
    EventRecord,
    StartRecord,
    TickRecord,
    TruthRecord,
    encode,
    from_json,
    read_records,
    record_from_fields,
)
from swarmcore.logwriter import slow_opener

TRUTH = {
    "time_s": 1.5, "sysid": 2, "autopilot": "px4", "lat_deg": 42.0, "lon_deg": 12.0,
    "alt_m": 20.0, "north_m": 1.0, "east_m": 2.0, "down_m": -20.0, "vn_m_s": 0.0,
    "ve_m_s": 1.0, "vd_m_s": 0.0, "yaw_rad": 0.5, "mode": "OFFBOARD", "armed": True,
    "landed": False, "ready": True, "battery_remaining": 0.9, "battery_v": 16.1,
    "fence_breached": False, "commands_executed": 4,
}  # fmt: skip


def test_every_kind_round_trips_through_its_line() -> None:
    records = [
        StartRecord(sysid=1, mission_id="m", origin={"lat_deg": 42.0}, digest="ab", config={}),
        TickRecord(t_s=2.0, phase="patrol", pose=[1.0, 2.0, 20.0, 0.1], command=[1, 0, 0, 0]),
        EventRecord(t_s=3.0, what="phase_change", detail="inspect", previous="patrol"),
        EndRecord(t_s=4.0, reason="landed", counters={"ticks": 80}),
        TruthRecord(**TRUTH),  # type: ignore[arg-type]
    ]
    for record in records:
        line = encode(record)
        assert line.endswith(b"\n") and line.count(b"\n") == 1
        assert from_json(json.loads(line)) == record


def test_unknown_fields_travel_in_extra_and_come_back_top_level() -> None:
    record = record_from_fields("event", {"t_s": 1.0, "what": "x", "detail": 3, "new_field": 7})
    assert isinstance(record, EventRecord) and record.extra == {"new_field": 7}
    obj = json.loads(encode(record))
    assert obj["new_field"] == 7 and obj["kind"] == "event"
    assert "previous" not in obj and "reason" not in obj  # optional event fields left out
    assert from_json(obj) == record


def test_non_finite_floats_are_written_as_null() -> None:
    obj = json.loads(encode(TickRecord(t_s=1.0, phase="patrol", battery=math.nan)))
    assert obj["battery"] is None


def test_bad_kinds_and_missing_fields() -> None:
    with pytest.raises(ValueError, match="unknown log record kind"):
        record_from_fields("tic", {})
    with pytest.raises(TypeError):
        record_from_fields("tick", {"phase": "patrol"})  # no t_s
    assert from_json({"kind": "tick", "phase": "patrol"}) is None
    assert from_json({"kind": "nonsense"}) is None
    assert from_json({k: v for k, v in TRUTH.items()}, "truth") is not None  # no `kind`


def test_flight_log_keeps_the_agents_untyped_calls(tmp_path: Path) -> None:
    path = tmp_path / "logs" / "drone1.jsonl"
    log = FlightLog(path)
    log.write("start", sysid=1, mission_id="m", origin={}, digest="d", config={"a": 1})
    log.write("tick", t_s=0.05, phase="takeoff", pose=None, neighbours=[], compute_ms=0.2)
    log.write("event", t_s=0.1, what="control_lost", detail="HOLD", takeover=False)
    log.append(EndRecord(t_s=0.2, reason="landed", counters={}))
    log.close()
    assert log.records == 4 and log.dropped == 0
    kinds = [json.loads(line)["kind"] for line in path.read_text().splitlines()]
    assert kinds == ["start", "tick", "event", "end"]
    records = read_flight_log(path)
    assert [type(r) for r in records] == [StartRecord, TickRecord, EventRecord, EndRecord]
    event = records[2]
    assert isinstance(event, EventRecord) and event.takeover is False
    assert records[0].wall_s <= records[3].wall_s


def test_a_torn_last_line_is_skipped(tmp_path: Path) -> None:
    path = tmp_path / "drone1.jsonl"
    good = encode(EventRecord(t_s=1.0, what="vehicle", detail="ok"))
    path.write_bytes(good + good[:-9])
    assert len(read_records(path)) == 1
    assert read_records(tmp_path / "missing.jsonl") == []


def test_truth_log_writes_the_cores_dicts_typed_and_truncates(tmp_path: Path) -> None:
    path = tmp_path / "truth2.jsonl"
    path.write_text("old\n")
    log = TruthLog(path)
    log.write(TRUTH)
    log.write({**TRUTH, "time_s": 1.6})
    log.close()
    assert log.lines == 2
    raw = read_truth_log(path)
    assert [r["time_s"] for r in raw] == [1.5, 1.6] and raw[0]["kind"] == "truth"
    typed = read_records(path)
    assert all(isinstance(r, TruthRecord) for r in typed)


def test_tlog_tap_queues_and_close_writes_every_frame(tmp_path: Path) -> None:
    path = tmp_path / "drone1.tlog"
    tlog = TlogWriter(path, opener=slow_opener(0.01))
    for i in range(20):
        tlog.write_frame(bytes([0xFD, i]), 1000.0 + i)
    assert tlog.frames_written == 20 and tlog.frames_dropped == 0
    tlog.close()
    raw = path.read_bytes()
    assert len(raw) == 20 * 10
    assert struct.unpack(">Q", raw[10:18])[0] == int(1001.0 * 1e6) and raw[18:20] == b"\xfd\x01"

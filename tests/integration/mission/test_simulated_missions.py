"""The whole mission end to end: stub vehicles and companions as separate processes, MAVLink and
zenoh on loopback, planned by `groundstation plan`, judged from the stubs' truth logs and the
companions' flight logs (issue 6's acceptance scenarios)."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink import mavutil

from groundstation.report import write_report
from groundstation.runlogs import RunLogs
from groundstation.scenario import Fault, SimulationSpec
from groundstation.simulate import Simulation
from swarmcore.bus import BusConfig

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.timeout(600)]


def fly(tmp_path: Path, **spec: Any) -> tuple[dict[str, Any], Path]:
    out = tmp_path / "run"
    out.mkdir()
    sim = Simulation(SimulationSpec(speedup=5.0, timeout_s=400.0, **spec), out)
    summary = write_report(out, sim.run())
    return summary, out


def events(out: Path, sysid: int, what: str) -> list[dict[str, Any]]:
    records = [json.loads(line) for line in (out / "logs" / f"drone{sysid}.jsonl").open()]
    return [r for r in records if r.get("kind") == "event" and r.get("what") == what]


def phases(out: Path, sysid: int) -> list[tuple[str, str]]:
    return [(e["detail"], e["reason"]) for e in events(out, sysid, "phase_change")]


def end_record(out: Path, sysid: int) -> dict[str, Any]:
    records = [json.loads(line) for line in (out / "logs" / f"drone{sysid}.jsonl").open()]
    return next(r for r in reversed(records) if r.get("kind") == "end")


def bearings_deg(out: Path, t_s: float, centre: tuple[float, float]) -> list[float]:
    logs = RunLogs(out)
    result = []
    for track in logs.tracks.values():
        x = float(np.interp(t_s, track.t_s, track.xyz_m[:, 0]))
        y = float(np.interp(t_s, track.t_s, track.xyz_m[:, 1]))
        result.append(math.degrees(math.atan2(y - centre[1], x - centre[0])) % 360.0)
    return sorted(result)


def test_the_papers_scenario(tmp_path: Path) -> None:
    """The paper's mission, flown with `--secure` as a field deployment flies it: zenoh on TLS
    with mutual authentication and the swarm's access control, MAVLink signing between every
    companion and its stub (the plain mode flies in the other scenarios here and in tests/web)."""
    summary, out = fly(tmp_path, secure=True)
    assert summary["success"], summary["checks"]
    check_secure_run(out)
    [target] = summary["targets"]
    assert target["detecting_drone"] == 1
    assert target["detected_s"] < target["confirmed_s"] < target["identified_s"]
    assert target["error_m"] < 3.0
    # drone 1 orbited (Phase 2) then all three were on the ring (Phase 3)
    assert [p for p, _ in phases(out, 1)][:4] == ["takeoff", "patrol", "inspect", "identify"]
    for sysid in (2, 3):
        assert "identify" in [p for p, _ in phases(out, sysid)]
    # identified from spread angles: three bearings about 120 deg apart when identified
    b = bearings_deg(out, target["identified_s"] - 1.0, tuple(target["true_m"]))
    gaps = [(b[(i + 1) % 3] - b[i]) % 360.0 for i in range(3)]
    assert all(abs(g - 120.0) < 20.0 for g in gaps), gaps
    # the patrols finished, and everyone landed
    for sysid in (1, 2, 3):
        assert ("return", "patrol finished") in phases(out, sysid)
        assert summary["final_states"][str(sysid)]["landed"] is True
    assert summary["min_pair_distance_m"]["whole_mission"] >= summary["separation_bound_m"]
    assert summary["min_pair_distance_m"]["source"] == "stub truth logs"
    assert summary["coverage_fraction"] > 0.99
    for name in ("fig3_trajectories.png", "fig4_distances.png", "fig5_controls.png"):
        assert (out / "figures" / name).stat().st_size > 10_000
    # issue 15: the plan's energy estimate beside the stub's battery (10 Ah profile)
    for sysid, energy in summary["energy"].items():
        planned, flown = energy["planned"], energy["flown"]
        assert planned["fits"], sysid
        assert flown["charge_mah"] <= planned["charge_mah"], (sysid, energy)
        assert flown["mean_current_a"] == pytest.approx(planned["mean_current_a"], rel=0.1)
    # issue 15: the recruits fly straight and smoothly to the ring; the patrol keeps to its lanes
    quality = summary["flight_quality"]
    assert quality["phase3_duration_s"] < 111.0, quality
    for sysid, leg in quality["approach"].items():
        assert leg["path_ratio"] <= 1.2, (sysid, leg)
        assert leg["oscillation_pp_m"] < 0.5, (sysid, leg)
        assert leg["max_outside_area_m"] < 1.0, (sysid, leg)
    for sysid, error in quality["patrol_tracking_error_m"].items():
        assert error["p95"] < 1.5, (sysid, error)


TEAMMATE_REFUSALS = {"no_trusted_key", "unsigned", "malformed_signature", "bad_signature",
                     "outside_window", "replayed"}


def check_secure_run(out: Path) -> None:
    """What `simulate --secure` promises: every companion's bus on tls/127.0.0.1 with the access
    control, the run's TLS and MAVLink keys 0600, every MAVLink 2 frame of each companion's link
    signed, and no teammate message refused anywhere (each came tagged by its sender)."""
    for sysid in (1, 2, 3):
        bus = BusConfig.from_file(out / "bus" / f"drone{sysid}.yaml")
        assert bus.tls is not None and bus.access_control is not None
        assert all(e.startswith("tls/127.0.0.1:") for e in [*bus.listen, *bus.connect])
        assert bus.tls.certificate == out / "tls" / f"drone{sysid}.crt"
        assert os.stat(out / "tls" / f"drone{sysid}.key").st_mode & 0o777 == 0o600
        signed, unsigned = mavlink2_frames(out / "logs" / f"drone{sysid}.tlog")
        assert signed > 100 and unsigned == 0, (sysid, signed, unsigned)
        drops = end_record(out, sysid)["comms_drops"]
        assert not {k: v for k, v in drops.items() if k in TEAMMATE_REFUSALS}, (sysid, drops)
    assert os.stat(out / "keys" / "mavlink.key").st_mode & 0o777 == 0o600


def mavlink2_frames(tlog: Path) -> tuple[int, int]:
    """(signed, unsigned) MAVLink 2 frames in a .tlog, by their header's incompat flags."""
    log = mavutil.mavlink_connection(str(tlog))
    signed = unsigned = 0
    try:
        while (message := log.recv_msg()) is not None:
            frame = message.get_msgbuf()
            if frame[:1] == b"\xfd":
                is_signed = bool(frame[2] & 0x01)
                signed, unsigned = signed + is_signed, unsigned + (not is_signed)
    finally:
        log.close()
    return signed, unsigned


def test_six_drones_two_targets_and_a_malformed_message_burst(tmp_path: Path) -> None:
    summary, out = fly(
        tmp_path,
        drones=6,
        targets=[(50.0, 60.0), (450.0, 150.0)],
        recruit_distance_m=250.0,
        faults=[Fault.parse("garbage@60")],
        autopilot="mixed",  # odd drones PX4, even ArduPilot, homes 950 m above sea level
    )
    assert summary["checks"]["patrol_height_within_1_m"], summary["patrol_height_m"]
    identified = [t for t in summary["targets"] if t["identified_s"] is not None]
    assert sorted(t["true_name"] for t in identified) == ["target-1", "target-2"]
    assert all(t["error_m"] < 3.0 for t in identified)
    assert summary["checks"]["all_surviving_drones_landed"]
    assert summary["min_pair_distance_m"]["whole_mission"] >= summary["separation_bound_m"]
    dropped = sum(sum(end_record(out, s)["comms_drops"].values()) for s in range(1, 7))
    assert dropped > 0  # the burst was dropped and counted, and the mission flew on


def test_a_false_positive_is_dismissed_and_a_stalled_companion_takes_control_back(
    tmp_path: Path,
) -> None:
    summary, out = fly(
        tmp_path, targets=[], decoys=[(300.0, 50.0)], faults=[Fault.parse("stall-companion:3@60")]
    )
    [suspect] = summary["targets"]
    assert suspect["detecting_drone"] == 2
    assert suspect["dismissed_s"] is not None and suspect["confirmed_s"] is None
    drone2 = phases(out, 2)
    inspect = [p for p, _ in drone2].index("inspect")
    assert drone2[inspect + 1][0] == "patrol" and "dismissed" in drone2[inspect + 1][1]
    assert ("return", "patrol finished") in drone2
    # the stall tripped the autopilot's failsafe hold (deploy/'s COM_OBL_RC_ACT Hold); the
    # companion took the vehicle back. Frozen for 7.5 s of vehicle time, the companion also
    # finds its heartbeat watch expired when it wakes: the hold is then "after the link outage".
    control = [str(e["detail"]) for e in events(out, 3, "control")]
    assert any(c.startswith("failsafe hold after") for c in control), control
    assert any(c.endswith("taking control (failsafe)") for c in control), control
    assert ("return", "patrol finished") in phases(out, 3)
    assert summary["checks"]["all_surviving_drones_landed"]
    assert summary["coverage_fraction"] > 0.99


def test_a_killed_companion_and_a_killed_vehicle(tmp_path: Path) -> None:
    summary, out = fly(
        tmp_path,
        targets=[],
        faults=[Fault.parse("kill-companion:2@40"), Fault.parse("kill-stub:3@60")],
    )
    finals = summary["final_states"]
    assert finals["1"]["landed"] is True and finals["1"]["companion_end"] == "landed"
    # drone 2's vehicle failed safe on its own: PX4 holds when the setpoints stop (deploy/'s
    # COM_OBL_RC_ACT Hold; its default, without RC, is RTL)
    assert finals["2"]["mode"] == "AUTO.LOITER" and finals["2"]["armed"] is True
    assert finals["2"]["companion_end"].startswith("no end record")
    # drone 3's companion gave up on its vanished vehicle
    assert end_record(out, 3)["reason"] == "vehicle link lost"
    # the others carried on, and the summary says what stayed uncovered
    assert summary["coverage_by_region"]["1"] > 0.99
    assert summary["coverage_by_region"]["2"] < 0.9
    assert summary["uncovered_area_m2"] > 2000.0
    lost = {e["detail"] for e in events(out, 1, "teammate_lost")}
    assert "drone 2" in lost

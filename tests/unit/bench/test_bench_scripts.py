"""Smoke tests of bench/bench_agent.py and bench/bench_swarm.py: options, statistics, log
reading, and one tiny real latency case (two probe processes for a few seconds)."""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import sys
from pathlib import Path
from types import ModuleType

import pytest

BENCH = Path(__file__).resolve().parents[3] / "bench"


def _load(name: str) -> ModuleType:
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, BENCH / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def ba() -> ModuleType:
    return _load("bench_agent")


@pytest.fixture(scope="module")
def bs(ba: ModuleType) -> ModuleType:
    return _load("bench_swarm")


def test_agent_options(ba: ModuleType) -> None:
    args = ba.resolve(ba.build_parser().parse_args(["--quick"]))
    assert args.loads == [0, 2] and args.window_s == 25.0 and args.probe_loads == [0]
    args = ba.resolve(ba.build_parser().parse_args(["--loads", "1,3", "--window-s", "40"]))
    assert args.loads == [1, 3] and args.window_s == 40.0 and args.probes == [2, 3]
    with pytest.raises(SystemExit):
        ba.build_parser().parse_args(["--loads", "a,b"])


def test_swarm_options(bs: ModuleType) -> None:
    args = bs.resolve(bs.build_parser().parse_args([]))
    assert [(c.drones, c.topology) for c in args.cases] == [
        (5, "mesh"),
        (10, "mesh"),
        (20, "mesh"),
        (20, "router"),
        (50, "router"),
    ]
    assert args.speedups == [10.0, 20.0, 30.0, 40.0] and args.window_s == 90.0
    args = bs.resolve(bs.build_parser().parse_args(["--quick", "--speedups", "5,10"]))
    assert args.speedups == [5.0, 10.0] and args.window_s == 30.0
    assert bs.Case.parse("7") == bs.Case(7, "mesh")
    for bad in ("0:mesh", "51:router", "3:star", "x"):
        with pytest.raises(argparse.ArgumentTypeError):
            bs.Case.parse(bad)


def test_interval_stats(ba: ModuleType) -> None:
    stamps = [0.05 * i for i in range(101)]
    stamps[50:] = [t + 0.2 for t in stamps[50:]]  # one interval of 250 ms
    s = ba.interval_stats(stamps, 0.05)
    assert s["n"] == 100 and s["median_ms"] == pytest.approx(50.0)
    assert s["max_ms"] == pytest.approx(250.0) and s["late_share"] == pytest.approx(0.01)
    assert math.isnan(ba.interval_stats([1.0], 0.05)["median_ms"])
    lat = ba.latency_stats([0.001, 0.002, 0.003])
    assert lat["n"] == 3 and lat["median_ms"] == pytest.approx(2.0)


def test_setpoint_stamps_from_a_tlog(ba: ModuleType, tmp_path: Path) -> None:
    from companion.vehicle.tlog import TlogWriter
    from swarmcore.mavlink.codec import new_codec

    codec = new_codec(255, 190)
    path = tmp_path / "drone1.tlog"
    tlog = TlogWriter(path)
    for i in range(5):
        sp = codec.set_position_target_local_ned_encode(
            i, 1, 1, 1, 1479, 0, 0, 0, 1.0, 0, 0, 0, 0, 0, 0, 0
        )
        tlog.write_frame(bytes(sp.pack(codec)), 1000.0 + 0.05 * i)
        hb = codec.heartbeat_encode(6, 8, 0, 0, 4)
        tlog.write_frame(bytes(hb.pack(codec)), 1000.0 + 0.05 * i + 0.01)
    tlog.close()
    stamps = ba.setpoint_stamps(path)
    assert stamps == pytest.approx([1000.0 + 0.05 * i for i in range(5)], abs=1e-5)
    assert ba.setpoint_stamps(tmp_path / "missing.tlog") == []


def _write_jsonl(path: Path, records: list[dict]) -> None:
    path.write_text("".join(json.dumps(r) + "\n" for r in records))


def test_swarm_analysis_of_logs(bs: ModuleType, tmp_path: Path) -> None:
    logs = tmp_path / "logs"
    logs.mkdir()
    for sysid in (1, 2):
        ticks = [
            {
                "kind": "tick",
                "wall_s": 100.0 + 0.05 * i + 0.01 * sysid,
                "neighbours": [[3 - sysid, 0, 0, 20]] if i % 10 else [],
            }
            for i in range(400)
        ]
        end = {"kind": "end", "wall_s": 121.0, "counters": {"ticks": 400, "late_ticks": 4}}
        _write_jsonl(
            logs / f"drone{sysid}.jsonl",
            [
                *ticks,
                end,
            ],
        )
    result = bs.SwarmResult(bs.Case(2, "mesh"))
    bs.analyse(result, tmp_path, None, [], read_tlogs=False)
    assert result.ticking == 2 and result.cnt_late.startswith("8/800")
    assert result.ticks["median_ms"] == pytest.approx(50.0)
    assert result.rate_median_hz == pytest.approx(20.0, rel=0.05)
    assert result.fresh_mean == pytest.approx(0.9, abs=0.02)
    assert "| 2 | mesh |" in bs.swarm_table([result])


def test_collect_probes_window(ba: ModuleType, tmp_path: Path) -> None:
    files = []
    for me, other in ((1, 2), (2, 1)):
        samples = [[10.0 + 0.1 * i, other, 0.001] for i in range(100)]
        samples.append([11.5, other, 1.0])  # inside the window
        samples.append([10.2, other, 5.0])  # before everyone heard everyone + 1 s: left out
        f = tmp_path / f"p{me}.json"
        f.write_text(
            json.dumps(
                {
                    "samples": samples,
                    "all_heard_s": 10.0 + 0.1 * me,
                    "missing": [],
                    "zenoh_peers": 1,
                }
            )
        )
        files.append(f)
    latencies, info = ba.collect_probes(files)
    assert 5.0 not in latencies and 1.0 in latencies and info["zenoh_peers"] == [1, 1]


@pytest.mark.slow
def test_tiny_probe_case(ba: ModuleType, tmp_path: Path) -> None:
    result = ba.run_probe_case(2, 0, 2.0, tmp_path, startup_s=8.0)
    assert result.note == "" and result.latency["n"] > 0
    assert 0.0 < result.latency["median_ms"] < 1000.0


def test_cpu_sampler_window(ba: ModuleType) -> None:
    sampler = ba.CpuSampler()
    sampler.samples = [
        (0.0, {1: ("companion", 0.0), 2: ("stub", 1.0)}),
        (1.0, {1: ("companion", 0.5), 2: ("stub", 1.2)}),
        (2.0, {1: ("companion", 1.0), 3: ("stub", 0.0)}),  # stub 2 ended, stub 3 started
        (3.0, {1: ("companion", 1.5), 3: ("stub", 0.3)}),
    ]
    cores = sampler.cores(0.0, 3.0)
    assert cores["companion"] == pytest.approx(0.5)
    assert cores["stub"] == pytest.approx((0.2 + 0.3) / 3.0)
    assert sampler.cores(5.0, 6.0) == {}


def test_agent_auth_cost_part(ba: ModuleType) -> None:
    rows = ba.run_auth_cost([3, 5], 50, 0.07)
    assert [r["drones"] for r in rows] == [3, 5]
    for r in rows:
        assert r["attachment_bytes"] == 1 + 17 * r["drones"]  # the other drones and the GS
        assert r["checks_per_s"] == (r["drones"] - 1) * 10
        assert r["tag_us"] > 0 and r["check_us"] > 0 and r["ed25519_verify_us"] > 0
    table = ba.auth_table(rows, 0.07).splitlines()
    assert len(table) == 4 and table[2].startswith("| 3 | ")
    mav = ba.run_mavlink_signing_cost(50, 0.07)
    assert mav["frame_bytes"] > 13 and mav["check_us"] > 0
    assert ba.build_parser().parse_args(["--auth-only"]).auth_only

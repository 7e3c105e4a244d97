"""`groundstation simulate --secure`: the paper's mission with zenoh on TLS with mutual
authentication and the swarm's access control, signed plans and commands, and MAVLink signing
between every companion and its stub, end to end on loopback."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from pymavlink import mavutil

from groundstation.report import write_report
from groundstation.scenario import SimulationSpec
from groundstation.simulate import Simulation
from swarmcore.bus import BusConfig
from tests.integration.mission.test_simulated_missions import end_record

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.timeout(600)]


def test_the_papers_scenario_secure(tmp_path: Path) -> None:
    out = tmp_path / "run"
    out.mkdir()
    sim = Simulation(SimulationSpec(speedup=5.0, timeout_s=400.0, secure=True), out)
    summary = write_report(out, sim.run())
    assert summary["success"], summary["checks"]
    for name in ("fig3_trajectories.png", "fig4_distances.png", "fig5_controls.png"):
        assert (out / "figures" / name).stat().st_size > 10_000, name
    for sysid in (1, 2, 3):  # every teammate's state and alert came tagged: nothing refused
        end = end_record(out, sysid)
        refused = {k: v for k, v in end["comms_drops"].items() if k in TEAMMATE_REASONS}
        assert refused == {}, (sysid, refused)
    for sysid in (1, 2, 3):
        bus = BusConfig.from_file(out / "bus" / f"drone{sysid}.yaml")
        assert bus.tls is not None and bus.access_control is not None
        assert all(e.startswith("tls/127.0.0.1:") for e in [*bus.listen, *bus.connect])
        assert bus.tls.certificate == out / "tls" / f"drone{sysid}.crt"
        assert os.stat(out / "tls" / f"drone{sysid}.key").st_mode & 0o777 == 0o600
    assert os.stat(out / "keys" / "mavlink.key").st_mode & 0o777 == 0o600
    for sysid in (1, 2, 3):  # the companion's MAVLink both ways, all of it signed
        signed, unsigned = mavlink2_frames(out / "logs" / f"drone{sysid}.tlog")
        assert signed > 100 and unsigned == 0, (sysid, signed, unsigned)


TEAMMATE_REASONS = {"no_trusted_key", "unsigned", "malformed_signature", "bad_signature",
                    "outside_window", "replayed"}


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

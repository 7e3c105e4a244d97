"""Stub vehicles and companions as real processes over real sockets on loopback, for tests.

    swarm = Swarm(tmp_path, plan_dir, [Drone(1, "px4"), Drone(2, "ardupilot", home_up_m=15)])
    swarm.start_stubs(); swarm.start_companions()
    swarm.wait_until("patrol", lambda: swarm.phase(1) == "patrol")
    assert swarm.companion_exit(1) == 0
    swarm.group.stop_all()

Each stub flies with the failsafe parameters deploy/ sets on a real drone (PX4: an offboard loss
holds, COM_OBL_RC_ACT 5) unless `Drone(deploy_params=False)` asks for the autopilot's defaults.
Each stub is launched at its drone's plan start point, `home_up_m` above the plan's ground (its
`--home` altitude is above mean sea level, as real autopilots report it). PX4 stubs speak
`udpout` to a companion's `udpin`, ArduPilot stubs serve `tcpin` as ArduPilot SITL does. The
companions see each other over zenoh on tcp/127.0.0.1 (no multicast).
"""

from __future__ import annotations

import contextlib
import socket
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from groundstation.processes import ProcessGroup, free_port
from groundstation.scenario import VEHICLE_PARAMS
from swarmcore.geodesy import LocalTangentPlane
from swarmcore.logrecords import read_jsonl
from swarmcore.plan import load_plan
from tests.support.keys import node_key_args
from tests.support.stubs import stub_argv
from tests.support.waits import wait_until

__all__ = ["Drone", "Swarm", "read_jsonl", "wait_until"]


def deploy_param_args(autopilot: str) -> list[str]:
    """`--param NAME=VALUE` for what deploy/ sets on a real drone (as `simulate` flies them)."""
    return [a for n, v in VEHICLE_PARAMS[autopilot].items() for a in ("--param", f"{n}={v:g}")]


@dataclass
class Drone:
    sysid: int
    autopilot: str = "px4"
    home_up_m: float = 0.0  # home above the plan's ground
    home_xy_m: tuple[float, float] | None = None  # default: the plan's start point
    stub_args: list[str] = field(default_factory=list)
    deploy_params: bool = True  # the failsafe parameters deploy/ sets (PX4: offboard loss -> Hold)
    companion_args: list[str] = field(default_factory=list)
    stub_link: str = ""
    companion_link: str = ""
    gcs_port: int = 0


class Swarm:
    """Stubs and companions for `drones`, flying the plan in `plan_dir`, logs in tmp/logs."""

    def __init__(self, tmp_path: Path, plan_dir: Path, drones: list[Drone],
                 speedup: float = 5.0) -> None:
        self.logs = tmp_path / "logs"
        self.logs.mkdir(exist_ok=True)
        self.group = ProcessGroup(self.logs)
        self.plan_dir = plan_dir
        self.plan = load_plan(plan_dir / "plan.yaml")
        self.speedup = speedup
        self.drones = {d.sysid: d for d in drones}
        self.zenoh_ports = {d.sysid: free_port(socket.SOCK_STREAM) for d in drones}
        for d in drones:
            if d.autopilot == "px4":
                port = free_port()
                d.stub_link = f"udpout:127.0.0.1:{port}"
                d.companion_link = f"udpin:127.0.0.1:{port}"
            else:
                port = free_port(socket.SOCK_STREAM)
                d.stub_link, d.companion_link = f"tcpin:127.0.0.1:{port}", f"tcp:127.0.0.1:{port}"

    def home_of(self, drone: Drone) -> str:
        x_m, y_m = drone.home_xy_m or self.plan.drone(drone.sysid).start_m
        home = LocalTangentPlane(self.plan.origin.to_geopoint()).to_geodetic(
            x_m, y_m, drone.home_up_m
        )
        return f"{home.lat_deg:.8f},{home.lon_deg:.8f},{home.alt_m:.3f}"

    def start_stubs(self, *extra: str) -> None:
        for d in self.drones.values():
            self.start_stub(d.sysid, *extra)

    def start_stub(self, sysid: int, *extra: str) -> None:
        d = self.drones[sysid]
        self.group.start(f"stub{sysid}", stub_argv(
            link=d.stub_link, autopilot=d.autopilot, home=self.home_of(d), sysid=sysid,
            speedup=self.speedup,
            extra=["--truth-log", str(self.logs / f"truth{sysid}.jsonl"),
                   *(deploy_param_args(d.autopilot) if d.deploy_params else []),
                   *d.stub_args, *extra],
        ))

    def start_companions(self, *extra: str) -> None:
        for d in self.drones.values():
            self.start_companion(d.sysid, *extra)

    def start_companion(self, sysid: int, *extra: str) -> None:
        d = self.drones[sysid]
        connect = [f"tcp/127.0.0.1:{p}" for s, p in self.zenoh_ports.items() if s < sysid]
        self.group.start(f"companion{sysid}", [
            sys.executable, "-m", "companion.cli", "--sysid", str(sysid),
            "--link", d.companion_link, "--plan", str(self.plan_dir),
            "--log-dir", str(self.logs),
            *node_key_args(self.plan_dir.parent, sysid),
            "--listen", f"tcp/127.0.0.1:{self.zenoh_ports[sysid]}",
            *[arg for c in connect for arg in ("--connect", c)],
            *d.companion_args, *extra,
        ])

    # -- what the logs say ---------------------------------------------------------------------
    def truth(self, sysid: int) -> list[dict[str, Any]]:
        return read_jsonl(self.logs / f"truth{sysid}.jsonl")

    def flight_log(self, sysid: int) -> list[dict[str, Any]]:
        return read_jsonl(self.logs / f"drone{sysid}.jsonl")

    def phase(self, sysid: int) -> str | None:
        ticks = [r for r in self.flight_log(sysid) if r.get("kind") == "tick"]
        return ticks[-1]["phase"] if ticks else None

    def phases(self, sysid: int) -> list[str]:
        return [r["detail"] for r in self.flight_log(sysid)
                if r.get("kind") == "event" and r.get("what") == "phase_change"]

    def events(self, sysid: int, what: str) -> list[dict[str, Any]]:
        return [r for r in self.flight_log(sysid)
                if r.get("kind") == "event" and r.get("what") == what]

    def dead(self) -> str | None:
        """The first stub that is no longer running (a companion may end by itself)."""
        for name, child in self.group.children.items():
            if name.startswith("stub") and not child.running:
                return name
        return None

    def wait_until(self, what: str, condition: Callable[[], bool], timeout_s: float = 90.0) -> None:
        wait_until(what, condition, timeout_s, self.dead)

    def companion_exit(self, sysid: int, timeout_s: float = 150.0) -> int:
        return self.group.children[f"companion{sysid}"].process.wait(timeout=timeout_s)

    def companion_output(self, sysid: int) -> str:
        return (self.logs / f"companion{sysid}.log").read_text(errors="replace")


@contextlib.contextmanager
def solo_swarms(
    tmp_path: Path, plan_dir: Path, speedup: float
) -> Iterator[Callable[..., Swarm]]:
    """`make(autopilot, **drone)`: one-drone swarms flying `plan_dir`, all stopped at the end."""
    swarms: list[Swarm] = []

    def make(autopilot: str, **drone: Any) -> Swarm:
        swarm = Swarm(tmp_path, plan_dir, [Drone(1, autopilot, **drone)], speedup=speedup)
        swarms.append(swarm)
        return swarm

    try:
        yield make
    finally:
        for swarm in swarms:
            swarm.group.stop_all()

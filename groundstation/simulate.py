"""`groundstation simulate`: the SAR mission of the paper, end to end, on loopback.

    groundstation simulate --scenario paper --out run/

1. writes the area (the paper's: one 200 m x 100 m sub-region per drone) and the detector
   scenario (targets) into `run/`, and plans it with `groundstation plan` (`run/plan/`);
2. starts one `sim_vehicle_stub` per drone (each at its own home, its start point) and one
   `companion` per drone, all as separate processes: MAVLink on 127.0.0.1, zenoh peers on
   tcp/127.0.0.1 with multicast scouting off, every companion connected to every other;
   hands each companion its plan over zenoh (`groundstation.distribute`, acknowledged by
   digest), signed with a key pair made for the run in `run/keys/` (swarmcore.auth), which
   each companion pins with its plan;
3. watches the swarm over zenoh (this process is a peer too), injects the faults asked for,
   and waits until every companion has ended (landed, killed, or the time limit);
4. stops every process it started (also on Ctrl-C or a failure), then writes the figures and
   `run/summary.json` (`groundstation.report`).

With `--secure`, every zenoh session (the companions' and this process's) is on TLS
(tls/127.0.0.1) with mutual authentication and the swarm's access control, under a CA and
certificates made for the run in `run/tls/`, and each companion signs its MAVLink to its stub
with a key made for the run (`groundstation.secure_sim`).

Times given in a scenario (fault times) are mission seconds, i.e. simulated seconds since launch.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import random
import shutil
import signal
import socket
import sys
import time
from pathlib import Path
from typing import Any

import yaml

from groundstation.distribute import distribute, with_node_keys
from groundstation.outdirs import RUN_MARKER, mark, may_replace
from groundstation.planning.energy import load_profile
from groundstation.processes import ProcessGroup, free_ports
from groundstation.scenario import (
    DEFAULT_LAUNCH_DISTANCE_M,
    PAPER_GROUND_ALT_M,
    PAPER_ORIGIN,
    PAPER_TARGET_M,
    SIM_VEHICLE,
    STALL_WALL_S,
    VEHICLE_PARAMS,
    Fault,
    SimulationSpec,
    numbers,
    paper_area_geojson,
    points,
)
from groundstation.secure_sim import SecureRun
from swarmcore.auth import Signer, generate_key_pair
from swarmcore.bus import Bus, BusConfig, QueueMode
from swarmcore.errors import ConfigError
from swarmcore.geodesy import LocalTangentPlane
from swarmcore.nodeauth import CheckedDecoder, ground_station_auth, node_key_name
from swarmcore.plan import Plan, load_plan
from swarmcore.wire import Channel, Keys

logger = logging.getLogger(__name__)

SIMULATE = "groundstation simulate"
__all__ = ["RUN_MARKER", "Simulation", "prepare_run_dir"]

def _python_m(module: str, *args: str) -> list[str]:
    return [sys.executable, "-m", module, *args]


class Simulation:
    def __init__(self, spec: SimulationSpec, out: Path) -> None:
        self.spec = spec
        self.out = out
        self.logs = out / "logs"
        self.faults_done: list[dict[str, Any]] = []
        self.t0_wall_s = 0.0
        self.companion_exit: dict[int, int | None] = {}
        self.distribution: dict[str, Any] = {}

    # ------------------------------------------------------------------ set-up
    def prepare(self) -> Path:
        spec, out = self.spec, self.out
        self.logs.mkdir(parents=True)
        area = spec.area
        origin_args: list[str] = []
        if area is None:
            area = out / "area.geojson"
            layout = paper_area_geojson(spec.drones, launch_distance_m=spec.launch_distance_m)
            area.write_text(json.dumps(layout, indent=1))
            origin_args = ["--origin", f"{PAPER_ORIGIN.lat_deg},{PAPER_ORIGIN.lon_deg}"]
        scenario = {
            "seed": spec.seed,
            "targets": [
                {"name": f"target-{i + 1}", "x_m": x, "y_m": y}
                for i, (x, y) in enumerate(spec.targets)
            ],
            "decoys": [
                {"name": f"decoy-{i + 1}", "x_m": x, "y_m": y, "max_detections": 12}
                for i, (x, y) in enumerate(spec.decoys)
            ],
            "false_positive_rate": spec.false_positive_rate,
        }
        (out / "scenario.yaml").write_text(yaml.safe_dump(scenario, sort_keys=False))
        profile = out / "vehicle.yaml"
        profile.write_text(yaml.safe_dump(spec.vehicle.model_dump(mode="json"), sort_keys=False))
        plan_dir = out / "plan"
        argv = _python_m(
            "groundstation.cli",
            "plan",
            "--area",
            str(area),
            "--drones",
            str(spec.drones),
            "--out",
            str(plan_dir),
            "--mission-id",
            spec.name,
            "--recruit-distance",
            str(spec.recruit_distance_m),
            "--vehicle-profile",
            str(profile),
            "--quiet",
            *origin_args,
            *([] if spec.ground_alt_m is None else ["--ground-alt-m", str(spec.ground_alt_m)]),
        )
        import subprocess

        result = subprocess.run(argv, capture_output=True, text=True, timeout=300, check=False)
        if result.returncode != 0:
            raise ConfigError(f"planning failed: {result.stderr.strip().splitlines()[-1:]}")
        for line in result.stderr.splitlines():
            if "warning:" in line:  # e.g. a flight that does not fit the battery
                print(line, file=sys.stderr)
        generate_key_pair(out / "keys")  # this run's ground station key (swarmcore.auth)
        return plan_dir

    def _autopilot(self, sysid: int) -> str:
        if self.spec.autopilot == "mixed":
            return "px4" if sysid % 2 else "ardupilot"
        return self.spec.autopilot

    # ------------------------------------------------------------------ run
    def run(self) -> dict[str, Any]:
        plan_dir = self.prepare()
        plan, _ = with_node_keys(load_plan(plan_dir / "plan.yaml"), self.out / "keys")
        for sysid in sorted(plan.drones):
            energy = plan.drone(sysid).energy
            if energy is not None:
                print(
                    f"simulate: drone {sysid} planned {energy.flight_time_s / 60:.1f} min "
                    f"(+{energy.event_time_s / 60:.1f} for a target), "
                    f"{energy.battery_share:.0%} of {self.spec.vehicle.capacity_mah:g} mAh"
                    f"{'' if energy.fits else ': does NOT fit with the reserve'}",
                    flush=True,
                )
        plane = LocalTangentPlane(plan.origin.to_geopoint())
        sysids = sorted(plan.drones)
        mav_ports = free_ports(len(sysids), socket.SOCK_DGRAM)
        tcp_ports = free_ports(len(sysids) + len(sysids) + 1, socket.SOCK_STREAM)
        zenoh_ports = dict(zip(sysids, tcp_ports[: len(sysids)], strict=True))
        ardu_ports = dict(zip(sysids, tcp_ports[len(sysids) : 2 * len(sysids)], strict=True))
        gs_port = tcp_ports[-1]
        spec = self.spec
        security = SecureRun.prepare(self.out, plan.mission_id, sysids) if spec.secure else None
        with ProcessGroup(self.logs) as group:
            self.t0_wall_s = time.time()
            for sysid, mav_port in zip(sysids, mav_ports, strict=True):
                start = plan.drone(sysid).start_m
                offsets = spec.home_alt_offsets_m
                home_up_m = offsets[(sysid - 1) % len(offsets)] if offsets else 0.0
                home = plane.to_geodetic(start[0], start[1], home_up_m)  # above sea level
                autopilot = self._autopilot(sysid)
                link = (
                    f"udpout:127.0.0.1:{mav_port}"
                    if autopilot == "px4"
                    else f"tcpin:127.0.0.1:{ardu_ports[sysid]}"
                )
                group.start(
                    f"stub{sysid}",
                    _python_m(
                        "sim_vehicle_stub",
                        "--sysid",
                        str(sysid),
                        "--autopilot",
                        autopilot,
                        "--link",
                        link,
                        "--home",
                        f"{home.lat_deg},{home.lon_deg},{home.alt_m}",
                        "--speedup",
                        str(spec.speedup),
                        "--truth-log",
                        str(self.logs / f"truth{sysid}.jsonl"),
                        "--battery-mah",
                        f"{spec.vehicle.capacity_mah:g}",
                        *[
                            arg
                            for name, value in VEHICLE_PARAMS[autopilot].items()
                            for arg in ("--param", f"{name}={value:g}")
                        ],
                        *(security.stub_args() if security is not None else []),
                    ),
                )
            for sysid, mav_port in zip(sysids, mav_ports, strict=True):
                autopilot = self._autopilot(sysid)
                link = (
                    f"udpin:127.0.0.1:{mav_port}"
                    if autopilot == "px4"
                    else f"tcp:127.0.0.1:{ardu_ports[sysid]}"
                )
                if spec.topology == "router":
                    connect = [f"tcp/127.0.0.1:{gs_port}"]
                else:
                    connect = [f"tcp/127.0.0.1:{p}" for s, p in zenoh_ports.items() if s < sysid]
                argv = _python_m(
                    "companion.cli",
                    "--sysid",
                    str(sysid),
                    "--link",
                    link,
                    "--plan-wait",  # the plan comes over zenoh from this process
                    "60",
                    "--log-dir",
                    str(self.logs),
                    "--scenario",
                    str(self.out / "scenario.yaml"),
                    "--node-key",
                    str(self.out / "keys" / node_key_name(sysid)),
                    *self._bus_args(security, sysid, f"tcp/127.0.0.1:{zenoh_ports[sysid]}",
                                    connect),
                )
                if spec.identify_hold_s is not None:
                    argv += ["--set", f"mission.identify_hold_s={spec.identify_hold_s}"]
                group.start(f"companion{sysid}", [*argv, *spec.extra_companion_args])
            if spec.topology == "router":  # this process routes for the swarm
                bus_config = BusConfig(mode="router", listen=[f"tcp/127.0.0.1:{gs_port}"])
            else:
                bus_config = BusConfig(
                    listen=[f"tcp/127.0.0.1:{gs_port}"],
                    connect=[f"tcp/127.0.0.1:{p}" for p in zenoh_ports.values()],
                )
            if security is not None:
                bus_config = security.ground_station_bus(bus_config)
            try:
                asyncio.run(self._watch(group, plan, Keys(plan.mission_id), bus_config))
            except KeyboardInterrupt:
                print("simulate: interrupted; stopping every process", file=sys.stderr)
                raise
        return {
            "distribution": self.distribution,
            "faults": self.faults_done,
            "companion_exit": self.companion_exit,
            "speedup": spec.speedup,
            "t0_wall_s": self.t0_wall_s,
        }

    @staticmethod
    def _bus_args(
        security: SecureRun | None, sysid: int, listen: str, connect: list[str]
    ) -> list[str]:
        """A companion's zenoh flags: its endpoints, or with --secure its bus configuration
        (the same endpoints over TLS) and the MAVLink signing key."""
        if security is None:
            return ["--listen", listen, *[arg for c in connect for arg in ("--connect", c)]]
        return security.companion_args(sysid, listen, connect)

    def mission_time_s(self) -> float:
        return (time.time() - self.t0_wall_s) * self.spec.speedup

    async def _watch(
        self, group: ProcessGroup, plan: Plan, keys: Keys, bus_config: BusConfig
    ) -> None:
        spec = self.spec
        sysids = sorted(plan.drones)
        pending = sorted(spec.faults, key=lambda f: f.at_s)
        auth = ground_station_auth(self.out / "keys", plan.mission_id, plan.drones)
        decoder = CheckedDecoder(keys, auth)
        phases: dict[int, str] = {}
        last_print = 0.0
        deadline = time.monotonic() + spec.timeout_s
        async with (
            Bus.open(bus_config) as bus,
            bus.subscribe(keys.all_drones(Channel.STATE), QueueMode.LATEST) as states,
        ):
            signer = Signer.load(self.out / "keys")
            result = await distribute(bus, plan, sysids, signer=signer, auth=auth,
                                      timeout_s=60.0, resend_s=0.5)
            self.distribution = {
                "accepted": result.accepted,
                "missing": result.missing,
                "elapsed_s": round(result.elapsed_s, 2),
            }
            print(
                f"simulate: plans distributed over zenoh in {result.elapsed_s:.1f} s, "
                f"acknowledged by {result.accepted}",
                flush=True,
            )
            if not result.ok:
                print(f"simulate: no plan acknowledgement from {result.missing}", file=sys.stderr)
            while True:
                while (sample := states.get_nowait()) is not None:
                    message = decoder.decode(sample)
                    if message is not None and hasattr(message, "phase"):
                        phases[message.sender] = str(message.phase)
                now_s = self.mission_time_s()
                while pending and pending[0].at_s <= now_s:
                    self._inject(pending.pop(0), group, bus, keys, now_s)
                companions = {s: group.children[f"companion{s}"] for s in sysids}
                for sysid, child in companions.items():
                    self.companion_exit[sysid] = child.returncode
                if all(not c.running for c in companions.values()):
                    print(f"simulate: t={now_s:6.0f} s  every companion has ended", flush=True)
                    return
                if time.monotonic() > deadline:
                    print(
                        f"simulate: time limit of {spec.timeout_s:.0f} s reached", file=sys.stderr
                    )
                    return
                if time.monotonic() - last_print > 5.0:
                    last_print = time.monotonic()
                    status = "  ".join(
                        f"{s}:{phases.get(s, '-') if c.running else 'ended'}"
                        for s, c in companions.items()
                    )
                    print(f"simulate: t={now_s:6.0f} s  {status}", flush=True)
                await asyncio.sleep(0.1)

    def _inject(
        self, fault: Fault, group: ProcessGroup, bus: Bus, keys: Keys, now_s: float
    ) -> None:
        print(f"simulate: t={now_s:6.0f} s  injecting {fault.label()}", flush=True)
        record: dict[str, Any] = {
            "fault": fault.label(),
            "kind": fault.kind,
            "drone": fault.drone,
            "at_s": round(now_s, 2),
        }
        if fault.kind == "kill-companion":
            group.kill(f"companion{fault.drone}")
        elif fault.kind == "kill-stub":
            group.kill(f"stub{fault.drone}")
        elif fault.kind == "stall-companion":
            child = group.children[f"companion{fault.drone}"].process
            child.send_signal(signal.SIGSTOP)
            time.sleep(STALL_WALL_S)  # the whole watch loop waits: nothing else is due
            child.send_signal(signal.SIGCONT)
            record["stall_wall_s"] = STALL_WALL_S
        else:
            record["messages"] = send_garbage(bus, keys, random.Random(self.spec.seed))
        self.faults_done.append(record)


def send_garbage(bus: Bus, keys: Keys, rng: random.Random, count: int = 200) -> int:
    """A burst of malformed messages on the drones' keys: random bytes, wrong schema, NaN,
    a spoofed sender. Every one must be dropped and counted by the companions."""
    sent = 0
    for i in range(count):
        victim = 1 + i % 3
        key = keys.drone(victim, Channel.STATE if i % 2 else Channel.ALERT)
        kind = i % 4
        if kind == 0:
            payload = rng.randbytes(rng.randint(1, 300))
        elif kind == 1:
            payload = json.dumps({"type": "state", "v": 1, "hello": "world"}).encode()
        elif kind == 2:
            payload = (
                b'{"v":1,"type":"state","sender":%d,"seq":%d,"t_s":1.0,"x_m":NaN,"y_m":0,'
                b'"z_m":20,"yaw_rad":0,"vx_m_s":0,"vy_m_s":0,"vz_m_s":0,"phase":"patrol",'
                b'"battery_frac":1.0}' % (victim, 10_000 + i)
            )
        else:  # spoofed: a state claiming another sender than its key
            payload = json.dumps(
                {
                    "v": 1,
                    "type": "state",
                    "sender": victim + 1,
                    "seq": 10_000 + i,
                    "t_s": 1.0,
                    "x_m": 0.0,
                    "y_m": 0.0,
                    "z_m": 20.0,
                    "yaw_rad": 0.0,
                    "vx_m_s": 0.0,
                    "vy_m_s": 0.0,
                    "vz_m_s": 0.0,
                    "phase": "patrol",
                    "battery_frac": 1.0,
                }
            ).encode()
        bus.put(key, payload)
        sent += 1
    return sent


# ---------------------------------------------------------------------- command line
def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        "simulate",
        help="run the simulated SAR mission end to end on loopback",
        description="Plan, start stub vehicles and companions as processes, fly the mission, "
        "write logs, figures and summary.json.",
    )
    p.add_argument("--scenario", default="paper", help="scenario name (default: paper)")
    p.add_argument("--out", type=Path, required=True, help="run directory to create")
    p.add_argument(
        "--force",
        action="store_true",
        help="replace --out if it is a previous run (never any other non-empty directory)",
    )
    p.add_argument("--drones", type=int, default=3)
    p.add_argument("--area", type=Path, help="GeoJSON area (default: the paper's layout)")
    p.add_argument(
        "--targets", help="'X,Y;X,Y' mission-frame metres, or none (default: the paper's)"
    )
    p.add_argument(
        "--decoys",
        help="'X,Y;X,Y': look-alikes seen only briefly (false positives Phase 2 must dismiss)",
    )
    p.add_argument(
        "--false-positive-rate",
        type=float,
        default=0.0,
        help="simulated detector false positives per frame",
    )
    p.add_argument("--recruit-distance", type=float, default=1000.0, help="metres")
    p.add_argument(
        "--ground-alt-m",
        type=float,
        help=f"the site's ground above mean sea level, m (default: {PAPER_GROUND_ALT_M:g} for the "
        "paper's layout; with --area, the planner's: the GeoJSON heights, else 0)",
    )
    p.add_argument(
        "--launch-distance",
        type=float,
        default=DEFAULT_LAUNCH_DISTANCE_M,
        help="paper layout: the drones launch this many metres south of the area (default 15)",
    )
    p.add_argument(
        "--home-alt-offsets",
        help="'DZ,DZ,...': each drone's home this many metres above the plan's ground (cycled)",
    )
    p.add_argument(
        "--vehicle-profile",
        type=Path,
        help=f"the drones' energy profile, YAML (deploy/vehicles/; default: {SIM_VEHICLE.name}, "
        f"{SIM_VEHICLE.capacity_mah:g} mAh): the plan's energy estimates and the stubs' pack",
    )
    p.add_argument("--autopilot", choices=("px4", "ardupilot", "mixed"), default="px4")
    p.add_argument(
        "--speedup",
        type=float,
        default=5.0,
        help="simulated / wall time (default 5; PX4's 1 s setpoint-loss window is then "
        "0.2 s of wall time, which a loaded machine may miss)",
    )
    p.add_argument(
        "--fault",
        action="append",
        default=[],
        type=Fault.parse,
        help="kill-companion:N@T, kill-stub:N@T or garbage@T (mission seconds)",
    )
    p.add_argument("--timeout", type=float, default=900.0, help="wall seconds at most")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--identify-hold", type=float, help="seconds the ring must hold the view")
    p.add_argument(
        "--topology",
        choices=("mesh", "router"),
        default="mesh",
        help="zenoh: companions in a full mesh, or all through this process as router",
    )
    p.add_argument(
        "--secure",
        action="store_true",
        help="zenoh over TLS with mutual authentication and access control by certificate, "
        "MAVLink signing: CA, certificates and keys made for the run (in --out)",
    )
    p.set_defaults(func=run)


def prepare_run_dir(out: Path, force: bool) -> None:
    """Create `out` (or use it, if empty) and mark it as a run directory of this program; a
    previous run is replaced only with `force` (`groundstation.outdirs`)."""
    if may_replace(out, RUN_MARKER, force, SIMULATE):
        shutil.rmtree(out)  # marked: a run directory this program made
    out.mkdir(parents=True, exist_ok=True)
    mark(out, RUN_MARKER, SIMULATE)


def run(args: argparse.Namespace) -> int:
    from groundstation.report import write_report

    if args.scenario != "paper":
        raise ConfigError(f"unknown scenario {args.scenario!r} (known: paper)")
    if not 1 <= args.drones <= 50:
        raise ConfigError(f"--drones {args.drones}: 1 to 50")
    if not 0.1 <= args.speedup <= 100:
        raise ConfigError(f"--speedup {args.speedup}: 0.1 to 100")
    if not 0.0 <= args.launch_distance <= 5000.0:
        raise ConfigError(f"--launch-distance {args.launch_distance}: 0 to 5000 m")
    vehicle = SIM_VEHICLE if args.vehicle_profile is None else load_profile(args.vehicle_profile)
    out: Path = args.out
    prepare_run_dir(out, args.force)
    spec = SimulationSpec(
        drones=args.drones,
        area=args.area,
        targets=points(args.targets, [PAPER_TARGET_M]),
        decoys=points(args.decoys, []),
        false_positive_rate=args.false_positive_rate,
        recruit_distance_m=args.recruit_distance,
        autopilot=args.autopilot,
        speedup=args.speedup,
        faults=args.fault,
        timeout_s=args.timeout,
        seed=args.seed,
        identify_hold_s=args.identify_hold,
        ground_alt_m=args.ground_alt_m if args.ground_alt_m is not None or args.area else (
            PAPER_GROUND_ALT_M),
        launch_distance_m=args.launch_distance,
        home_alt_offsets_m=numbers(args.home_alt_offsets),
        vehicle=vehicle,
        secure=args.secure,
        topology=args.topology,
    )
    print(
        f"simulate: scenario {args.scenario}, {spec.drones} drones, speed-up {spec.speedup:g}, "
        f"{'secure (TLS, access control, MAVLink signing), ' if spec.secure else ''}"
        f"output in {out}",
        flush=True,
    )
    sim = Simulation(spec, out)
    run_info = sim.run()
    summary = write_report(out, run_info)
    print(f"simulate: figures in {out / 'figures'}, summary in {out / 'summary.json'}")
    return 0 if summary.get("success") else 1

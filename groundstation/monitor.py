"""`groundstation monitor`: a live terminal view of the swarm, from the bus.

    groundstation monitor plan/ --connect tcp/10.0.0.11:7447
    groundstation monitor --mission paper --once          # one frame after 2 s, then exit

Per drone: its link (`ok`; `stale` when its last state is older than `--stale` seconds; `gone`
when its liveliness token vanished; `wait` with a token but no state yet), phase, position in the
mission frame, battery, link age (seconds since its last state arrived), alerts it sent, its
patrol progress (the patrol clock's tau over the trajectory's end, `PatrolProgress`: `42%`;
`done` once finished; `-` when not reported, before its patrol begins), the target it works on.
Below the drones, one line lists the plan offers and commands each drone refused, by reason
(not signed by the ground station's key, forged, replayed, outside the time window:
swarmcore.auth), as its states report them; absent while none was refused.
A drone in `await_swap` has landed on energy and waits for a fresh pack and the operator's
`groundstation resume PLAN_DIR --drone N`; its progress column says where it will resume.
Per target (by id): its furthest status (suspected, dismissed, confirmed, identified), position,
detecting drone, the drones that reported it.

On a terminal the frame is redrawn in place (ANSI cursor home + clear) every `--interval`; when
stdout is not a terminal (a pipe, a log) frames are printed one after the other, each headed by
a `---` line. `--duration S` stops after S seconds, `--once` prints only the last frame (after
`--duration`, default 2 s). The view (`SwarmView`) and the rendering (`render`) are pure.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from groundstation.distribute import add_bus_arguments, bus_config_from, plan_file
from groundstation.keys import add_key_argument, key_dir_from
from swarmcore.bus import Bus, QueueMode
from swarmcore.errors import ConfigError
from swarmcore.nodeauth import CheckedDecoder, NodeAuth, ground_station_auth
from swarmcore.plan import load_plan
from swarmcore.wire import (
    MAX_DRONE_ID,
    AlertKind,
    Channel,
    ControlHolder,
    DroneState,
    DroneStatus,
    Keys,
    PatrolProgress,
    Phase,
    TargetAlert,
    WireModel,
)

DEFAULT_STALE_S = 2.0
DEFAULT_INTERVAL_S = 1.0
ONCE_DURATION_S = 2.0
CLEAR = "\x1b[H\x1b[2J"
PHASE_W = max(len(phase.value) for phase in Phase)  # await_swap

_RANK = {AlertKind.SUSPECTED: 0, AlertKind.DISMISSED: 1, AlertKind.CONFIRMED: 2,
         AlertKind.IDENTIFIED: 3}


@dataclass
class DroneView:
    sysid: int
    state: DroneState | None = None
    status: DroneStatus | None = None  # its last pose-less state (no fresh position), if newer
    received_s: float | None = None  # monotonic time its last state arrived
    alive: bool | None = None  # liveliness token: True present, False vanished, None unknown
    alerts: int = 0

    @property
    def refused(self) -> dict[str, int]:
        """The ground station messages it refused (swarmcore.auth), by reason, as it reports."""
        latest = self.state if self.state is not None else self.status
        return dict(latest.refused) if latest is not None else {}

    def link(self, now_s: float, stale_after_s: float) -> str:
        if self.alive is False:
            return "gone"
        if self.received_s is None:
            return "wait"
        return "stale" if now_s - self.received_s > stale_after_s else "ok"


@dataclass
class TargetView:
    target_id: str
    status: AlertKind
    x_m: float
    y_m: float
    detector: int
    reporters: set[int] = field(default_factory=set)


@dataclass
class SwarmView:
    """What the monitor knows, folded from states, alerts and liveliness changes. No I/O."""

    drones: dict[int, DroneView] = field(default_factory=dict)
    targets: dict[str, TargetView] = field(default_factory=dict)

    def _drone(self, sysid: int) -> DroneView:
        return self.drones.setdefault(sysid, DroneView(sysid))

    def on_state(self, state: DroneState | DroneStatus, now_s: float) -> None:
        drone = self._drone(state.sender)
        if isinstance(state, DroneState):
            drone.state, drone.status = state, None
        else:
            drone.state, drone.status = None, state  # no ghost: its last pose is not shown
        drone.received_s = now_s
        if drone.alive is False:
            drone.alive = None  # states again after its token went: back, token unknown yet

    def on_alert(self, alert: TargetAlert) -> None:
        self._drone(alert.sender).alerts += 1
        target = self.targets.get(alert.target_id)
        if target is None:
            target = self.targets[alert.target_id] = TargetView(
                alert.target_id, alert.kind, alert.x_m, alert.y_m, alert.detector
            )
        elif _RANK[alert.kind] >= _RANK[target.status]:
            target.status = alert.kind
            target.x_m, target.y_m = alert.x_m, alert.y_m
        target.reporters.add(alert.sender)

    def on_liveliness(self, sysid: int, alive: bool) -> None:
        self._drone(sysid).alive = alive

    def apply(self, message: WireModel, now_s: float) -> None:
        if isinstance(message, DroneState | DroneStatus):
            self.on_state(message, now_s)
        elif isinstance(message, TargetAlert):
            self.on_alert(message)


def _control(holder: ControlHolder) -> str:
    """Who flies it; a pilot's hold is shouted, since only the operator's resume ends it."""
    return "PILOT" if holder is ControlHolder.PILOT else holder.value


def _progress(progress: PatrolProgress | None) -> str:
    """`42%` of the patrol's time (tau / end, rounded down: 100% only once `done`)."""
    if progress is None:
        return "-"
    if progress.done:
        return "done"
    if not progress.end_s > 0.0:
        return "-"
    share = min(0.99, max(0.0, progress.tau_s / progress.end_s))
    return f"{math.floor(100.0 * share)}%"


def _num(value: float, width: int, digits: int = 1) -> str:
    return f"{value:>{width}.{digits}f}" if math.isfinite(value) else f"{'-':>{width}}"


def render(
    view: SwarmView, now_s: float, mission: str, *, stale_after_s: float = DEFAULT_STALE_S,
    clock_text: str = "",
) -> str:
    """The view as text lines: a header, one line per drone, one line per target."""
    links = {s: d.link(now_s, stale_after_s) for s, d in view.drones.items()}
    up = sum(1 for link in links.values() if link == "ok")
    lines = [
        f"mission {mission}  drones {len(view.drones)} (ok {up})  targets {len(view.targets)}"
        + (f"  {clock_text}" if clock_text else ""),
        f"{'drone':>5} {'link':<5} {'phase':<{PHASE_W}} {'control':<9} {'x_m':>8} {'y_m':>8} "
        f"{'z_m':>6} {'batt':>5} {'age_s':>6} {'alerts':>6} {'patrol':>6}  target",
    ]
    if not view.drones:
        lines.append("  (no drone seen yet)")
    for sysid in sorted(view.drones):
        d = view.drones[sysid]
        s = d.state
        age = "-" if d.received_s is None else f"{now_s - d.received_s:.1f}"
        if s is not None:
            cells = (f"{s.phase.value:<{PHASE_W}} {_control(s.control):<9} {_num(s.x_m, 8)} "
                     f"{_num(s.y_m, 8)} {_num(s.z_m, 6)} {s.battery_frac:>5.0%}")
            target, progress = s.target_id or "-", _progress(s.patrol)
        elif d.status is not None:
            st = d.status
            battery = "-" if st.battery_frac is None else f"{st.battery_frac:.0%}"
            cells = (f"{st.phase.value:<{PHASE_W}} {_control(st.control):<9} {'-':>8} {'-':>8} "
                     f"{'-':>6} {battery:>5}")
            target, progress = st.target_id or "-", _progress(st.patrol)
        else:
            cells = f"{'-':<{PHASE_W}} {'-':<9} {'-':>8} {'-':>8} {'-':>6} {'-':>5}"
            target, progress = "-", "-"
        lines.append(f"{sysid:>5} {links[sysid]:<5} {cells} {age:>6} {d.alerts:>6} "
                     f"{progress:>6}  {target}")
    refused = {s: d.refused for s, d in sorted(view.drones.items()) if d.refused}
    if refused:
        lines.append("refused ground station messages: " + "; ".join(
            f"drone {s}: " + ", ".join(f"{k} {n}" for k, n in sorted(r.items()))
            for s, r in refused.items()))
    if view.targets:
        lines.append(f"{'target':<10} {'status':<10} {'x_m':>8} {'y_m':>8} {'by':>3}  reported by")
    for target_id in sorted(view.targets):
        t = view.targets[target_id]
        reporters = ",".join(str(r) for r in sorted(t.reporters))
        lines.append(f"{t.target_id:<10} {t.status.value:<10} {_num(t.x_m, 8)} {_num(t.y_m, 8)} "
                     f"{t.detector:>3}  {reporters}")
    return "\n".join(lines)


async def watch(
    bus: Bus,
    keys: Keys,
    *,
    duration_s: float | None,
    interval_s: float = DEFAULT_INTERVAL_S,
    on_frame: Callable[[SwarmView, float], None] | None = None,
    view: SwarmView | None = None,
    auth: NodeAuth | None = None,
) -> SwarmView:
    """Fold what arrives on the bus into a view; call `on_frame(view, now_s)` every
    `interval_s` (and once at the end). Ends after `duration_s` (None: when cancelled). Only
    states and alerts carrying their sender's tag for `auth` (the ground station's node key,
    swarmcore.nodeauth) are shown; without it none is."""
    if not interval_s > 0.0:
        raise ValueError("interval_s must be positive")
    view = view if view is not None else SwarmView()
    decode = CheckedDecoder(keys, auth).decode

    start_s = time.monotonic()
    end_s = math.inf if duration_s is None else start_s + duration_s
    next_frame_s = start_s + interval_s
    async with (
        bus.subscribe_decoded(keys.all_drones(Channel.STATE), decode, QueueMode.LATEST) as states,
        bus.subscribe_decoded(keys.all_drones(Channel.ALERT), decode, QueueMode.FIFO) as alerts,
        bus.subscribe_liveliness(keys.all_alive) as alive,
    ):
        while True:
            now_s = time.monotonic()
            while (change := alive.get_nowait()) is not None:
                sysid = keys.parse_alive(change.key)
                if sysid is not None:
                    view.on_liveliness(sysid, change.alive)
            for sub in (states, alerts):
                while (message := sub.get_nowait()) is not None:
                    view.apply(message, now_s)
            if now_s >= end_s:
                break
            if on_frame is not None and now_s >= next_frame_s:
                on_frame(view, now_s)
                next_frame_s = now_s + interval_s
            await asyncio.sleep(min(0.05, max(0.0, end_s - now_s)))
    if on_frame is not None:
        on_frame(view, time.monotonic())
    return view


# ---------------------------------------------------------------------- command line
def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        "monitor", help="live terminal view of the swarm (phase, position, battery, alerts)",
        description="Watch the drones' states, alerts and liveliness on the bus.")
    p.add_argument("plan_dir", type=Path, nargs="?", metavar="PLAN_DIR",
                   help="plan directory or plan.yaml (gives the mission id)")
    p.add_argument("--mission", help="mission id (instead of PLAN_DIR)")
    add_bus_arguments(p)
    add_key_argument(p)
    p.add_argument("--interval", type=float, default=DEFAULT_INTERVAL_S,
                   help=f"seconds between frames (default {DEFAULT_INTERVAL_S:g})")
    p.add_argument("--duration", type=float, help="stop after this many seconds")
    p.add_argument("--once", action="store_true",
                   help=f"print one frame after --duration (default {ONCE_DURATION_S:g} s), exit")
    p.add_argument("--stale", type=float, default=DEFAULT_STALE_S,
                   help=f"a state older than this is stale, s (default {DEFAULT_STALE_S:g})")
    p.add_argument("--plain", action="store_true", help="no in-place redraw even on a terminal")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if (args.plan_dir is None) == (args.mission is None):
        raise ConfigError("give PLAN_DIR or --mission (one of them)")
    plan = load_plan(plan_file(args.plan_dir)) if args.plan_dir is not None else None
    mission = plan.mission_id if plan is not None else args.mission
    drone_ids = sorted(plan.drones) if plan is not None else range(1, MAX_DRONE_ID + 1)
    try:
        keys = Keys(mission)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    duration_s = args.duration
    if args.once and duration_s is None:
        duration_s = ONCE_DURATION_S
    if (duration_s is not None and not duration_s > 0) or not args.interval > 0:
        raise ConfigError("--duration and --interval must be positive")
    if not args.stale > 0:
        raise ConfigError("--stale must be positive")
    in_place = sys.stdout.isatty() and not args.plain
    config = bus_config_from(args)
    auth = ground_station_auth(key_dir_from(args), mission, drone_ids)
    t0 = time.monotonic()
    frames: list[str] = []

    def frame(view: SwarmView, now_s: float) -> None:
        text = render(view, now_s, mission, stale_after_s=args.stale,
                      clock_text=f"t={now_s - t0:.1f} s")
        if args.once:
            frames[:] = [text]
        elif in_place:
            sys.stdout.write(CLEAR + text + "\n")
            sys.stdout.flush()
        else:
            print(f"--- {time.strftime('%H:%M:%S')}\n{text}", flush=True)

    async def go() -> None:
        async with Bus.open(config) as bus:
            await watch(bus, keys, auth=auth, duration_s=duration_s, interval_s=args.interval,
                        on_frame=frame)

    with contextlib.suppress(KeyboardInterrupt):
        asyncio.run(go())
    if args.once and frames:
        print(frames[-1])
    return 0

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

Started late, the monitor still shows what happened before: it asks the drones what they know
(a zenoh query on `sar/<m>/drone/*/known`, at start and when a drone's token appears), and each
drone answers with the targets it knows (suspected, confirmed, identified, dismissed, with their
estimates), its latest state and the start and last command it accepted (`KnownState`). Answers
are checked like states (the drone's tag for the ground station, the time window, the nonce
asked with); a refused one is dropped and counted (`SwarmView.refused_answers`). A drone
nobody can answer for (all companions down) is not recovered: only live drones answer.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import math
import secrets
import sys
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from groundstation.distribute import add_bus_arguments, bus_config_from, plan_file
from groundstation.keys import add_key_argument, key_dir_from
from swarmcore.bus import Bus, BusError, BusSample, QueueMode
from swarmcore.errors import ConfigError
from swarmcore.nodeauth import CheckedDecoder, NodeAuth, ground_station_auth, seq_in_window
from swarmcore.plan import load_plan
from swarmcore.wire import (
    MAX_DRONE_ID,
    AlertKind,
    Channel,
    CommandKind,
    ControlHolder,
    DroneState,
    DroneStatus,
    DropReason,
    Keys,
    KnownState,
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
    alerts: int = 0  # alerts from it: received, or learned from answers (one per status)
    started_unix_s: float | None = None  # the start it accepted, as its answer says
    command: CommandKind | None = None  # the last command it accepted, as its answer says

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
    known_answers: int = 0  # drones' answers to "what do you know" folded in
    refused_answers: Counter[str] = field(default_factory=Counter)  # by DropReason value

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

    def on_known(self, answer: KnownState, now_s: float) -> None:
        """A drone's answer: the targets it knows, its latest state if none arrived yet, the
        start and command it accepted."""
        self.known_answers += 1
        for known in answer.targets:
            shown = self.targets.get(known.target_id)
            if shown is not None and _RANK[known.kind] <= _RANK[shown.status]:
                continue  # nothing new: already shown this far
            self.on_alert(TargetAlert(  # as the reporter's alert (subclasses see it so too)
                sender=known.reporter, t_s=answer.t_s, kind=known.kind,
                target_id=known.target_id, x_m=known.x_m, y_m=known.y_m, z_m=known.z_m,
                confidence=known.confidence, detector=known.detector,
                ring_radius_m=known.ring_radius_m,
            ))
        drone = self._drone(answer.sender)
        if answer.state is not None and drone.received_s is None:
            self.on_state(answer.state, now_s)
        drone.started_unix_s = answer.started_unix_s
        drone.command = answer.command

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
    started = [d.started_unix_s for d in view.drones.values() if d.started_unix_s is not None]
    commands = sorted({d.command.value for d in view.drones.values() if d.command is not None})
    if started or commands:
        when = time.strftime("%H:%M:%S UTC", time.gmtime(max(started))) if started else "-"
        lines.append(f"mission start {when}  commands accepted: {', '.join(commands) or '-'}")
    if view.targets:
        lines.append(f"{'target':<10} {'status':<10} {'x_m':>8} {'y_m':>8} {'by':>3}  reported by")
    for target_id in sorted(view.targets):
        t = view.targets[target_id]
        reporters = ",".join(str(r) for r in sorted(t.reporters))
        lines.append(f"{t.target_id:<10} {t.status.value:<10} {_num(t.x_m, 8)} {_num(t.y_m, 8)} "
                     f"{t.detector:>3}  {reporters}")
    return "\n".join(lines)


ASK_TIMEOUT_S = 2.0
ASK_TRIES = 3
ASK_ALL_AT_S = (0.0, 1.0, 3.0)
"""When `watch` asks every drone, in seconds after it started (its routes to the drones'
queryables may not be known yet at the first)."""


def decode_known(checked: CheckedDecoder, sample: BusSample, nonce: str) -> KnownState | None:
    """A drone's answer to the query asked with `nonce`, checked as `CheckedDecoder` checks
    what drones publish (the sender's tag for this node, the schema, the seq's window) and
    carrying that nonce; None (dropped and counted in `checked.drops`) otherwise."""
    info = checked.keys.parse(sample.key)
    if info is None or info.channel is not Channel.KNOWN or info.drone_id is None:
        checked.decoder.count(DropReason.UNKNOWN_KEY)
        return None
    auth = checked.auth
    refused = (DropReason.NO_TRUSTED_KEY if auth is None else
               auth.check(info.drone_id, sample.key, sample.payload, sample.attachment))
    if refused is not None:
        checked.decoder.count(refused)
        return None
    message = checked.decoder.decode(sample.key, sample.payload)
    if message is None:
        return None
    if not seq_in_window(message.seq, time.time()):
        checked.decoder.count(DropReason.OUTSIDE_WINDOW)
        return None
    if not isinstance(message, KnownState) or message.nonce != nonce:
        checked.decoder.count(DropReason.REPLAYED)
        return None
    return message


async def ask_known(bus: Bus, checked: CheckedDecoder, drone_id: int | None = None, *,
                    timeout_s: float = ASK_TIMEOUT_S) -> list[KnownState]:
    """Ask drone `drone_id` (None: every drone) what it knows; the checked answers."""
    keys = checked.keys
    key = keys.all_drones(Channel.KNOWN) if drone_id is None else keys.drone(drone_id,
                                                                            Channel.KNOWN)
    nonce = secrets.token_hex(16)
    try:
        samples = await bus.get(f"{key}?nonce={nonce}", timeout_s=timeout_s)
    except BusError:
        return []
    answers = [decode_known(checked, sample, nonce) for sample in samples]
    return [a for a in answers if a is not None]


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
    swarmcore.nodeauth) are shown; without it none is. What happened before it started comes
    from the drones' answers (`ask_known`): every drone asked at `ASK_ALL_AT_S`, and each drone
    whose token appears and has not answered yet (at most `ASK_TRIES` times)."""
    if not interval_s > 0.0:
        raise ValueError("interval_s must be positive")
    view = view if view is not None else SwarmView()
    decode = CheckedDecoder(keys, auth).decode
    answer_check = CheckedDecoder(keys, auth)  # its drops are the refused answers
    answers: list[KnownState] = []
    asked: Counter[int] = Counter()
    answered: set[int] = set()
    asking: set[asyncio.Task[None]] = set()

    async def ask(drone_id: int | None) -> None:
        found = await ask_known(bus, answer_check, drone_id)
        answers.extend(found)
        answered.update(a.sender for a in found)

    def start_asking(drone_id: int | None) -> None:
        task = asyncio.create_task(ask(drone_id))
        asking.add(task)
        task.add_done_callback(asking.discard)

    start_s = time.monotonic()
    end_s = math.inf if duration_s is None else start_s + duration_s
    next_frame_s = start_s + interval_s
    try:
        async with (
            bus.subscribe_decoded(keys.all_drones(Channel.STATE), decode,
                                  QueueMode.LATEST) as states,
            bus.subscribe_decoded(keys.all_drones(Channel.ALERT), decode,
                                  QueueMode.FIFO) as alerts,
            bus.subscribe_liveliness(keys.all_alive) as alive,
        ):
            ask_all_at_s = [start_s + t_s for t_s in ASK_ALL_AT_S]
            while True:
                now_s = time.monotonic()
                while ask_all_at_s and now_s >= ask_all_at_s[0]:
                    ask_all_at_s.pop(0)
                    start_asking(None)
                while (change := alive.get_nowait()) is not None:
                    sysid = keys.parse_alive(change.key)
                    if sysid is None:
                        continue
                    view.on_liveliness(sysid, change.alive)
                    if change.alive and sysid not in answered and asked[sysid] < ASK_TRIES:
                        asked[sysid] += 1
                        start_asking(sysid)
                while answers:
                    view.on_known(answers.pop(0), now_s)
                view.refused_answers = answer_check.drops
                for sub in (states, alerts):
                    while (message := sub.get_nowait()) is not None:
                        view.apply(message, now_s)
                if now_s >= end_s:
                    break
                if on_frame is not None and now_s >= next_frame_s:
                    on_frame(view, now_s)
                    next_frame_s = now_s + interval_s
                await asyncio.sleep(min(0.05, max(0.0, end_s - now_s)))
    finally:
        for task in list(asking):
            task.cancel()
        await asyncio.gather(*asking, return_exceptions=True)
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

"""`groundstation start | abort | return | resume`: the operator's mission commands over zenoh.

    groundstation start plan/ --in 30          # every drone starts 30 s from now
    groundstation start --mission paper --at 1786000000
    groundstation abort plan/                  # land where you are
    groundstation return plan/ --drone 2       # drone 2 flies home and lands
    groundstation resume plan/ --drone 2       # back from a pilot, or on after a battery swap

Each command is published on the mission's broadcast key `sar/<m>/cmd` (or, with `--drone`, on
`sar/<m>/drone/<id>/cmd`), `--repeat` times `--interval` seconds apart: zenoh delivers only to
subscribers it knows at the moment of the put, so repeats cover a session still connecting. The
drones' mission machine treats repeats alike: `start` carries one absolute UTC time, computed
once, so a repeat sets the same time again; a repeated abort finds the drone landing, a repeated
return finds it returning.

Every command is signed with the ground station's key (`--key-dir`, see `groundstation keys`):
each repeat and each key gets its own signature, sequence number and signing time
(swarmcore.auth), and drones obey only what their trusted key signed.

Before sending, the command waits up to `--wait` seconds for the drones' liveliness tokens
(`sar/<m>/alive/<id>`) and reports which it saw. It exits 0 when every expected drone (the plan's,
or the `--drone` ones; with only `--mission`, at least one) was seen; it sends in any case.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import sys
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from groundstation.distribute import add_bus_arguments, bus_config_from, plan_file
from groundstation.keys import add_key_argument, signer_from
from swarmcore.auth import Signer
from swarmcore.bus import Bus
from swarmcore.errors import ConfigError
from swarmcore.plan import load_plan
from swarmcore.wire import (
    GROUND_STATION_ID,
    Channel,
    CommandKind,
    Keys,
    MissionCommand,
    MissionStart,
    encode,
)

logger = logging.getLogger(__name__)

DEFAULT_REPEAT = 5
DEFAULT_INTERVAL_S = 0.2
DEFAULT_WAIT_S = 3.0


def start_message(start_unix_s: float, seq: int = 0) -> MissionStart:
    return MissionStart(sender=GROUND_STATION_ID, seq=seq, t_s=0.0, start_unix_s=start_unix_s)


def command_message(kind: CommandKind, reason: str = "", seq: int = 0) -> MissionCommand:
    return MissionCommand(
        sender=GROUND_STATION_ID, seq=seq, t_s=0.0, kind=kind, reason=reason[:500]
    )


def start_time(at_unix_s: float | None, in_s: float | None, now_unix_s: float) -> float:
    """The absolute start time: --at, or now + --in, or now (both given: ConfigError)."""
    if at_unix_s is not None and in_s is not None:
        raise ConfigError("give --at or --in, not both")
    if at_unix_s is not None:
        if not at_unix_s >= 0.0:
            raise ConfigError(f"--at {at_unix_s}: a UTC time in seconds")
        return at_unix_s
    if in_s is not None:
        if not in_s >= 0.0:
            raise ConfigError(f"--in {in_s}: seconds from now, >= 0")
        return now_unix_s + in_s
    return now_unix_s


def command_keys(keys: Keys, drones: Iterable[int]) -> list[str]:
    """The broadcast key, or each named drone's own command key."""
    named = sorted(set(drones))
    return [keys.drone(d, Channel.CMD) for d in named] if named else [keys.broadcast_cmd]


@dataclass(frozen=True)
class SendReport:
    seen: list[int]  # drones whose liveliness token was seen
    puts: int


async def send_command(
    bus: Bus,
    keys: Keys,
    message: MissionStart | MissionCommand,
    *,
    signer: Signer,
    drones: Iterable[int] = (),
    expect: Iterable[int] = (),
    repeat: int = DEFAULT_REPEAT,
    interval_s: float = DEFAULT_INTERVAL_S,
    wait_s: float = DEFAULT_WAIT_S,
) -> SendReport:
    """Wait up to `wait_s` for the `expect`ed drones' tokens (any one if none expected), then
    publish `message` `repeat` times `interval_s` apart on the broadcast key (or on each of
    `drones`' keys), each put signed by `signer` for its key (its own seq and time); the
    content does not change."""
    if repeat < 1 or interval_s < 0.0 or wait_s < 0.0:
        raise ValueError("repeat >= 1, interval_s >= 0 and wait_s >= 0")
    expected = set(expect)
    seen: set[int] = set()
    deadline_s = time.monotonic() + wait_s
    async with bus.subscribe_liveliness(keys.all_alive) as alive:
        while time.monotonic() < deadline_s:
            if (expected and expected <= seen) or (not expected and seen):
                break
            try:
                change = await asyncio.wait_for(alive.get(), deadline_s - time.monotonic())
            except TimeoutError:
                break
            if change is None:
                break
            drone = keys.parse_alive(change.key)
            if drone is not None and change.alive:
                seen.add(drone)
            elif drone is not None:
                seen.discard(drone)
    targets = command_keys(keys, drones)
    puts = 0
    for i in range(repeat):
        for key in targets:
            bus.put(key, encode(signer.sign(message, key)))
            puts += 1
        if i + 1 < repeat:
            await asyncio.sleep(interval_s)
    logger.info(
        "sent %s %d times on %s; drones seen: %s", message.type, repeat, targets, sorted(seen)
    )
    return SendReport(sorted(seen), puts)


# ---------------------------------------------------------------------- command line
def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "plan_dir",
        type=Path,
        nargs="?",
        metavar="PLAN_DIR",
        help="plan directory or plan.yaml (gives the mission id and the drones)",
    )
    p.add_argument("--mission", help="mission id (instead of PLAN_DIR)")
    p.add_argument(
        "--drone",
        type=int,
        action="append",
        default=[],
        metavar="ID",
        help="send to this drone only, on its own key (repeatable)",
    )
    add_bus_arguments(p)
    add_key_argument(p)
    p.add_argument(
        "--repeat",
        type=int,
        default=DEFAULT_REPEAT,
        help=f"times to send (default {DEFAULT_REPEAT})",
    )
    p.add_argument(
        "--interval",
        type=float,
        default=DEFAULT_INTERVAL_S,
        help=f"seconds between repeats (default {DEFAULT_INTERVAL_S:g})",
    )
    p.add_argument(
        "--wait",
        type=float,
        default=DEFAULT_WAIT_S,
        help=f"seconds to wait for the drones' tokens first (default {DEFAULT_WAIT_S:g})",
    )


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        "start",
        help="start the mission (every drone, or --drone ones) at a time",
        description="Publish MissionStart: drones run with --wait-start take off at that time "
        "(a time in the past: now).",
    )
    _common(p)
    when = p.add_mutually_exclusive_group()
    when.add_argument("--at", type=float, metavar="UNIX_S", help="UTC start time, seconds")
    when.add_argument("--in", dest="in_s", type=float, metavar="S", help="start in S seconds")
    p.set_defaults(func=run, kind="start")
    for kind, text in (
        (CommandKind.ABORT, "stop the mission: every drone lands where it is"),
        (CommandKind.RETURN, "stop the mission: every drone flies home and lands"),
        (CommandKind.RESUME, "hand a drone back to its companion after a pilot (or a spent "
         "failsafe) took it, or after its battery was swapped (await_swap): the companion "
         "takes control and goes on with its mission where it broke off"),
    ):
        q = subparsers.add_parser(kind.value, help=text, description=text + ".")
        _common(q)
        q.add_argument("--reason", default="operator", help="why (logged by the drones)")
        q.set_defaults(func=run, kind=kind.value)


def run(args: argparse.Namespace) -> int:
    if (args.plan_dir is None) == (args.mission is None):
        raise ConfigError("give PLAN_DIR or --mission (one of them)")
    if args.repeat < 1 or args.interval < 0 or args.wait < 0:
        raise ConfigError("--repeat >= 1, --interval >= 0, --wait >= 0")
    expect: list[int] = list(args.drone)
    if args.plan_dir is not None:
        plan = load_plan(plan_file(args.plan_dir))
        mission = plan.mission_id
        unknown = [d for d in args.drone if d not in plan.drones]
        if unknown:
            raise ConfigError(f"--drone {unknown}: the plan has drones {sorted(plan.drones)}")
        expect = expect or sorted(plan.drones)
    else:
        mission = args.mission
    try:
        keys = Keys(mission)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    message: MissionStart | MissionCommand
    if args.kind == "start":
        start_unix_s = start_time(args.at, args.in_s, time.time())
        message = start_message(start_unix_s)
        what = f"start at {time.strftime('%H:%M:%S', time.gmtime(start_unix_s))} UTC"
    else:
        message = command_message(CommandKind(args.kind), args.reason)
        what = args.kind
    config = bus_config_from(args)
    signer = signer_from(args)

    async def go() -> SendReport:
        async with Bus.open(config) as bus:
            return await send_command(
                bus,
                keys,
                message,
                signer=signer,
                drones=args.drone,
                expect=expect,
                repeat=args.repeat,
                interval_s=args.interval,
                wait_s=args.wait,
            )

    report = asyncio.run(go())
    targets = ", ".join(command_keys(keys, args.drone))
    print(
        f"{args.kind}: sent {what} {args.repeat} times on {targets}; "
        f"drones seen: {report.seen or 'none'}"
    )
    missing = sorted(set(expect) - set(report.seen))
    if missing or not report.seen:
        print(
            f"{args.kind}: not seen on the bus: {missing or 'any drone'} (sent anyway)",
            file=sys.stderr,
        )
        return 1
    return 0

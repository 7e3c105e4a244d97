"""Drone 1's comms and mission machine in their own process, for the late-joiner tests: what a
companion does with its alerts, without the vehicle (the machine is fed its own poses).

    python -m tests.integration.latejoin.drone_proc --mission M --listen EP --connect EP
        --work DIR [--fly-over]

Publishes its state at 20 Hz and prints `ready` once its session is open. Commands on stdin,
one per line: `found` publishes a SUSPECTED then a CONFIRMED alert for T001-0001 at TARGET (as
its first life does before it is killed).

`--fly-over` (its second life, restarted): from the start, ticks the mission machine at 20 Hz
(a drone patrolling, `tests.unit.mission.helpers`), each tick with the alerts drained from its
comms, and with TARGET in its camera's view from 1 s after the restart on (a restarted companion
takes longer than that to take its vehicle back). Every alert the machine emits is published.
After 3 s it prints `done {json}`: the targets learned from teammates (and at which tick), the
kinds it emitted, and what the same ticks emit without the learned alerts (the control: a new
SUSPECTED).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import sys
from pathlib import Path

from companion.comms import DroneComms
from companion.mission import MissionConfig
from swarmcore.bus import Bus, BusConfig
from swarmcore.clock import ScaledClock
from swarmcore.wire import AlertKind, DroneState, Keys, TargetAlert, make_target_id
from tests.support.keys import drone_auth
from tests.support.states import drone_state, target_alert
from tests.unit.mission.helpers import patrolling, seen

TARGET = (30.0, 8.0)
TICK_S = 0.05
FLY_TICKS = 60  # 3 s
SEEN_FROM_TICK = 20  # 1 s after the restart


def _say(line: str) -> None:
    sys.stdout.write(line + "\n")
    sys.stdout.flush()


async def _fly_over(comms: DroneComms) -> None:
    config = MissionConfig(drone_id=1)
    runner, control = patrolling(config), patrolling(config)
    learned: list[TargetAlert] = []
    learned_tick: int | None = None
    for i in range(FLY_TICKS):
        alerts = tuple(comms.drain_alerts())
        learned.extend(alerts)
        if alerts and learned_tick is None:
            learned_tick = i
        frame = (seen(*TARGET),) if i >= SEEN_FROM_TICK else ()
        before = len(runner.alerts())
        runner.tick(alerts=alerts, detections=frame)
        control.tick(detections=frame)
        for alert in runner.alerts()[before:]:
            comms.publish_alert(alert)
        await asyncio.sleep(TICK_S)
    _say("done " + json.dumps({
        "learned": [[a.target_id, a.kind.value, a.sender] for a in learned],
        "learned_tick": learned_tick,
        "emitted": [[a.target_id, a.kind.value] for a in runner.alerts()],
        "control": [[a.target_id, a.kind.value] for a in control.alerts()],
        "known": sorted(comms.known_targets),
    }))


async def _main(args: argparse.Namespace) -> None:
    config = BusConfig(listen=[args.listen], connect=args.connect)
    clock = ScaledClock()
    async with Bus.open(config) as bus:
        comms = DroneComms(bus, Keys(args.mission), 1, clock, state_rate_hz=20.0,
                           auth=drone_auth(Path(args.work), args.mission, 1, [1, 2, 3]))

        def my_state() -> DroneState:
            return drone_state(1, 10.0, 0.0, t_s=clock.now_s())

        async def stdin_commands() -> None:
            while line := await asyncio.to_thread(sys.stdin.readline):
                if line.strip() == "found":
                    target_id = make_target_id(1, 1)
                    comms.publish_alert(target_alert(1, AlertKind.SUSPECTED, target_id, *TARGET))
                    comms.publish_alert(target_alert(1, AlertKind.CONFIRMED, target_id, *TARGET,
                                                     ring_radius_m=15.0))
                    _say("published")
            raise SystemExit(0)

        async with asyncio.TaskGroup() as tg:
            tg.create_task(comms.run())
            tg.create_task(comms.run_state_publisher(my_state))
            tg.create_task(stdin_commands())
            _say("ready")
            if args.fly_over:
                tg.create_task(_fly_over(comms))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--mission", required=True)
    parser.add_argument("--listen", required=True)
    parser.add_argument("--connect", action="append", default=[])
    parser.add_argument("--work", required=True, help="the test's folder: node keys in keys/")
    parser.add_argument("--fly-over", action="store_true")
    with contextlib.suppress(SystemExit):  # stdin closed: the test is done with us
        asyncio.run(_main(parser.parse_args()))


if __name__ == "__main__":
    main()

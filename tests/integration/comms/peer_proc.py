"""A drone's comms in its own process, for the integration tests.

    python -m tests.integration.comms.peer_proc --id 2 --mission M --listen EP --work DIR
        [--connect EP]

Publishes its state at 20 Hz. Reads commands on stdin, one per line: `alert` publishes a
CONFIRMED alert, `report` prints one JSON line with what it sees. Prints `ready` once its
session is open, and `alert <json>` for every alert it receives.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import sys
from pathlib import Path

from companion.comms import DroneComms
from swarmcore.bus import Bus, BusConfig
from swarmcore.clock import ScaledClock
from swarmcore.wire import AlertKind, DroneState, Keys, make_target_id
from tests.support.keys import drone_auth
from tests.support.states import drone_state, target_alert


def _say(line: str) -> None:
    sys.stdout.write(line + "\n")
    sys.stdout.flush()


async def _main(args: argparse.Namespace) -> None:
    config = BusConfig(listen=[args.listen], connect=args.connect, lease_ms=args.lease_ms)
    clock = ScaledClock()
    async with Bus.open(config) as bus:
        comms = DroneComms(bus, Keys(args.mission), args.id, clock, state_rate_hz=20.0,
                           auth=drone_auth(Path(args.work), args.mission, args.id, [1, 2]))

        def my_state() -> DroneState:
            t_s = clock.now_s()  # flying north at 1 m/s
            return drone_state(args.id, 10.0 * args.id, t_s, t_s=t_s, vy_m_s=1.0)

        async def stdin_commands() -> None:
            while line := await asyncio.to_thread(sys.stdin.readline):
                command = line.strip()
                if command == "alert":
                    comms.publish_alert(target_alert(args.id, AlertKind.CONFIRMED,
                                                     make_target_id(args.id, 1), 26.4, 72.3,
                                                     ring_radius_m=15.0))
                elif command == "report":
                    peers = comms.peers()
                    report = {
                        "peers": {str(k): v.seq for k, v in peers.items()},
                        "alive": sorted(comms.alive_peers),
                        "drops": dict(comms.drops),
                        "accepted": comms.accepted,
                    }
                    _say("report " + json.dumps(report))
            raise SystemExit(0)

        async def forward_alerts() -> None:
            while True:
                for alert in comms.drain_alerts():
                    _say("alert " + alert.model_dump_json())
                await asyncio.sleep(0.02)

        async with asyncio.TaskGroup() as tg:
            tg.create_task(comms.run())
            tg.create_task(comms.run_state_publisher(my_state))
            tg.create_task(forward_alerts())
            tg.create_task(stdin_commands())
            _say("ready")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--id", type=int, required=True)
    parser.add_argument("--mission", required=True)
    parser.add_argument("--listen", required=True)
    parser.add_argument("--connect", action="append", default=[])
    parser.add_argument("--lease-ms", type=int, default=None)
    parser.add_argument("--work", required=True, help="the test's folder: node keys in keys/")
    with contextlib.suppress(SystemExit):  # stdin closed: the test is done with us
        asyncio.run(_main(parser.parse_args()))


if __name__ == "__main__":
    main()

"""`groundstation web` on the command line (the server is `groundstation.web.server`, imported
only when the command runs, so that other commands do not load the HTTP library)."""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import signal
from pathlib import Path

from groundstation.distribute import add_bus_arguments, bus_config_from, plan_file
from groundstation.keys import add_key_argument, key_dir_from, signer_from
from groundstation.monitor import DEFAULT_STALE_S
from groundstation.web.mapdata import DEFAULT_HTTP, Background, parse_bounds, parse_http
from swarmcore.errors import ConfigError
from swarmcore.nodeauth import ground_station_auth
from swarmcore.plan import load_plan
from swarmcore.wire import MAX_DRONE_ID, Keys

DEFAULT_INTERVAL_S = 0.25


# ---------------------------------------------------------------------- command line
def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        "web", help="live map of the mission in a browser, with the operator's buttons",
        description="Serve a live map (regions, lanes, drones, footprints, targets, alerts) "
        "and the start / abort / return / resume buttons, from the bus.")
    p.add_argument("plan_dir", type=Path, nargs="?", metavar="PLAN_DIR",
                   help="plan directory or plan.yaml (the map's layer and the mission id)")
    p.add_argument("--mission", help="mission id (instead of PLAN_DIR: no plan layer)")
    p.add_argument("--http", default=DEFAULT_HTTP, metavar="HOST:PORT",
                   help=f"where the web server listens (default {DEFAULT_HTTP}: this machine "
                   "only; port 0: any free port)")
    add_bus_arguments(p)
    add_key_argument(p)
    p.add_argument("--interval", type=float, default=DEFAULT_INTERVAL_S,
                   help=f"seconds between pushes to the pages (default {DEFAULT_INTERVAL_S:g})")
    p.add_argument("--stale", type=float, default=DEFAULT_STALE_S,
                   help=f"a state older than this is stale, s (default {DEFAULT_STALE_S:g})")
    p.add_argument("--read-only", action="store_true", help="refuse the page's commands")
    p.add_argument("--background", metavar="IMAGE",
                   help="image under the map: a file, or an http(s) URL the browser loads")
    p.add_argument("--background-bounds", metavar="W,S,E,N",
                   help="the image's edges in mission-frame metres (with --background)")
    p.add_argument("--duration", type=float, help="stop after this many seconds")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if (args.plan_dir is None) == (args.mission is None):
        raise ConfigError("give PLAN_DIR or --mission (one of them)")
    plan = load_plan(plan_file(args.plan_dir)) if args.plan_dir is not None else None
    mission = plan.mission_id if plan is not None else args.mission
    try:
        keys = Keys(mission)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    if not 0.05 <= args.interval <= 0.5:
        raise ConfigError("--interval: 0.05 to 0.5 s (the page is pushed at 2 Hz or more)")
    if not args.stale > 0:
        raise ConfigError("--stale must be positive")
    if args.duration is not None and not args.duration > 0:
        raise ConfigError("--duration must be positive")
    host, port = parse_http(args.http)
    background = None
    if args.background is not None:
        if args.background_bounds is None:
            raise ConfigError("--background needs --background-bounds W,S,E,N")
        background = Background(args.background, parse_bounds(args.background_bounds))
        if not background.is_url and not Path(args.background).is_file():
            raise ConfigError(f"--background {args.background}: no such file")
    drone_ids = sorted(plan.drones) if plan is not None else range(1, MAX_DRONE_ID + 1)
    auth = ground_station_auth(key_dir_from(args), mission, drone_ids)
    signer = None if args.read_only else signer_from(args)
    config = bus_config_from(args)

    from groundstation.web.server import serve

    async def go() -> None:
        task = asyncio.current_task()
        assert task is not None
        loop = asyncio.get_running_loop()
        loop.add_signal_handler(signal.SIGTERM, task.cancel)
        with contextlib.suppress(asyncio.CancelledError):
            await serve(config, keys, plan, auth=auth, signer=signer, host=host, port=port,
                        interval_s=args.interval, stale_after_s=args.stale,
                        background=background, duration_s=args.duration)

    with contextlib.suppress(KeyboardInterrupt):
        asyncio.run(go())
    return 0

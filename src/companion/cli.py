"""The `companion` command line: one drone's agent.

    companion --sysid 1 --link udpin:127.0.0.1:14540 --plan plan/

Exit status: 0 when the mission ended with the drone landed, 1 when it ended otherwise (a failure
or a signal), 2 for bad input (configuration, link string, plan), with a one-line message.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import logging
import signal
import sys
from pathlib import Path

from companion.agent import Agent
from companion.config import AgentConfig, load_config
from swarmcore.bus import BusConfig
from swarmcore.errors import ConfigError, PlanError, SwarmError
from swarmcore.logsetup import configure_logging
from swarmcore.plan import Plan, load_plan

logger = logging.getLogger("companion")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="companion", description="One drone's agent of the SAR swarm (NSB control)."
    )
    p.add_argument("--config", type=Path, help="YAML configuration file (flags override it)")
    p.add_argument("--sysid", type=int, help="MAVLink system id of this drone's autopilot")
    p.add_argument("--link",
                   help="autopilot link, e.g. udpin:127.0.0.1:14540 or /dev/ttyAMA0,921600")
    p.add_argument("--plan", type=Path, help="plan directory (plan.yaml) or plan file")
    p.add_argument("--log-dir", type=Path, help="flight log and .tlog folder (default logs/)")
    p.add_argument("--scenario", type=Path, help="simulated detector scenario (simulation only)")
    p.add_argument("--bus-config", type=Path, help="zenoh settings file (default: loopback only)")
    p.add_argument("--connect", action="append", help="zenoh endpoint to connect to (repeatable)")
    p.add_argument("--listen", action="append", help="zenoh endpoint to listen on (repeatable)")
    p.add_argument("--signing-key-file", type=Path, help="MAVLink 2 signing key (64 hex digits)")
    p.add_argument("--wait-start", action="store_const", const=True, dest="wait_for_start",
                   help="wait for a start command from the ground station before taking off")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override any configuration key (dotted for sections), repeatable")
    p.add_argument("--log-level", default="INFO", help="DEBUG, INFO, WARNING (default INFO)")
    return p


def _plan_path(path: Path) -> Path:
    return path / "plan.yaml" if path.is_dir() else path


def build(args: argparse.Namespace) -> tuple[AgentConfig, Plan]:
    flags = {
        "sysid": args.sysid, "link": args.link, "plan": args.plan, "log_dir": args.log_dir,
        "scenario": args.scenario, "signing_key_file": args.signing_key_file,
        "wait_for_start": args.wait_for_start,
    }
    bus: dict[str, object] = {}
    if args.bus_config is not None:
        bus = BusConfig.from_file(args.bus_config).model_dump()
    if args.connect:
        bus["connect"] = args.connect
    if args.listen:
        bus["listen"] = args.listen
    if bus:
        flags["bus"] = bus
    config = load_config(args.config, flags, args.set)
    if config.plan is None:
        raise ConfigError("no plan: give --plan DIR (plan distribution over zenoh: issue 6)")
    plan = load_plan(_plan_path(config.plan))
    plan.drone(config.sysid)  # PlanError when the plan has no entry for this drone
    config.signing_key()  # a bad key file fails here, before anything is opened
    return config, plan


async def _main(agent: Agent) -> str:
    loop = asyncio.get_running_loop()
    task = asyncio.current_task()
    assert task is not None
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError):
            loop.add_signal_handler(sig, task.cancel)
    try:
        return await agent.run()
    except asyncio.CancelledError:
        return "stopped by a signal"


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        config, plan = build(args)
    except (ConfigError, PlanError) as exc:
        print(f"companion: {exc}", file=sys.stderr)
        return 2
    configure_logging(args.log_level, drone_id=config.sysid)
    try:
        agent = Agent(config, plan)
        reason = asyncio.run(_main(agent))
    except (ConfigError, PlanError) as exc:
        print(f"companion: {exc}", file=sys.stderr)
        return 2
    except SwarmError as exc:
        logger.error("mission failed: %s", exc)
        return 1
    logger.info("mission ended: %s", reason)
    return 0 if reason == "landed" else 1


if __name__ == "__main__":
    sys.exit(main())

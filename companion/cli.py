"""The `companion` command line: one drone's agent.

    companion --sysid 1 --link udpin:127.0.0.1:14540 --plan plan/
    companion --sysid 1 --link udpin:127.0.0.1:14540 --connect tcp/10.0.0.1:7447

With `--plan` the agent flies that plan. Without it, the companion opens the bus and waits (up to
`--plan-wait` seconds) for the ground station's offer (`groundstation distribute`), checks it,
saves it to `--plan-cache` (default LOG_DIR/plan_drone<sysid>.yaml), acknowledges it, then flies
it (`companion.comms.plan_intake`). `--reuse-plan` flies the cached plan at once; when no offer
comes in time, the cached plan is flown if there is one (a restart without the ground station),
else the companion stops with an error. While flying, offers of the plan in use are acknowledged
again and any other is rejected ("mission in progress").

Plan offers and commands are obeyed only when signed by the ground station's key
(swarmcore.auth): the one in `--gs-key FILE` (64 hex digits, `groundstation keys`; or the
configuration's `gs_key_file`), else with
`--plan` the one that plan names, else the one pinned with the first plan accepted over the bus
(kept beside the plan cache, `<cache>.gs_key`), else the one the first offered plan names (then
pinned). Without any key every command is refused.

After a return on energy the agent does not end: it waits on the ground (phase await_swap) with
its patrol's progress in STATE_DIR/progress_drone<sysid>.json until the battery reads fresh and
the operator sends `groundstation operate resume`; a restart with that file waits the same way.

Exit status: 0 when the mission ended with the drone landed, 1 when it ended otherwise (a failure,
no plan offered in time, or a signal), 2 for bad input (configuration, link string, plan), with a
one-line message.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import logging
import signal
import sys
from pathlib import Path

from companion.agent import Agent, HomeNotFlyable
from companion.comms.plan_intake import (
    PlanCache,
    PlanWaitTimeout,
    answer_offers_in_flight,
    wait_for_plan,
)
from companion.config import AgentConfig, load_config
from swarmcore.bus import Bus, BusConfig
from swarmcore.errors import ConfigError, PlanError, SwarmError
from swarmcore.logsetup import configure_logging
from swarmcore.plan import Plan, load_plan
from swarmcore.wire import Keys

DEFAULT_PLAN_WAIT_S = 600.0

logger = logging.getLogger("companion")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="companion", description="One drone's agent of the SAR swarm (NSB control)."
    )
    p.add_argument("--config", type=Path, help="YAML configuration file (flags override it)")
    p.add_argument("--sysid", type=int, help="MAVLink system id of this drone's autopilot")
    p.add_argument("--link",
                   help="autopilot link, e.g. udpin:127.0.0.1:14540 or /dev/ttyAMA0,921600")
    p.add_argument("--plan", type=Path,
                   help="plan directory (plan.yaml) or plan file; absent: wait for an offer")
    p.add_argument("--plan-wait", type=float, default=DEFAULT_PLAN_WAIT_S, metavar="S",
                   help="without --plan: seconds to wait for the ground station's offer "
                   f"(default {DEFAULT_PLAN_WAIT_S:g})")
    p.add_argument("--plan-cache", type=Path, metavar="FILE",
                   help="where an accepted plan is kept (default LOG_DIR/plan_drone<sysid>.yaml)")
    p.add_argument("--reuse-plan", action="store_true",
                   help="without --plan: fly the cached plan at once if there is one")
    p.add_argument("--mission", help="without --plan: accept offers of this mission id only")
    p.add_argument("--log-dir", type=Path, help="flight log and .tlog folder (default logs/)")
    p.add_argument("--state-dir", type=Path,
                   help="the patrol's progress across a battery swap or a restart "
                   "(default LOG_DIR/state)")
    p.add_argument("--scenario", type=Path, help="simulated detector scenario (simulation only)")
    p.add_argument("--bus-config", type=Path, help="zenoh settings file (default: loopback only)")
    p.add_argument("--connect", action="append", help="zenoh endpoint to connect to (repeatable)")
    p.add_argument("--listen", action="append", help="zenoh endpoint to listen on (repeatable)")
    p.add_argument("--signing-key-file", type=Path, help="MAVLink 2 signing key (64 hex digits)")
    p.add_argument("--node-key", type=Path, metavar="FILE", dest="node_key_file",
                   help="this drone's node key (droneN_x25519.key, groundstation keys "
                   "add-drone): tags what it publishes (default "
                   "$XDG_CONFIG_HOME/sar-swarm/drone<sysid>_x25519.key)")
    p.add_argument("--gs-key", type=Path, metavar="FILE",
                   help="the ground station's public key (gs_ed25519.pub): trust only it for "
                   "plans and commands (default: the plan's, or the one pinned)")
    p.add_argument("--wait-start", action="store_const", const=True, dest="wait_for_start",
                   help="wait for a start command from the ground station before taking off")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override any configuration key (dotted for sections), repeatable")
    p.add_argument("--log-level", default="INFO", help="DEBUG, INFO, WARNING (default INFO)")
    return p


def _plan_path(path: Path) -> Path:
    return path / "plan.yaml" if path.is_dir() else path


def build(args: argparse.Namespace) -> tuple[AgentConfig, Plan | None]:
    """The configuration, and the plan from --plan (None: it is to be offered over the bus)."""
    flags = {
        "sysid": args.sysid, "link": args.link, "plan": args.plan, "log_dir": args.log_dir,
        "state_dir": args.state_dir,
        "scenario": args.scenario, "signing_key_file": args.signing_key_file,
        "node_key_file": args.node_key_file, "gs_key_file": args.gs_key,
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
    if not args.plan_wait > 0.0:
        raise ConfigError(f"--plan-wait {args.plan_wait}: must be positive")
    if args.mission is not None:
        try:
            Keys(args.mission)
        except ValueError as exc:
            raise ConfigError(f"--mission: {exc}") from None
    config.signing_key()  # a bad key file fails here, before anything is opened
    gs_key = config.gs_key()
    config.node_key()
    if config.plan is None:
        return config, None
    plan = load_plan(_plan_path(config.plan))
    plan.drone(config.sysid)  # PlanError when the plan has no entry for this drone
    if gs_key is not None:
        plan = plan.model_copy(update={"ground_station_key": gs_key})
    return config, plan


def plan_cache(args: argparse.Namespace, config: AgentConfig) -> PlanCache:
    if args.plan_cache is not None:
        return PlanCache(args.plan_cache)
    return PlanCache.default(config.log_dir, config.sysid)


async def receive_plan(args: argparse.Namespace, config: AgentConfig) -> Plan:
    """The plan offered over the bus (or the cached one), acknowledged; see the docstring."""
    async with Bus.open(config.bus) as bus:
        result = await wait_for_plan(
            bus, config.sysid, timeout_s=args.plan_wait, mission=args.mission,
            cache=plan_cache(args, config), reuse_cached=args.reuse_plan,
            trusted_key=config.gs_key(),
            envelope=config.envelope, node_key=config.node_key(),
        )
    logger.info("plan %s of mission %s (from the %s)", result.digest[:12],
                result.plan.mission_id, result.source)
    return result.plan


async def fly(config: AgentConfig, plan: Plan) -> str:
    """Run the agent; answer plan offers received meanwhile. Returns why the mission ended."""
    agent = Agent(config, plan)
    guard = asyncio.create_task(
        answer_offers_in_flight(lambda: agent.comms, plan, config.sysid), name="plan-guard"
    )
    try:
        return await agent.run()
    finally:
        guard.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await guard


async def _main(args: argparse.Namespace, config: AgentConfig, plan: Plan | None) -> str:
    loop = asyncio.get_running_loop()
    task = asyncio.current_task()
    assert task is not None
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError):
            loop.add_signal_handler(sig, task.cancel)
    try:
        if plan is None:
            plan = await receive_plan(args, config)
            plan.drone(config.sysid)
        return await fly(config, plan)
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
        reason = asyncio.run(_main(args, config, plan))
    except (ConfigError, PlanError) as exc:
        print(f"companion: {exc}", file=sys.stderr)
        return 2
    except PlanWaitTimeout as exc:
        print(f"companion: {exc}", file=sys.stderr)
        return 1
    except HomeNotFlyable as exc:
        print(f"companion: refusing to fly: {exc}", file=sys.stderr)
        return 2
    except SwarmError as exc:
        logger.error("mission failed: %s", exc)
        return 1
    logger.info("mission ended: %s", reason)
    # Landed is landed, whoever landed it: a restart must never take off again by itself.
    return 0 if reason.startswith("landed") else 1


if __name__ == "__main__":
    sys.exit(main())

"""`groundstation distribute PLAN_DIR`: hand each drone its plan over zenoh, have it acknowledged.

    groundstation distribute plan/ --connect tcp/10.0.0.11:7447 --timeout 120

For each drone of the plan the ground station publishes a `PlanOffer` on
`sar/<m>/drone/<id>/plan` and waits for a `PlanAck` on `sar/<m>/drone/<id>/plan_ack`:

- the offer carries the plan YAML (`plan_text`) and `digest` = `drone_digest(plan, id)`: the
  sha256 of the mission header (id, origin, parameters) and that drone's part. That is what the
  drone acknowledges and what its flight log records at start, so the ack, the log and the plan
  on disk can be matched. The text carries the whole plan (teammates' regions and start points
  give every drone the swarm's keep-in polygon); when that would exceed the wire's 1 MiB limit,
  teammates' trajectories are cut to their first and last knots (`make_offers`: a drone flies
  only its own trajectory, and `drone_digest` does not change). Still too large: a `PlanError`.
- an offer not yet answered is sent again every `resend_s`; a drone whose liveliness token
  (`sar/<m>/alive/<id>`) appears is offered its plan at once (a late start); a drone whose token
  vanishes after it had answered waits again and is re-offered (a restart: the new process
  listens for its plan without a token);
- an acknowledgement names the digest it answers: accepted with the offered digest = the drone
  has the plan; rejected = the drone said why (its `reason`: a digest mismatch, a plan it cannot
  read, a mission in progress); an answer to another digest is ignored (logged).

Every offer is signed with the ground station's key (`--key-dir`, `groundstation keys`), each
put with a fresh seq and signing time (swarmcore.auth), and the plan offered names the key's
public half (`Plan.ground_station_key`): a drone pins it with its first plan and from then on
obeys only offers and commands that key signed. A plan that names another key is refused here.
The plan offered also lists every node's key (`Plan.node_keys`, swarmcore.nodeauth): the
command adds those of `--key-dir` (`gs_x25519.key`, `droneN_x25519.key`), making the missing ones
there and saying so (each drone needs its own private key, `companion --node-key`). Drones accept
each other's states and alerts only when tagged with those keys.

It ends when every drone has answered (or at the timeout). The command prints a table and exits
0 only when every drone accepted. `distribute()` is the same as an importable coroutine.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import Any

import yaml

from groundstation.keys import add_key_argument, key_dir_from, signer_from
from swarmcore.auth import Signer
from swarmcore.bus import Bus, BusConfig, LivelinessChange, QueueMode, Subscription
from swarmcore.errors import ConfigError, PlanError
from swarmcore.nodeauth import (
    CheckedDecoder,
    NodeAuth,
    ensure_node_keys,
    ground_station_auth,
    node_key_name,
)
from swarmcore.plan import DronePlan, Plan, Trajectory, drone_digest, load_plan
from swarmcore.wire import (
    GROUND_STATION_ID,
    MAX_PAYLOAD_BYTES,
    Channel,
    Keys,
    PlanAck,
    PlanOffer,
    WireModel,
    encode,
)

logger = logging.getLogger(__name__)

NAME = "distribute"
DEFAULT_TIMEOUT_S = 60.0
DEFAULT_RESEND_S = 1.0


# ---------------------------------------------------------------------- offers (pure)
def _represent_list(dumper: yaml.SafeDumper, data: list[Any]) -> yaml.Node:
    flow = all(isinstance(v, int | float) and not isinstance(v, bool) for v in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)


def _offer_dumper() -> type[Any]:
    """plan_to_yaml's layout (lists of numbers on one line), with libyaml's emitter if present:
    the offers of a large swarm are written in seconds instead of minutes. The digest is of the
    plan's content, not of this text."""
    base = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
    dumper: type[Any] = type("_OfferDumper", (base,), {})
    dumper.add_representer(list, _represent_list)
    return dumper


_OFFER_DUMPER = _offer_dumper()


def offer_yaml(plan: Plan) -> str:
    """The plan as YAML text for an offer (`swarmcore.plan.plan_from_yaml` reads it back)."""
    data = plan.model_dump(mode="json")
    data["drones"] = {int(k): v for k, v in data["drones"].items()}
    return yaml.dump(data, Dumper=_OFFER_DUMPER, sort_keys=False, default_flow_style=False,
                     width=120)


def _trimmed(entry: DronePlan) -> DronePlan:
    """A teammate's entry with its trajectory cut to its first and last knots (no metrics)."""
    knots = entry.trajectory.knots
    short = knots if len(knots) <= 2 else [knots[0], knots[-1]]
    return entry.model_copy(update={"trajectory": Trajectory(knots=short), "metrics": None})


def _offer_for(plan: Plan, sysid: int, text: str, seq: int) -> PlanOffer:
    return PlanOffer(
        sender=GROUND_STATION_ID,
        seq=seq,
        t_s=0.0,
        mission_id=plan.mission_id,
        drone_id=sysid,
        digest=drone_digest(plan, sysid),
        plan_text=text,
    )


def _fits(plan: Plan, sysid: int, text: str) -> PlanOffer | None:
    """The offer carrying `text`, or None if its encoding would exceed the wire's limit."""
    if len(text) > MAX_PAYLOAD_BYTES:
        return None
    offer = _offer_for(plan, sysid, text, 0)
    return offer if len(encode(offer)) <= MAX_PAYLOAD_BYTES else None


def make_offers(plan: Plan, sysids: Iterable[int] | None = None) -> dict[int, PlanOffer]:
    """The `PlanOffer` of each drone (default: every drone of the plan). Its text is the whole
    plan if that fits the wire's limit, else the plan with teammates' trajectories cut to their
    first and last knots and their metrics dropped (a drone flies only its own trajectory; the
    digest, `drone_digest`, is the same either way). PlanError if even that does not fit, or if
    the plan has no entry for a drone."""
    targets = sorted(plan.drones) if sysids is None else sorted(set(sysids))
    for sysid in targets:
        plan.drone(sysid)
    # JSON is written fast and is smaller than the YAML: if it is over the limit, so is the YAML
    whole = offer_yaml(plan) if len(plan.model_dump_json()) <= MAX_PAYLOAD_BYTES else None
    offers: dict[int, PlanOffer] = {}
    trimmed: dict[int, DronePlan] | None = None
    for sysid in targets:
        offer = None if whole is None else _fits(plan, sysid, whole)
        if offer is None:
            if trimmed is None:
                trimmed = {k: _trimmed(v) for k, v in plan.drones.items()}
            drones = {k: (plan.drones[k] if k == sysid else v) for k, v in trimmed.items()}
            reduced = plan.model_copy(update={"drones": drones})
            offer = _fits(reduced, sysid, offer_yaml(reduced))
            if offer is None:
                raise PlanError(
                    f"the plan offer for drone {sysid} exceeds the wire's limit of "
                    f"{MAX_PAYLOAD_BYTES} bytes even without teammates' trajectories"
                )
            logger.info("drone %d: plan offer reduced (teammates' trajectories cut), %d chars",
                        sysid, len(offer.plan_text))
        offers[sysid] = offer
    return offers


def with_key(plan: Plan, public_key_hex: str) -> Plan:
    """The plan naming the ground station key `public_key_hex`; PlanError if it names another."""
    if plan.ground_station_key not in (None, public_key_hex):
        raise PlanError(
            f"the plan names ground station key {plan.ground_station_key[:12]}, but this "
            f"ground station signs with {public_key_hex[:12]} (see groundstation keys)"
        )
    return plan.model_copy(update={"ground_station_key": public_key_hex})


def with_node_keys(plan: Plan, key_dir: Path) -> tuple[Plan, list[int]]:
    """The plan listing the node keys (swarmcore.nodeauth) of the ground station and of every
    drone in `key_dir`, made there for the nodes without one: (plan, the nodes made)."""
    keys, made = ensure_node_keys(key_dir, [GROUND_STATION_ID, *plan.drones])
    return plan.model_copy(update={"node_keys": keys}), made


def make_offer(plan: Plan, sysid: int, seq: int = 0) -> PlanOffer:
    """The `PlanOffer` for drone `sysid` (see `make_offers`)."""
    return make_offers(plan, [sysid])[sysid].model_copy(update={"seq": seq})


# ---------------------------------------------------------------------- bookkeeping (pure)
class DeliveryStatus(StrEnum):
    WAITING = "waiting"  # not yet offered
    OFFERED = "offered"  # offered, no answer yet
    ACCEPTED = "accepted"
    REJECTED = "rejected"


@dataclass
class Delivery:
    """Where one drone stands. Times are the tracker's clock (monotonic seconds)."""

    sysid: int
    digest: str
    status: DeliveryStatus = DeliveryStatus.WAITING
    offers: int = 0
    last_offer_s: float | None = None
    answered_s: float | None = None
    reason: str = ""
    alive: bool = False
    restarts: int = 0  # times its liveliness token vanished after it had answered

    @property
    def answered(self) -> bool:
        return self.status in (DeliveryStatus.ACCEPTED, DeliveryStatus.REJECTED)


@dataclass
class DistributionTracker:
    """Who has been offered what and who answered; decides which offers are due. No I/O."""

    digests: dict[int, str]
    resend_s: float = DEFAULT_RESEND_S
    deliveries: dict[int, Delivery] = field(init=False)

    def __post_init__(self) -> None:
        if not self.resend_s > 0.0:
            raise ValueError("resend_s must be positive")
        self.deliveries = {s: Delivery(s, d) for s, d in sorted(self.digests.items())}

    def due(self, now_s: float) -> list[int]:
        """Drones to offer now: never offered, or unanswered for `resend_s` since the last."""
        return [
            d.sysid
            for d in self.deliveries.values()
            if not d.answered
            and (d.last_offer_s is None or now_s - d.last_offer_s >= self.resend_s)
        ]

    def offered(self, sysid: int, now_s: float) -> None:
        d = self.deliveries[sysid]
        d.offers += 1
        d.last_offer_s = now_s
        if d.status is DeliveryStatus.WAITING:
            d.status = DeliveryStatus.OFFERED

    def acknowledged(self, ack: PlanAck, now_s: float) -> bool:
        """File an acknowledgement; False (ignored) if it is not for a drone or digest offered."""
        d = self.deliveries.get(ack.sender)
        if d is None or d.offers == 0 or ack.digest != d.digest:
            return False
        if d.answered and (d.status is DeliveryStatus.ACCEPTED) == ack.accepted:
            return True  # a repeat of the answer already filed
        d.status = DeliveryStatus.ACCEPTED if ack.accepted else DeliveryStatus.REJECTED
        d.reason = ack.reason
        d.answered_s = now_s
        return True

    def liveliness(self, sysid: int, alive: bool) -> bool:
        """A drone's token appeared or vanished; True when it is due for an offer at once.

        Appearing: a drone not yet answered is offered at once (a late start). Vanishing: a
        drone that had answered waits again (a restart may have lost the plan; its new process
        listens without a token until it holds a plan) and is re-offered at the interval."""
        d = self.deliveries.get(sysid)
        if d is None:
            return False
        d.alive = alive
        if alive:
            if d.answered:
                return False
            d.last_offer_s = None
            return True
        if d.answered:
            d.restarts += 1
            d.status = DeliveryStatus.OFFERED
            d.reason = ""
            d.answered_s = None
            d.last_offer_s = None
            return True
        return False

    @property
    def finished(self) -> bool:
        return all(d.answered for d in self.deliveries.values())

    @property
    def all_accepted(self) -> bool:
        return all(d.status is DeliveryStatus.ACCEPTED for d in self.deliveries.values())


@dataclass(frozen=True)
class DistributionResult:
    mission_id: str
    deliveries: dict[int, Delivery]
    elapsed_s: float
    timed_out: bool

    @property
    def ok(self) -> bool:
        return all(d.status is DeliveryStatus.ACCEPTED for d in self.deliveries.values())

    @property
    def accepted(self) -> list[int]:
        return [s for s, d in self.deliveries.items() if d.status is DeliveryStatus.ACCEPTED]

    @property
    def missing(self) -> list[int]:
        return [s for s, d in self.deliveries.items() if d.status is not DeliveryStatus.ACCEPTED]


def render_table(result: DistributionResult) -> str:
    """The result as a text table, one drone a line."""
    lines = [
        f"mission {result.mission_id}: {len(result.accepted)}/{len(result.deliveries)} "
        f"drones hold their plan ({result.elapsed_s:.1f} s)",
        f"{'drone':>5}  {'status':<9} {'offers':>6}  {'digest':<12}  reason",
    ]
    for d in result.deliveries.values():
        reason = d.reason
        if d.status is DeliveryStatus.OFFERED:
            reason = reason or "no answer"
        elif d.status is DeliveryStatus.WAITING:
            reason = "never offered"
        lines.append(f"{d.sysid:>5}  {d.status.value:<9} {d.offers:>6}  {d.digest[:12]}  {reason}")
    return "\n".join(lines)


# ---------------------------------------------------------------------- the coroutine
async def distribute(
    bus: Bus,
    plan: Plan,
    sysids: Iterable[int] | None = None,
    *,
    signer: Signer,
    auth: NodeAuth | None,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    resend_s: float = DEFAULT_RESEND_S,
    on_change: Callable[[Delivery], None] | None = None,
) -> DistributionResult:
    """Offer each drone of `sysids` (default: every drone of the plan) its plan on `bus` until
    every one has answered or `timeout_s` has passed. `on_change` is called with a drone's
    delivery each time an answer is filed. Each offer is signed by `signer`, whose public key
    the plan offered names. Answers count only when tagged by their drone for `auth` (the
    ground station's node key, swarmcore.nodeauth). Never raises for what drones send."""
    if not timeout_s > 0.0:
        raise ValueError("timeout_s must be positive")
    targets = sorted(plan.drones) if sysids is None else sorted(set(sysids))
    keys = Keys(plan.mission_id)
    plan = with_key(plan, signer.public_key_hex)
    unkeyed = sorted(set(plan.drones) - set(plan.node_keys or ()))
    if unkeyed:
        raise PlanError(f"the plan lists no node key for drones {unkeyed} (with_node_keys): "
                        "their teammates could not check what they publish")
    offers = make_offers(plan, targets)  # PlanError before anything is sent
    tracker = DistributionTracker({s: o.digest for s, o in offers.items()}, resend_s)
    decoder = CheckedDecoder(keys, auth)
    start_s = time.monotonic()
    deadline_s = start_s + timeout_s
    bus.declare_token(keys.alive("gs"))
    acks: Subscription[WireModel] = bus.subscribe_decoded(
        keys.all_drones(Channel.PLAN_ACK),
        decoder.decode,
        QueueMode.FIFO,
    )
    alive: Subscription[LivelinessChange] = bus.subscribe_liveliness(keys.all_alive)
    try:
        while not tracker.finished:
            now_s = time.monotonic()
            if now_s >= deadline_s:
                break
            while (change := alive.get_nowait()) is not None:
                sysid = keys.parse_alive(change.key)
                if sysid is not None and tracker.liveliness(sysid, change.alive):
                    logger.info("drone %d: liveliness token %s; offering its plan", sysid,
                                "appeared" if change.alive else "vanished")
            for sysid in tracker.due(now_s):
                key = keys.drone(sysid, Channel.PLAN)
                bus.put(key, encode(signer.sign(offers[sysid], key)))
                tracker.offered(sysid, now_s)
            while (message := acks.get_nowait()) is not None:
                if not isinstance(message, PlanAck):
                    continue
                if tracker.acknowledged(message, now_s):
                    delivery = tracker.deliveries[message.sender]
                    logger.info(
                        "drone %d: %s %s", delivery.sysid, delivery.status.value, delivery.reason
                    )
                    if on_change is not None:
                        on_change(delivery)
                else:
                    logger.info(
                        "drone %d: ignored an answer about digest %s",
                        message.sender,
                        message.digest[:12],
                    )
            if tracker.finished:
                break
            await asyncio.sleep(min(0.05, resend_s / 4, max(0.0, deadline_s - time.monotonic())))
    finally:
        acks.close()
        alive.close()
    elapsed_s = time.monotonic() - start_s
    return DistributionResult(
        plan.mission_id, tracker.deliveries, elapsed_s, timed_out=not tracker.finished
    )


# ---------------------------------------------------------------------- command line
def add_bus_arguments(p: argparse.ArgumentParser) -> None:
    """--connect / --listen / --bus-config, shared by the operating commands."""
    p.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="zenoh endpoint to connect to, e.g. tcp/10.0.0.11:7447 (repeatable)",
    )
    p.add_argument(
        "--listen",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="zenoh endpoint to listen on (repeatable; default tcp/127.0.0.1:any)",
    )
    p.add_argument(
        "--bus-config",
        type=Path,
        metavar="FILE",
        help="zenoh settings file (docs/comms.md); flags override it",
    )


def _one_line(exc: ConfigError) -> ConfigError:
    """A configuration error on one line (pydantic's messages span several)."""
    parts = [line.strip() for line in str(exc).splitlines()]
    return ConfigError(" ".join(p for p in parts if p and not p.startswith("For further")))


def bus_config_from(args: argparse.Namespace) -> BusConfig:
    """The bus configuration: the file (if any), then --connect / --listen."""
    update: dict[str, list[str]] = {}
    if args.connect:
        update["connect"] = list(args.connect)
    if args.listen:
        update["listen"] = list(args.listen)
    try:
        config = BusConfig() if args.bus_config is None else BusConfig.from_file(args.bus_config)
        return config if not update else BusConfig.from_dict({**config.model_dump(), **update})
    except ConfigError as exc:
        raise _one_line(exc) from None


def plan_file(path: Path) -> Path:
    return path / "plan.yaml" if path.is_dir() else path


def parse_sysids(text: str | None, plan: Plan) -> list[int]:
    if not text:
        return sorted(plan.drones)
    try:
        sysids = sorted({int(part) for part in text.split(",") if part.strip()})
    except ValueError:
        raise ConfigError(f"bad --drones {text!r}: expected ids like 1,2,3") from None
    unknown = [s for s in sysids if s not in plan.drones]
    if unknown or not sysids:
        raise ConfigError(f"--drones {text!r}: the plan has drones {sorted(plan.drones)}")
    return sysids


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        NAME,
        help="hand each drone its plan over zenoh and have it acknowledged",
        description="Offer each drone its plan (PlanOffer), re-offer until it acknowledges the "
        "exact digest (PlanAck), print who holds it. Exit 0 only if every drone accepted.",
    )
    p.add_argument("plan_dir", type=Path, metavar="PLAN_DIR", help="plan directory or plan.yaml")
    add_bus_arguments(p)
    add_key_argument(p)
    p.add_argument(
        "--timeout",
        type=float,
        default=DEFAULT_TIMEOUT_S,
        help=f"seconds to wait for every answer (default {DEFAULT_TIMEOUT_S:g})",
    )
    p.add_argument(
        "--resend",
        type=float,
        default=DEFAULT_RESEND_S,
        help=f"seconds between offers to an unanswered drone (default {DEFAULT_RESEND_S:g})",
    )
    p.add_argument("--drones", help="only these drones, comma separated (default: all)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if not args.timeout > 0 or not args.resend > 0:
        raise ConfigError("--timeout and --resend must be positive")
    plan = load_plan(plan_file(args.plan_dir))
    sysids = parse_sysids(args.drones, plan)
    config = bus_config_from(args)
    signer = signer_from(args)
    key_dir = key_dir_from(args)
    plan, made = with_node_keys(plan, key_dir)
    auth = ground_station_auth(key_dir, plan.mission_id, plan.drones)
    for node in made:
        print(f"distribute: made node key {key_dir / node_key_name(node)} (0600): copy it to "
              f"drone {node} (companion --node-key)" if node else
              f"distribute: made the ground station's node key {key_dir / node_key_name(node)}",
              flush=True)

    def show(delivery: Delivery) -> None:
        print(
            f"distribute: drone {delivery.sysid} {delivery.status.value}"
            f"{': ' + delivery.reason if delivery.reason else ''}",
            flush=True,
        )

    async def go() -> DistributionResult:
        async with Bus.open(config) as bus:
            return await distribute(
                bus, plan, sysids, signer=signer, auth=auth, timeout_s=args.timeout,
                resend_s=args.resend,
                on_change=show,
            )

    print(f"distribute: mission {plan.mission_id}, drones {sysids}", flush=True)
    result = asyncio.run(go())
    print(render_table(result))
    if not result.ok:
        what = "timed out" if result.timed_out else "not every drone accepted"
        print(f"distribute: {what}; without the plan: {result.missing}", file=sys.stderr)
        return 1
    return 0

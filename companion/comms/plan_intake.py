"""A drone receiving its plan from the ground station (the drone side of `groundstation
distribute`), and keeping the last plan it accepted.

    result = await wait_for_plan(bus, sysid=1, timeout_s=300, cache=PlanCache(path))
    agent = Agent(config, result.plan)

`wait_for_plan` listens on `sar/<m>/drone/<sysid>/plan` (any mission `<m>` unless one is given),
and answers every offer on `sar/<m>/drone/<sysid>/plan_ack` with a `PlanAck` naming the offer's
digest:

- accepted when the offer's plan text parses as a plan, is of the offer's mission, has an entry
  for this drone, and `drone_digest(plan, sysid)` equals the offer's digest (the digest covers
  the mission header and this drone's part; see groundstation.distribute);
- rejected otherwise, with the reason (`validate_offer`), and it goes on waiting.

An accepted plan is saved atomically to the cache (`PlanCache`) before it is acknowledged, so a
drone that acknowledged a plan holds it on disk. With `reuse_cached`, a valid cached plan is used
at once; when no offer is accepted within `timeout_s`, the cached plan is used if there is one
(a restart without the ground station), else `PlanWaitTimeout`.

The intake declares no liveliness token: the drone's token is its agent's (`DroneComms`); a
token from the intake would vanish at the hand-over, which teammates would take for a lost drone.
The ground station re-offers at an interval, so a drone that starts listening late still gets
its plan.

While the agent flies, `answer_offers_in_flight` answers further offers: accepted when the digest
is the one of the plan in use, else rejected with "mission in progress".
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from companion.comms.drone_comms import DroneComms
from swarmcore.bus import Bus, BusError, BusSample, QueueMode
from swarmcore.errors import PlanError, SwarmError
from swarmcore.plan import Plan, drone_digest, load_plan, plan_from_yaml, save_plan
from swarmcore.wire import Channel, Keys, PlanAck, PlanOffer, WireDecoder, encode

logger = logging.getLogger(__name__)

OFFER_QUEUE = 16  # offers waiting to be read (each up to 1 MiB)
MAX_MISSIONS = 32  # decoders kept for missions seen on the wildcard key


class PlanRejected(SwarmError):
    """An offered plan this drone will not fly; `reason` goes back in the PlanAck."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


class PlanWaitTimeout(SwarmError):
    """No acceptable plan offer arrived in time, and no cached plan to fall back on."""


def validate_offer(offer: PlanOffer, sysid: int) -> Plan:
    """The plan an offer carries, if this drone can fly it; PlanRejected(reason) if not."""
    if offer.drone_id != sysid:
        raise PlanRejected(f"offer is for drone {offer.drone_id}, this is drone {sysid}")
    try:
        plan = plan_from_yaml(offer.plan_text, source="offer")
    except PlanError as exc:
        raise PlanRejected(f"plan does not load: {exc}"[:500]) from None
    if plan.mission_id != offer.mission_id:
        raise PlanRejected(
            f"plan is of mission {plan.mission_id!r}, offer of {offer.mission_id!r}"[:500]
        )
    if sysid not in plan.drones:
        raise PlanRejected(f"plan has no entry for drone {sysid} (has {sorted(plan.drones)})")
    digest = drone_digest(plan, sysid)
    if digest != offer.digest:
        raise PlanRejected(
            f"digest mismatch: offer says {offer.digest[:12]}, plan text gives {digest[:12]}"
        )
    return plan


def answer_in_flight(offer: PlanOffer, plan_in_use: Plan, sysid: int) -> tuple[bool, str]:
    """(accepted, reason) for an offer received while flying `plan_in_use`."""
    if offer.digest == drone_digest(plan_in_use, sysid):
        return True, ""
    return False, f"mission in progress (flying plan {drone_digest(plan_in_use, sysid)[:12]})"


@dataclass(frozen=True)
class PlanCache:
    """The last plan this drone accepted, one YAML file (written atomically)."""

    path: Path

    @classmethod
    def default(cls, log_dir: Path, sysid: int) -> PlanCache:
        return cls(log_dir / f"plan_drone{sysid}.yaml")

    def save(self, plan: Plan) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        save_plan(plan, self.path)

    def load(self, sysid: int, mission: str | None = None) -> Plan | None:
        """The cached plan if there is a valid one for `sysid` (and `mission`), else None."""
        if not self.path.exists():
            return None
        try:
            plan = load_plan(self.path)
        except PlanError as exc:
            logger.warning("drone %d: cached plan unusable: %s", sysid, exc)
            return None
        if sysid not in plan.drones or (mission is not None and plan.mission_id != mission):
            logger.warning("drone %d: cached plan %s is not for this drone or mission", sysid,
                           self.path)
            return None
        return plan


@dataclass
class IntakeResult:
    plan: Plan
    digest: str  # drone_digest(plan, sysid)
    source: str  # "offer", "cache"
    rejected: list[str] = field(default_factory=list)  # reasons given for offers refused


class _OfferDecoder:
    """Decodes plan offers from any mission's key (one WireDecoder per mission seen)."""

    def __init__(self, mission: str | None) -> None:
        self._decoders: dict[str, WireDecoder] = {}
        if mission is not None:
            self._decoders[mission] = WireDecoder(Keys(mission))
        self._fixed = mission is not None
        self.dropped = 0

    def decode(self, sample: BusSample) -> PlanOffer | None:
        parts = sample.key.split("/")
        mission = parts[1] if len(parts) > 1 else ""
        decoder = self._decoders.get(mission)
        if decoder is None and not self._fixed and len(self._decoders) < MAX_MISSIONS:
            try:
                decoder = self._decoders[mission] = WireDecoder(Keys(mission))
            except ValueError:
                decoder = None
        message = None if decoder is None else decoder.decode(sample.key, sample.payload)
        if not isinstance(message, PlanOffer):
            self.dropped += 1
            return None
        return message


class _Acker:
    def __init__(self, bus: Bus, sysid: int) -> None:
        self._bus = bus
        self._sysid = sysid
        self._seq = 0
        self._t0 = time.monotonic()

    def send(self, mission: str, digest: str, accepted: bool, reason: str = "") -> None:
        self._seq += 1
        ack = PlanAck(sender=self._sysid, seq=self._seq, t_s=time.monotonic() - self._t0,
                      digest=digest, accepted=accepted, reason=reason[:500])
        try:
            self._bus.put(Keys(mission).drone(self._sysid, Channel.PLAN_ACK), encode(ack))
        except BusError as exc:
            logger.warning("drone %d: plan acknowledgement not sent: %s", self._sysid, exc)


async def wait_for_plan(
    bus: Bus,
    sysid: int,
    *,
    timeout_s: float,
    mission: str | None = None,
    cache: PlanCache | None = None,
    reuse_cached: bool = False,
) -> IntakeResult:
    """Wait up to `timeout_s` for an acceptable plan offer (see the module docstring)."""
    if not timeout_s > 0.0:
        raise ValueError("timeout_s must be positive")
    if mission is not None:
        Keys(mission)  # ValueError for a bad mission id, before anything is opened
    cached = cache.load(sysid, mission) if cache is not None else None
    if reuse_cached and cached is not None:
        logger.info("drone %d: using the cached plan %s (mission %s)", sysid,
                    cache.path if cache else "", cached.mission_id)
        return IntakeResult(cached, drone_digest(cached, sysid), "cache")
    key = (Keys(mission).drone(sysid, Channel.PLAN) if mission is not None
           else f"sar/*/drone/{sysid}/plan")
    decoder = _OfferDecoder(mission)
    acker = _Acker(bus, sysid)
    rejected: list[str] = []
    deadline_s = time.monotonic() + timeout_s
    logger.info("drone %d: waiting up to %.0f s for a plan offer on %s", sysid, timeout_s, key)
    async with bus.subscribe_decoded(key, decoder.decode, QueueMode.FIFO, OFFER_QUEUE) as offers:
        while (remaining_s := deadline_s - time.monotonic()) > 0.0:
            try:
                offer = await asyncio.wait_for(offers.get(), remaining_s)
            except TimeoutError:
                break
            if offer is None:
                break  # the subscription was closed under us (the bus is closing)
            try:
                plan = validate_offer(offer, sysid)
            except PlanRejected as exc:
                logger.warning("drone %d: plan offer %s rejected: %s", sysid, offer.digest[:12],
                               exc.reason)
                rejected.append(exc.reason)
                acker.send(offer.mission_id, offer.digest, False, exc.reason)
                continue
            if cache is not None:
                try:
                    cache.save(plan)
                except OSError as exc:
                    reason = f"cannot save the plan: {exc}"
                    logger.error("drone %d: %s", sysid, reason)
                    rejected.append(reason)
                    acker.send(offer.mission_id, offer.digest, False, reason)
                    continue
            acker.send(offer.mission_id, offer.digest, True)
            logger.info("drone %d: accepted plan %s of mission %s", sysid, offer.digest[:12],
                        plan.mission_id)
            return IntakeResult(plan, offer.digest, "offer", rejected)
    if cached is not None:
        logger.warning("drone %d: no plan offer accepted in %.0f s; using the cached plan of "
                       "mission %s", sysid, timeout_s, cached.mission_id)
        return IntakeResult(cached, drone_digest(cached, sysid), "cache", rejected)
    why = f" (rejected: {rejected[-1]})" if rejected else ""
    where = f" and no cached plan at {cache.path}" if cache is not None else ""
    raise PlanWaitTimeout(
        f"no plan offer accepted for drone {sysid} within {timeout_s:g} s{where}{why}"
    )


async def answer_offers_in_flight(
    comms: Callable[[], DroneComms | None], plan: Plan, sysid: int, *, poll_s: float = 0.2
) -> None:
    """Answer plan offers the agent's comms receive while it flies `plan` (until cancelled):
    the plan in use is acknowledged again, any other is rejected ("mission in progress")."""
    while True:
        current = comms()
        offers = current.drain_plan_offers() if current is not None else []
        for offer in offers:
            accepted, reason = answer_in_flight(offer, plan, sysid)
            if not accepted:
                logger.warning("drone %d: plan offer %s rejected: %s", sysid, offer.digest[:12],
                               reason)
            try:
                if current is not None:
                    current.publish_plan_ack(offer.digest, accepted, reason)
            except BusError as exc:
                logger.warning("drone %d: plan acknowledgement not sent: %s", sysid, exc)
        await asyncio.sleep(poll_s)

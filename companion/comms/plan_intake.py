"""A drone receiving its plan from the ground station (the drone side of `groundstation
distribute`), and keeping the last plan it accepted.

    result = await wait_for_plan(bus, sysid=1, timeout_s=300, cache=PlanCache(path))
    agent = Agent(config, result.plan)

`wait_for_plan` listens on `sar/<m>/drone/<sysid>/plan` (any mission `<m>` unless one is given),
and answers every offer on `sar/<m>/drone/<sysid>/plan_ack` with a `PlanAck` naming the offer's
digest:

- only an offer signed by the ground station's key (swarmcore.auth) is considered at all: the
  key given (`trusted_key`, the companion's `--gs-key`), else the one pinned in the cache's pin
  file (`PlanCache.pin_path`), else (the first plan: trust on first use) the key the offered plan
  itself names (`Plan.ground_station_key`), which is pinned when the plan is accepted. An offer
  that fails (unsigned, another key, replayed, too old: `DropReason`) is dropped and counted
  (`IntakeResult.refused`), never answered;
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
import os
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from cryptography.hazmat.primitives.asymmetric.x25519 import X25519PrivateKey

from companion.comms.drone_comms import DroneComms
from companion.motion import DEFAULT_ENVELOPE, VelocityEnvelope
from companion.plancheck import check_plan, refusal_text
from swarmcore.auth import Verifier, parse_public_key
from swarmcore.bus import Bus, BusError, BusSample, QueueMode
from swarmcore.errors import ConfigError, PlanError, SwarmError
from swarmcore.logsetup import RateLimitedLog
from swarmcore.nodeauth import NodeAuth, SeqClock
from swarmcore.plan import Plan, drone_digest, load_plan, plan_from_yaml, save_plan
from swarmcore.wire import Channel, DropReason, Keys, PlanAck, PlanOffer, WireDecoder, encode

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


def validate_offer(
    offer: PlanOffer,
    sysid: int,
    trusted_key: str | None = None,
    envelope: VelocityEnvelope = DEFAULT_ENVELOPE,
) -> Plan:
    """The plan an offer carries, if this drone can fly it; PlanRejected(reason) if not. The
    plan returned names `trusted_key` (the key its offer was verified with) as its ground
    station key; a plan naming another key is rejected. Its content is checked against the
    drone's velocity envelope (`companion.plancheck`; the home, once known, at take-off)."""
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
    if trusted_key is not None:
        if plan.ground_station_key not in (None, trusted_key):
            raise PlanRejected(
                f"plan names ground station key {plan.ground_station_key[:12]}, this drone "
                f"trusts {trusted_key[:12]}"
            )
        plan = plan.model_copy(update={"ground_station_key": trusted_key})
    reasons = check_plan(plan, sysid, envelope)
    if reasons:
        raise PlanRejected(refusal_text(reasons))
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

    @property
    def pin_path(self) -> Path:
        """The ground station key this drone pinned with its first accepted plan (hex)."""
        return self.path.with_name(self.path.stem + ".gs_key")

    def save(self, plan: Plan) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        save_plan(plan, self.path)

    def load_pin(self) -> str | None:
        """The pinned key, or None if none was pinned; ConfigError if the file is not a key."""
        try:
            text = self.pin_path.read_text()
        except FileNotFoundError:
            return None
        except OSError as exc:
            raise ConfigError(f"cannot read the pinned key {self.pin_path}: {exc}") from None
        parse_public_key(text, str(self.pin_path))
        return text.strip()

    def save_pin(self, key_hex: str) -> None:
        """Pin `key_hex` (written atomically, 0600)."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.pin_path.with_name(self.pin_path.name + ".tmp")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        try:
            os.write(fd, (key_hex + "\n").encode())
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, self.pin_path)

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
    refused: Counter[str] = field(default_factory=Counter)  # offers dropped unauthenticated
    trusted_key: str | None = None  # the ground station key the plan was accepted with


@dataclass(frozen=True)
class _Verified:
    offer: PlanOffer
    key_hex: str  # the key it was verified with


class _OfferAuth:
    """Verifies offers (on zenoh's threads) against the trusted key, or, with none, the key
    the offered plan names (the first plan: trust on first use)."""

    def __init__(self, trusted_key: str | None, sysid: int) -> None:
        self.trusted_key = trusted_key
        self._sysid = sysid
        self._trusted = None if trusted_key is None else Verifier(trusted_key)
        self.refused: Counter[str] = Counter()
        self._log = RateLimitedLog(logger)
        self._lock = threading.Lock()  # zenoh may call check from several threads

    def check(self, key: str, offer: PlanOffer) -> _Verified | None:
        verifier, key_hex = self._trusted, self.trusted_key
        if verifier is None:  # no key yet: the one the plan names, no state kept per key
            try:
                key_hex = plan_from_yaml(offer.plan_text, source="offer").ground_station_key
            except PlanError:
                key_hex = None
            verifier = None if key_hex is None else Verifier(key_hex)
        reason = DropReason.NO_TRUSTED_KEY if verifier is None else verifier.check(key, offer)
        if reason is None and key_hex is not None:
            return _Verified(offer, key_hex)
        reason = reason or DropReason.NO_TRUSTED_KEY
        with self._lock:
            self.refused[reason.value] += 1
            self._log.warning("refused", time.monotonic(), "drone %d: refused a plan offer on "
                              "%s (%s); refusals so far: %s", self._sysid, key, reason.value,
                              dict(self.refused))
        return None


class _OfferDecoder:
    """Decodes plan offers from any mission's key (one WireDecoder per mission seen) and keeps
    the authenticated ones."""

    def __init__(self, mission: str | None, auth: _OfferAuth) -> None:
        self._auth = auth
        self._decoders: dict[str, WireDecoder] = {}
        if mission is not None:
            self._decoders[mission] = WireDecoder(Keys(mission))
        self._fixed = mission is not None
        self.dropped = 0

    def decode(self, sample: BusSample) -> _Verified | None:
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
        return self._auth.check(sample.key, message)


class _Acker:
    """Answers offers; an answer is tagged with this drone's node key for the nodes the offered
    plan lists (swarmcore.nodeauth), so the ground station can tell it is this drone's."""

    def __init__(self, bus: Bus, sysid: int, node_key: X25519PrivateKey | None) -> None:
        self._bus = bus
        self._sysid = sysid
        self._node_key = node_key
        self._seq = SeqClock()
        self._t0 = time.monotonic()

    def _attachment(self, offer: PlanOffer, key: str, payload: bytes) -> bytes | None:
        if self._node_key is None:
            return None
        try:
            plan = plan_from_yaml(offer.plan_text, source="offer")
            if not plan.node_keys:
                return None
            return NodeAuth(self._node_key, self._sysid, plan.mission_id,
                            plan.node_keys).tag(key, payload)
        except (PlanError, ConfigError) as exc:
            logger.warning("drone %d: plan acknowledgement untagged: %s", self._sysid, exc)
            return None

    def send(self, offer: PlanOffer, accepted: bool, reason: str = "") -> None:
        ack = PlanAck(sender=self._sysid, seq=self._seq.next(), t_s=time.monotonic() - self._t0,
                      digest=offer.digest, accepted=accepted, reason=reason[:500])
        key = Keys(offer.mission_id).drone(self._sysid, Channel.PLAN_ACK)
        payload = encode(ack)
        try:
            self._bus.put(key, payload, attachment=self._attachment(offer, key, payload))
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
    trusted_key: str | None = None,
    envelope: VelocityEnvelope = DEFAULT_ENVELOPE,
    node_key: X25519PrivateKey | None = None,
) -> IntakeResult:
    """Wait up to `timeout_s` for an acceptable plan offer (see the module docstring). The
    plan returned names the ground station key its commands must be signed with. Answers are
    tagged with `node_key` (untagged without it: the ground station then ignores them)."""
    if not timeout_s > 0.0:
        raise ValueError("timeout_s must be positive")
    if mission is not None:
        Keys(mission)  # ValueError for a bad mission id, before anything is opened
    pinned = cache.load_pin() if cache is not None else None
    if trusted_key is not None and pinned is not None and pinned != trusted_key:
        logger.warning("drone %d: the key given (%s) replaces the one pinned in %s (%s)", sysid,
                       trusted_key[:12], cache.pin_path if cache else "", pinned[:12])
    trusted = trusted_key or pinned
    cached = cache.load(sysid, mission) if cache is not None else None
    if cached is not None and trusted is not None:
        cached = cached.model_copy(update={"ground_station_key": trusted})
    if reuse_cached and cached is not None:
        logger.info("drone %d: using the cached plan %s (mission %s)", sysid,
                    cache.path if cache else "", cached.mission_id)
        return IntakeResult(cached, drone_digest(cached, sysid), "cache",
                            trusted_key=cached.ground_station_key)
    key = (Keys(mission).drone(sysid, Channel.PLAN) if mission is not None
           else f"sar/*/drone/{sysid}/plan")
    auth = _OfferAuth(trusted, sysid)
    decoder = _OfferDecoder(mission, auth)
    acker = _Acker(bus, sysid, node_key)
    rejected: list[str] = []
    deadline_s = time.monotonic() + timeout_s
    logger.info("drone %d: waiting up to %.0f s for a plan offer on %s", sysid, timeout_s, key)
    async with bus.subscribe_decoded(key, decoder.decode, QueueMode.FIFO, OFFER_QUEUE) as offers:
        while (remaining_s := deadline_s - time.monotonic()) > 0.0:
            try:
                verified = await asyncio.wait_for(offers.get(), remaining_s)
            except TimeoutError:
                break
            if verified is None:
                break  # the subscription was closed under us (the bus is closing)
            offer = verified.offer
            try:
                plan = validate_offer(offer, sysid, verified.key_hex, envelope)
            except PlanRejected as exc:
                logger.warning("drone %d: plan offer %s rejected: %s", sysid, offer.digest[:12],
                               exc.reason)
                rejected.append(exc.reason)
                acker.send(offer, False, exc.reason)
                continue
            if cache is not None:
                try:
                    cache.save(plan)
                    if pinned != verified.key_hex:
                        cache.save_pin(verified.key_hex)
                        logger.info("drone %d: pinned ground station key %s in %s", sysid,
                                    verified.key_hex[:12], cache.pin_path)
                except OSError as exc:
                    reason = f"cannot save the plan: {exc}"
                    logger.error("drone %d: %s", sysid, reason)
                    rejected.append(reason)
                    acker.send(offer, False, reason)
                    continue
            acker.send(offer, True)
            logger.info("drone %d: accepted plan %s of mission %s", sysid, offer.digest[:12],
                        plan.mission_id)
            return IntakeResult(plan, offer.digest, "offer", rejected, auth.refused,
                                verified.key_hex)
    if cached is not None:
        logger.warning("drone %d: no plan offer accepted in %.0f s; using the cached plan of "
                       "mission %s", sysid, timeout_s, cached.mission_id)
        return IntakeResult(cached, drone_digest(cached, sysid), "cache", rejected,
                            auth.refused, cached.ground_station_key)
    why = f" (rejected: {rejected[-1]})" if rejected else ""
    if not rejected and auth.refused:
        why = f" (refused unauthenticated offers: {dict(auth.refused)})"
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

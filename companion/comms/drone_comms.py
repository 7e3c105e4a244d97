"""This drone's topics on the swarm bus.

Out: its own state at a set rate, its target alerts and plan acknowledgements.
In: teammates' states (latest per peer, stale ones dropped by age in the injected clock), their
alerts, commands and plan offers from the ground station, and teammates appearing and vanishing
(liveliness). Everything received is decoded by `swarmcore.wire.WireDecoder`: a bad message is
dropped, counted by reason (`drops`) and logged at a limited rate; nothing received can raise
into the caller. Commands and plan offers are kept only when `verifier` (swarmcore.auth) finds
them signed by the ground station's key for this key expression, fresh and not replayed; the
others are dropped and counted by their `DropReason` (`auth_refusals`). Without a verifier
every command and offer is refused (`no_trusted_key`).

Teammates' states and alerts are kept only when `auth` (swarmcore.nodeauth.NodeAuth, from this
drone's node key and the plan's node keys) finds the sender's tag for this drone on them, and
their `seq` (the sender's wall clock in microseconds) is within `nodeauth.WINDOW_S` of ours and
above the last one kept from that sender: a forged, altered, re-keyed or replayed message is
dropped and counted (`unsigned`, `bad_signature`, `no_trusted_key`, `outside_window`,
`stale_seq`, `replayed`) before it reaches the controller or the mission logic. What this drone
publishes carries its tags for every other node of the plan. Without `auth` nothing a teammate
sends is accepted.

Late joiners: the drone keeps a book of the targets it knows (`known_targets`: the furthest status
of each target id from its own alerts and its teammates', with that report's estimate), its
latest published state, and the start and last command it accepted, and answers zenoh queries on
its `sar/<m>/drone/<id>/known` key with them (`KnownState`, tagged like everything it publishes;
the asker's nonce in it). When a teammate's liveliness token appears, it asks that teammate
(`ask_known`): a companion restarted mid-mission so learns the targets found before, checked
like any teammate's message (tag, window, and the nonce it sent), and hands them to the mission
machine as alerts (`drain_alerts`), which then treats a detection of one as known, not new.

    comms = DroneComms(bus, Keys("m1"), drone_id=1, clock=clock)
    async with asyncio.TaskGroup() as tg:
        tg.create_task(comms.run())
        tg.create_task(comms.run_state_publisher(lambda: my_state))
        ...
        peers = comms.peers()          # {drone_id: DroneState}, fresh only
        for alert in comms.drain_alerts(): ...
        for event in comms.drain_peer_events(): ...   # JOINED / VANISHED / STALE
"""

from __future__ import annotations

import asyncio
import logging
import secrets
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum

from swarmcore.auth import Verifier
from swarmcore.bus import (
    Bus,
    BusError,
    BusQuery,
    BusSample,
    LivelinessChange,
    QueueMode,
    Subscription,
)
from swarmcore.clock import Clock
from swarmcore.logsetup import RateLimitedLog
from swarmcore.nodeauth import FROM_DRONES, NodeAuth, SeqClock, seq_in_window
from swarmcore.wire import (
    AUTH_REFUSALS,
    MAX_KNOWN_TARGETS,
    AlertKind,
    Channel,
    CommandKind,
    DroneState,
    DroneStatus,
    DropReason,
    Keys,
    KnownState,
    KnownTarget,
    MissionCommand,
    MissionStart,
    PlanAck,
    PlanOffer,
    SignedMessage,
    TargetAlert,
    WireDecoder,
    WireModel,
    encode,
)

logger = logging.getLogger(__name__)

KNOWN_RANK = {AlertKind.SUSPECTED: 0, AlertKind.DISMISSED: 1, AlertKind.CONFIRMED: 2,
              AlertKind.IDENTIFIED: 3}
"""A target's status only moves forward (companion.mission.targets has the same order)."""
ASK_TIMEOUT_S = 2.0
ASK_TRIES = 3  # a teammate that has not answered yet is asked again, at most this often


def known_target(alert: TargetAlert) -> KnownTarget:
    return KnownTarget(
        target_id=alert.target_id, kind=alert.kind, x_m=alert.x_m, y_m=alert.y_m,
        z_m=alert.z_m, confidence=alert.confidence, detector=alert.detector,
        ring_radius_m=alert.ring_radius_m, reporter=alert.sender,
    )


def fold_known(book: dict[str, KnownTarget], target: KnownTarget) -> bool:
    """Fold `target` into `book` (by id, the furthest status wins; a tie keeps the first);
    True if it was new or moved the status forward. A full book takes no new id."""
    old = book.get(target.target_id)
    if old is None:
        if len(book) >= MAX_KNOWN_TARGETS:
            return False
    elif KNOWN_RANK[target.kind] <= KNOWN_RANK[old.kind]:
        return False
    book[target.target_id] = target
    return True


def new_nonce() -> str:
    return secrets.token_hex(16)



class PeerEventKind(StrEnum):
    JOINED = "joined"  # its liveliness token appeared
    VANISHED = "vanished"  # its liveliness token went away (closed, killed, lease expired)
    STALE = "stale"  # no fresh state for `stale_after_s`
    NO_POSE = "no_pose"  # it says it has no fresh position (DroneStatus): its last pose is dropped


@dataclass(frozen=True, slots=True)
class PeerEvent:
    drone_id: int
    kind: PeerEventKind
    t_s: float  # local clock time it was noticed
    last_state: DroneState | None  # the last state received from it, if any


@dataclass(frozen=True, slots=True)
class _PeerRecord:
    state: DroneState
    received_s: float


class DroneComms:
    """One drone's view of the swarm bus. Decoding and bookkeeping run on the event loop."""

    def __init__(
        self,
        bus: Bus,
        keys: Keys,
        drone_id: int,
        clock: Clock,
        *,
        stale_after_s: float = 2.0,
        state_rate_hz: float = 10.0,
        inbox_size: int = 256,
        verifier: Verifier | None = None,
        auth: NodeAuth | None = None,
        wall: Callable[[], float] = time.time,
    ) -> None:
        if not stale_after_s > 0.0 or not state_rate_hz > 0.0:
            raise ValueError("stale_after_s and state_rate_hz must be positive")
        self.bus = bus
        self.keys = keys
        self.drone_id = drone_id
        self.clock = clock
        self.stale_after_s = stale_after_s
        self.state_rate_hz = state_rate_hz
        self._inbox_size = inbox_size
        self._decoder = WireDecoder(keys)
        self.verifier = verifier if verifier is not None else Verifier(None)
        self.auth = auth
        self._wall = wall
        self._seq_clock = SeqClock(wall)
        self._last_alert_seq: dict[int, int] = {}
        self._teammate_drops: Counter[str] = Counter()  # updated on zenoh's threads: _log_lock
        self._extra_drops: Counter[str] = Counter()
        self._log = RateLimitedLog(logger)
        self._log_lock = threading.Lock()
        self._peers: dict[int, _PeerRecord] = {}
        self._last_seq: dict[int, int] = {}
        self._alive: set[int] = set()
        self._alerts: list[TargetAlert] = []
        self._commands: list[MissionStart | MissionCommand] = []
        self._plans: list[PlanOffer] = []
        self._events: list[PeerEvent] = []
        self._subscriptions: list[Subscription[WireModel]] = []
        self._known: dict[str, KnownTarget] = {}
        self._last_published: DroneState | DroneStatus | None = None
        self._started_unix_s: float | None = None
        self._last_command: CommandKind | None = None
        self._to_ask: list[int] = []
        self._ask_ready: asyncio.Event | None = None
        self.answered_queries = 0
        self.learned_targets = 0  # targets learned from teammates' answers (new or advanced)
        self.received_states = 0
        self._publish_failures = 0

    # -- out -----------------------------------------------------------------------------

    def _stamp(self, message: WireModel) -> WireModel:
        return message.model_copy(update={
            "sender": self.drone_id, "seq": self._seq_clock.next(), "t_s": self.clock.now_s()
        })

    def _put(self, channel: Channel, message: WireModel) -> None:
        """Publish on this drone's `channel` key, with its tags for the other nodes."""
        key = self.keys.drone(self.drone_id, channel)
        payload = encode(message)
        attachment = None if self.auth is None else self.auth.tag(key, payload)
        self.bus.put(key, payload, attachment=attachment)

    def publish_state(self, state: DroneState | DroneStatus) -> None:
        """Publish this drone's state (or its pose-less status); sender, seq, time and the
        refusal counts (`auth_refusals`, and `teammate_refusals` prefixed `teammate_`, shown
        by the monitor) are filled in here."""
        refused = {**self.auth_refusals,
                   **{f"teammate_{k}": v for k, v in self.teammate_refusals.items()}}
        stamped = self._stamp(state).model_copy(update={"refused": refused})
        self._put(Channel.STATE, stamped)
        assert isinstance(stamped, DroneState | DroneStatus)
        self._last_published = stamped

    def publish_alert(self, alert: TargetAlert) -> None:
        """Publish a target alert; sender, seq and time are filled in here."""
        stamped = self._stamp(alert)
        self._put(Channel.ALERT, stamped)
        assert isinstance(stamped, TargetAlert)
        fold_known(self._known, known_target(stamped))

    def publish_plan_ack(self, digest: str, accepted: bool, reason: str = "") -> None:
        ack = PlanAck(
            sender=self.drone_id, t_s=0.0, digest=digest, accepted=accepted, reason=reason
        )
        self._put(Channel.PLAN_ACK, self._stamp(ack))

    async def run_state_publisher(
        self, source: Callable[[], DroneState | DroneStatus | None]
    ) -> None:
        """Publish `source()` every 1 / state_rate_hz of clock time (skipped while it is None)."""
        period_s = 1.0 / self.state_rate_hz
        next_s = self.clock.now_s()
        while True:
            state = source()
            if state is not None:
                try:
                    self.publish_state(state)
                except BusError as exc:  # the bus going away must not stop the caller
                    self._publish_failures += 1
                    with self._log_lock:
                        self._log.warning(
                            "publish", self.clock.now_s(), "drone %d: %s", self.drone_id, exc
                        )
            next_s += period_s
            now_s = self.clock.now_s()
            if next_s < now_s:  # fell behind: do not burst to catch up
                next_s = now_s
            await self.clock.sleep(next_s - now_s)

    # -- in ------------------------------------------------------------------------------

    async def run(self) -> None:
        """Declare this drone's queryable and token, subscribe, process what arrives and ask
        teammates that appear what they know, until cancelled."""
        known = self.bus.declare_queryable(self.keys.drone(self.drone_id, Channel.KNOWN))
        self._ask_ready = asyncio.Event()
        self.bus.declare_token(self.keys.alive(self.drone_id))
        states = self.bus.subscribe_decoded(
            self.keys.all_drones(Channel.STATE), self._decode, QueueMode.LATEST, self._inbox_size
        )
        fifo_keys = [
            self.keys.all_drones(Channel.ALERT),
            self.keys.drone(self.drone_id, Channel.CMD),
            self.keys.broadcast_cmd,
            self.keys.drone(self.drone_id, Channel.PLAN),
        ]
        fifos = [
            self.bus.subscribe_decoded(k, self._decode, QueueMode.FIFO, self._inbox_size)
            for k in fifo_keys
        ]
        self._subscriptions = [states, *fifos]
        alive = self.bus.subscribe_liveliness(self.keys.all_alive, history=True)
        try:
            async with asyncio.TaskGroup() as tg:
                for subscription in self._subscriptions:
                    tg.create_task(self._consume(subscription))
                tg.create_task(self._consume_liveliness(alive))
                tg.create_task(self._serve_known(known))
                tg.create_task(self._ask_joined())
        finally:
            for subscription in self._subscriptions:
                subscription.close()
            alive.close()
            known.close()

    def _decode(self, sample: BusSample) -> WireModel | None:
        """Runs on zenoh's threads: bad messages are dropped here and never take a queue slot."""
        if sample.deleted:
            return None
        info = self.keys.parse(sample.key)
        if info is not None and info.channel in FROM_DRONES:
            if info.drone_id == self.drone_id:
                return None  # our own publication, delivered back by zenoh
            return self._decode_teammate(sample, info.drone_id or 0)
        message = self._decoder.decode(sample.key, sample.payload)
        if isinstance(message, SignedMessage):
            refused = self.verifier.check(sample.key, message)
            if refused is not None:
                self._decoder.count(refused)
                with self._log_lock:
                    self._log.warning(
                        "refused", self.clock.now_s(),
                        "drone %d: refused a %s on %s (%s); refusals so far: %s",
                        self.drone_id, message.type, sample.key, refused.value,
                        self.auth_refusals,
                    )
                return None
        if message is None:
            self._log_drops()
        return message

    def _decode_teammate(self, sample: BusSample, sender: int) -> WireModel | None:
        """A teammate's state or alert: its tag first (before any parsing), then the message,
        then its seq's time."""
        refused = (DropReason.NO_TRUSTED_KEY if self.auth is None else
                   self.auth.check(sender, sample.key, sample.payload, sample.attachment))
        message = None
        if refused is None:
            message = self._decoder.decode(sample.key, sample.payload)
            if message is None:
                self._log_drops()
                return None
            if not seq_in_window(message.seq, self._wall()):
                refused = DropReason.OUTSIDE_WINDOW
        if refused is None:
            return message
        with self._log_lock:
            self._teammate_drops[refused.value] += 1
            self._log.warning(
                "teammate", self.clock.now_s(),
                "drone %d: dropped a message on %s (%s); teammate drops so far: %s",
                self.drone_id, sample.key, refused.value, dict(self._teammate_drops),
            )
        return None

    async def _consume(self, subscription: Subscription[WireModel]) -> None:
        async for message in subscription:
            self.dispatch(message)

    async def _consume_liveliness(self, subscription: Subscription[LivelinessChange]) -> None:
        async for change in subscription:
            self.handle_liveliness(change.key, change.alive)

    def handle(self, key: str, payload: bytes, attachment: bytes | None = None) -> None:
        """Decode and file one received payload, as a subscription does."""
        message = self._decode(BusSample(key, payload, attachment=attachment))
        if message is not None:
            self.dispatch(message)

    def dispatch(self, message: WireModel) -> None:
        """File one decoded message (runs on the event loop)."""
        if message.sender == self.drone_id:
            return  # our own publication, delivered back by zenoh
        if isinstance(message, DroneState):
            self._on_state(message)
        elif isinstance(message, DroneStatus):
            self._on_status(message)
        elif isinstance(message, TargetAlert):
            last = self._last_alert_seq.get(message.sender)
            if last is not None and message.seq <= last:
                with self._log_lock:
                    self._teammate_drops[DropReason.REPLAYED.value] += 1
                return
            self._last_alert_seq[message.sender] = message.seq
            self._alerts.append(message)
            fold_known(self._known, known_target(message))
        elif isinstance(message, MissionStart | MissionCommand):
            self._commands.append(message)
            if isinstance(message, MissionStart):
                self._started_unix_s = message.start_unix_s
            else:
                self._last_command = message.kind
        elif isinstance(message, PlanOffer):
            self._plans.append(message)

    def _on_state(self, state: DroneState) -> None:
        last = self._last_seq.get(state.sender)
        if last is not None and state.seq <= last:
            self._extra_drops[DropReason.STALE_SEQ.value] += 1
            return
        self._last_seq[state.sender] = state.seq
        self._peers[state.sender] = _PeerRecord(state, self.clock.now_s())
        self.received_states += 1

    def _on_status(self, status: DroneStatus) -> None:
        """A teammate without a fresh pose: forget its last one now (no ghost)."""
        last = self._last_seq.get(status.sender)
        if last is not None and status.seq <= last:
            self._extra_drops[DropReason.STALE_SEQ.value] += 1
            return
        self._last_seq[status.sender] = status.seq
        record = self._peers.pop(status.sender, None)
        if record is not None:
            now_s = self.clock.now_s()
            self._events.append(
                PeerEvent(status.sender, PeerEventKind.NO_POSE, now_s, record.state)
            )
            logger.warning(
                "drone %d: teammate %d has no pose (%s)", self.drone_id, status.sender,
                status.reason or status.phase.value,
            )

    def handle_liveliness(self, key: str, alive: bool) -> None:
        drone_id = self.keys.parse_alive(key)
        if drone_id is None or drone_id == self.drone_id:
            return
        now_s = self.clock.now_s()
        if alive:
            if drone_id not in self._alive:
                self._alive.add(drone_id)
                self._events.append(PeerEvent(drone_id, PeerEventKind.JOINED, now_s, None))
                if self._ask_ready is not None:  # running: ask it what it knows
                    self._to_ask.append(drone_id)
                    self._ask_ready.set()
            return
        self._alive.discard(drone_id)
        record = self._peers.pop(drone_id, None)  # its last seq is kept: a restarted peer's
        # seqs (its wall clock in microseconds) go on above it, a replayed old state does not
        last_state = record.state if record else None
        self._events.append(PeerEvent(drone_id, PeerEventKind.VANISHED, now_s, last_state))
        logger.warning("drone %d: teammate %d vanished (liveliness)", self.drone_id, drone_id)

    # -- late joiners: what this drone knows, and asking teammates ------------------------

    @property
    def known_targets(self) -> dict[str, KnownTarget]:
        """The targets this drone knows, by id: its alerts, its teammates', and their answers."""
        return dict(self._known)

    def known_state(self, nonce: str) -> KnownState:
        """This drone's answer to a query carrying `nonce`."""
        return KnownState(
            sender=self.drone_id, seq=self._seq_clock.next(), t_s=self.clock.now_s(),
            nonce=nonce, targets=list(self._known.values()), state=self._last_published,
            started_unix_s=self._started_unix_s, command=self._last_command,
        )

    async def _serve_known(self, queries: Subscription[BusQuery]) -> None:
        key = self.keys.drone(self.drone_id, Channel.KNOWN)
        async for query in queries:
            try:
                nonce = query.parameter("nonce") or ""
                try:
                    answer = self.known_state(nonce)
                except ValueError:  # no nonce, or not one of ours: no answer
                    continue
                payload = encode(answer)
                attachment = None if self.auth is None else self.auth.tag(key, payload)
                query.reply(key, payload, attachment=attachment)
                self.answered_queries += 1
            except BusError as exc:
                logger.debug("drone %d: cannot answer a query: %s", self.drone_id, exc)
            finally:
                query.finish()

    async def _ask_joined(self) -> None:
        """Ask each teammate that appears what it knows (again, up to ASK_TRIES, while it
        has not answered)."""
        assert self._ask_ready is not None
        tries: Counter[int] = Counter()
        while True:
            await self._ask_ready.wait()
            self._ask_ready.clear()
            asking, self._to_ask = self._to_ask, []
            for drone_id in dict.fromkeys(asking):
                tries[drone_id] += 1
                answers = await self.ask_known(drone_id)
                if answers == 0 and tries[drone_id] < ASK_TRIES and drone_id in self._alive:
                    self._to_ask.append(drone_id)
            if self._to_ask:
                await self.clock.sleep(1.0)  # a teammate whose queryable is not known yet
                self._ask_ready.set()

    async def ask_known(self, drone_id: int | None = None,
                        timeout_s: float = ASK_TIMEOUT_S) -> int:
        """Ask teammate `drone_id` (None: every drone) what it knows; fold the checked answers
        in (targets new to this drone, or further along, become alerts for `drain_alerts`).
        The number of answers accepted."""
        key = self.keys.drone(drone_id, Channel.KNOWN) if drone_id is not None else (
            self.keys.all_drones(Channel.KNOWN))
        nonce = new_nonce()
        try:
            samples = await self.bus.get(f"{key}?nonce={nonce}", timeout_s=timeout_s)
        except BusError as exc:
            logger.debug("drone %d: cannot ask %s: %s", self.drone_id, key, exc)
            return 0
        accepted = 0
        for sample in samples:
            info = self.keys.parse(sample.key)
            if info is None or info.channel is not Channel.KNOWN or info.drone_id is None:
                self._extra_drops[DropReason.UNKNOWN_KEY.value] += 1
                continue
            if info.drone_id == self.drone_id:
                continue  # our own answer to a query for every drone
            message = self._decode_teammate(sample, info.drone_id)
            if message is None:
                continue
            if not isinstance(message, KnownState) or message.nonce != nonce:
                with self._log_lock:  # an answer to another query: a replay
                    self._teammate_drops[DropReason.REPLAYED.value] += 1
                continue
            accepted += 1
            self._learn(message)
        return accepted

    def _learn(self, answer: KnownState) -> None:
        for target in answer.targets:
            if not fold_known(self._known, target):
                continue
            self.learned_targets += 1
            self._alerts.append(TargetAlert(
                sender=answer.sender, seq=answer.seq, t_s=answer.t_s, kind=target.kind,
                target_id=target.target_id, x_m=target.x_m, y_m=target.y_m, z_m=target.z_m,
                confidence=target.confidence, detector=target.detector,
                ring_radius_m=target.ring_radius_m,
            ))
            logger.info("drone %d: learned %s %s from drone %d", self.drone_id,
                        target.kind.value, target.target_id, answer.sender)

    def _log_drops(self) -> None:
        with self._log_lock:
            self._log.warning(
                "drops",
                self.clock.now_s(),
                "drone %d: dropped bad swarm messages, totals by reason: %s",
                self.drone_id,
                dict(self._decoder.drops),
            )

    # -- views for the control tick -------------------------------------------------------

    def _expire(self) -> None:
        now_s = self.clock.now_s()
        for drone_id, record in list(self._peers.items()):
            if now_s - record.received_s > self.stale_after_s:
                del self._peers[drone_id]
                self._events.append(PeerEvent(drone_id, PeerEventKind.STALE, now_s, record.state))
                logger.warning("drone %d: teammate %d stale", self.drone_id, drone_id)

    def peers(self) -> dict[int, DroneState]:
        """Each teammate's latest state received within `stale_after_s`."""
        self._expire()
        return {drone_id: record.state for drone_id, record in self._peers.items()}

    def peer_age_s(self, drone_id: int) -> float | None:
        record = self._peers.get(drone_id)
        return None if record is None else self.clock.now_s() - record.received_s

    @property
    def alive_peers(self) -> frozenset[int]:
        """Teammates whose liveliness token is present."""
        return frozenset(self._alive)

    def drain_alerts(self) -> list[TargetAlert]:
        alerts, self._alerts = self._alerts, []
        return alerts

    def drain_commands(self) -> list[MissionStart | MissionCommand]:
        commands, self._commands = self._commands, []
        return commands

    def drain_plan_offers(self) -> list[PlanOffer]:
        plans, self._plans = self._plans, []
        return plans

    def drain_peer_events(self) -> list[PeerEvent]:
        """Teammates that joined, vanished or went stale since the last call."""
        self._expire()
        events, self._events = self._events, []
        return events

    @property
    def drops(self) -> Counter[str]:
        """Messages dropped so far, by `DropReason` value (decoder, stale seq, full queues)."""
        total = self._decoder.drops + self._extra_drops + Counter(self.teammate_refusals)
        overflow = sum(s.dropped for s in self._subscriptions)
        if overflow:
            total[DropReason.QUEUE_FULL.value] += overflow
        return total

    @property
    def auth_refusals(self) -> dict[str, int]:
        """Ground station messages refused so far (swarmcore.auth), by `DropReason` value."""
        drops = self._decoder.drops
        return {r.value: drops[r.value] for r in AUTH_REFUSALS if drops[r.value]}

    @property
    def teammate_refusals(self) -> dict[str, int]:
        """Teammates' messages refused so far (swarmcore.nodeauth), by `DropReason` value."""
        with self._log_lock:
            return dict(self._teammate_drops)

    @property
    def accepted(self) -> int:
        return self._decoder.accepted

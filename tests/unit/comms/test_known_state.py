"""What a drone knows, for late joiners: the `KnownState` answer on the wire, the book of
targets `DroneComms` keeps and answers with, and the answers it takes from teammates (tagged,
in the window, carrying its nonce) handed on as alerts. No network: a fake bus."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from urllib.parse import parse_qs

import pytest

from companion.comms import DroneComms
from companion.comms.drone_comms import fold_known, known_target
from swarmcore.bus import BusSample
from swarmcore.clock import ManualClock
from swarmcore.wire import (
    MAX_KNOWN_TARGETS,
    AlertKind,
    Channel,
    CommandKind,
    Keys,
    KnownState,
    KnownTarget,
    MissionCommand,
    MissionStart,
    WireDecoder,
    encode,
    make_target_id,
)
from tests.support.keys import memory_auths
from tests.support.states import drone_state, target_alert

KEYS = Keys("m")
AUTHS = memory_auths("m", [0, 1, 2, 3])
NONCE = "0123456789abcdef0123456789abcdef"
T1 = make_target_id(1, 1)


def known(kind: AlertKind, target_id: str = T1, reporter: int = 1, x_m: float = 30.0,
          **fields: object) -> KnownTarget:
    return known_target(target_alert(reporter, kind, target_id, x_m, 8.0, detector=1,
                                     **fields))


def now_seq() -> int:
    return int(time.time() * 1e6)


class FakeBus:
    """Puts recorded; `get` answers with what `responder(nonce)` makes."""

    def __init__(self) -> None:
        self.sent: list[tuple[str, bytes, bytes | None]] = []
        self.asked: list[str] = []
        self.responder: Callable[[str], list[BusSample]] = lambda nonce: []

    def put(self, key: str, payload: bytes, *, express: bool = False,
            attachment: bytes | None = None) -> None:
        self.sent.append((key, payload, attachment))

    async def get(self, selector: str, *, timeout_s: float = 2.0,
                  maxsize: int = 256) -> list[BusSample]:
        self.asked.append(selector)
        return self.responder(parse_qs(selector.partition("?")[2])["nonce"][0])


def answer(message: KnownState, *, on: int | None = None, by: int | None = None,
           tagged: bool = True) -> BusSample:
    """`message` as an answer on drone `on`'s known key (default: its sender's), tagged by
    drone `by` (default: its sender)."""
    key = KEYS.drone(message.sender if on is None else on, Channel.KNOWN)
    payload = encode(message)
    tag = AUTHS[message.sender if by is None else by].tag(key, payload) if tagged else None
    return BusSample(key, payload, attachment=tag)


def comms() -> tuple[DroneComms, FakeBus]:
    bus = FakeBus()
    return DroneComms(bus, KEYS, 1, ManualClock(), auth=AUTHS[1]), bus  # type: ignore[arg-type]


# -- the wire ------------------------------------------------------------------------------


def test_an_answer_round_trips_on_its_drone_s_known_key_and_nowhere_else() -> None:
    answer = KnownState(sender=2, seq=5, t_s=1.0, nonce=NONCE,
                        targets=[known(AlertKind.IDENTIFIED)],
                        state=drone_state(2, 1.0, 2.0), started_unix_s=10.0,
                        command=CommandKind.RETURN)
    decoder = WireDecoder(KEYS)
    assert decoder.decode(KEYS.drone(2, Channel.KNOWN), encode(answer)) == answer
    assert decoder.decode(KEYS.drone(3, Channel.KNOWN), encode(answer)) is None
    assert decoder.decode(KEYS.drone(2, Channel.ALERT), encode(answer)) is None
    assert decoder.drops == {"spoofed_sender": 1, "wrong_channel": 1}


@pytest.mark.parametrize("change", [
    {"state": json.loads(encode(drone_state(3)))},  # another drone's state
    {"nonce": "xyz"},
    {"targets": [json.loads(known(AlertKind.SUSPECTED).model_dump_json())]
     * (MAX_KNOWN_TARGETS + 1)},
])
def test_a_bad_answer_is_refused_by_its_schema(change: dict[str, object]) -> None:
    raw = json.loads(encode(KnownState(sender=2, t_s=0.0, nonce=NONCE)))
    raw.update(change)
    decoder = WireDecoder(KEYS)
    assert decoder.decode(KEYS.drone(2, Channel.KNOWN), json.dumps(raw).encode()) is None
    assert decoder.drops == {"bad_schema": 1}


# -- the book ------------------------------------------------------------------------------


def test_a_target_s_status_only_moves_forward_in_the_book() -> None:
    book: dict[str, KnownTarget] = {}
    assert fold_known(book, known(AlertKind.SUSPECTED))
    assert fold_known(book, known(AlertKind.DISMISSED))  # dismissal over suspicion
    assert not fold_known(book, known(AlertKind.SUSPECTED))
    assert fold_known(book, known(AlertKind.CONFIRMED, x_m=31.0))  # confirmation over it
    assert fold_known(book, known(AlertKind.IDENTIFIED, x_m=30.5))
    for kind in AlertKind:
        assert not fold_known(book, known(kind, x_m=99.0))  # nothing goes back, nor a tie
    assert book[T1].kind is AlertKind.IDENTIFIED and book[T1].x_m == 30.5


def test_a_full_book_takes_no_new_target_but_still_moves_known_ones_on() -> None:
    book = {make_target_id(1, i): known(AlertKind.SUSPECTED, make_target_id(1, i))
            for i in range(MAX_KNOWN_TARGETS)}
    assert not fold_known(book, known(AlertKind.IDENTIFIED, make_target_id(2, 1)))
    assert fold_known(book, known(AlertKind.IDENTIFIED, make_target_id(1, 3)))
    assert len(book) == MAX_KNOWN_TARGETS


def test_the_answer_holds_its_alerts_its_teammates_its_last_state_start_and_command() -> None:
    me, _ = comms()
    me.publish_alert(target_alert(1, AlertKind.CONFIRMED, T1, 30.0, 8.0, ring_radius_m=15.0))
    other = make_target_id(2, 1)
    key = KEYS.drone(2, Channel.ALERT)
    payload = encode(target_alert(2, AlertKind.DISMISSED, other, 80.0, 0.0, seq=now_seq()))
    me.handle(key, payload, AUTHS[2].tag(key, payload))
    me.publish_state(drone_state(1, 5.0, 6.0))
    me.dispatch(MissionStart(sender=0, t_s=0.0, start_unix_s=1234.0))  # as accepted (signed)
    me.dispatch(MissionCommand(sender=0, t_s=0.0, kind=CommandKind.ABORT))
    answer = me.known_state(NONCE)
    assert {t.target_id: (t.kind, t.reporter) for t in answer.targets} == {
        T1: (AlertKind.CONFIRMED, 1), other: (AlertKind.DISMISSED, 2)}
    assert answer.targets[0].ring_radius_m == 15.0
    assert answer.state is not None and (answer.state.x_m, answer.state.sender) == (5.0, 1)
    assert (answer.started_unix_s, answer.command) == (1234.0, CommandKind.ABORT)
    assert (answer.sender, answer.nonce) == (1, NONCE) and answer.seq > 0


# -- asking teammates ----------------------------------------------------------------------


async def test_a_teammate_s_answer_becomes_alerts_for_the_mission_once() -> None:
    me, bus = comms()

    def two_answers(nonce: str) -> list[BusSample]:
        targets = [known(AlertKind.CONFIRMED, ring_radius_m=15.0),
                   known(AlertKind.DISMISSED, make_target_id(2, 1), reporter=2)]
        return [answer(KnownState(sender=s, seq=now_seq(), t_s=1.0, nonce=nonce,
                                  targets=targets)) for s in (2, 3)]

    bus.responder = two_answers
    assert await me.ask_known(2) == 2
    assert bus.asked[0].startswith("sar/m/drone/2/known?nonce=")
    alerts = me.drain_alerts()
    # drone 3's answer said nothing new: one alert per target, from the first answer
    assert [(a.target_id, a.kind, a.sender, a.detector) for a in alerts] == [
        (T1, AlertKind.CONFIRMED, 2, 1), (make_target_id(2, 1), AlertKind.DISMISSED, 2, 1)]
    assert alerts[0].ring_radius_m == 15.0 and me.learned_targets == 2
    assert set(me.known_targets) == {T1, make_target_id(2, 1)}  # and it can answer others


async def test_forged_replayed_untagged_and_stale_answers_teach_nothing() -> None:
    me, bus = comms()
    target = [known(AlertKind.IDENTIFIED)]

    def bad_answers(nonce: str) -> list[BusSample]:
        fresh = now_seq()
        return [
            answer(KnownState(sender=2, seq=fresh, t_s=0.0, nonce=nonce, targets=target),
                   tagged=False),
            answer(KnownState(sender=2, seq=fresh, t_s=0.0, nonce=nonce, targets=target),
                   by=3),  # drone 3 speaking as drone 2
            answer(KnownState(sender=2, seq=fresh, t_s=0.0, nonce="f" * 32, targets=target)),
            answer(KnownState(sender=2, seq=fresh - 60_000_000, t_s=0.0, nonce=nonce,
                              targets=target)),  # a minute old
            answer(KnownState(sender=1, seq=fresh, t_s=0.0, nonce=nonce, targets=target)),
        ]

    bus.responder = bad_answers
    assert await me.ask_known(None) == 0
    assert not me.drain_alerts() and not me.known_targets
    assert me.teammate_refusals == {"unsigned": 1, "bad_signature": 1, "replayed": 1,
                                    "outside_window": 1}  # its own answer is skipped

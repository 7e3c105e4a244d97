"""DroneComms without a network: peers kept fresh by the injected clock, sequence numbers,
liveliness, own echoes, teammates' tags, drops counted by reason."""

from __future__ import annotations

import math
import time

from companion.comms import DroneComms, PeerEventKind
from swarmcore.auth import Verifier
from swarmcore.clock import ManualClock
from swarmcore.wire import (
    AlertKind,
    Channel,
    CommandKind,
    Keys,
    MissionCommand,
    WireDecoder,
    WireModel,
    encode,
    make_target_id,
)
from tests.support.keys import memory_auths, memory_signer
from tests.support.states import drone_state, target_alert

KEYS = Keys("m")
GS = memory_signer()
AUTHS = memory_auths("m", [0, 1, 2, 3])
NOW_US = int(time.time() * 1e6)  # teammates' seqs: their wall clock in microseconds; the
# receiver's wall clock is held at this instant (the 30 s window is judged against it)


def fixed_wall() -> float:
    return NOW_US / 1e6


class FakeBus:
    def __init__(self) -> None:
        self.sent: list[tuple[str, bytes, bytes | None]] = []

    def put(self, key: str, payload: bytes, *, express: bool = False,
            attachment: bytes | None = None) -> None:
        self.sent.append((key, payload, attachment))


def comms(clock: ManualClock) -> tuple[DroneComms, FakeBus]:
    bus = FakeBus()
    verifier = Verifier(GS.public_key_hex)
    return DroneComms(bus, KEYS, 1, clock, stale_after_s=2.0,  # type: ignore[arg-type]
                      verifier=verifier, auth=AUTHS[1], wall=fixed_wall), bus


def from_teammate(me: DroneComms, message: WireModel, channel: Channel = Channel.STATE,
                  *, on: int | None = None, by: int | None = None) -> None:
    """`message` as its sender publishes it (tagged with its node key) on its own key, or as
    drone `by` would tag it on drone `on`'s key."""
    key = KEYS.drone(message.sender if on is None else on, channel)
    payload = encode(message)
    me.handle(key, payload, AUTHS[message.sender if by is None else by].tag(key, payload))


def test_peers_go_stale_by_the_injected_clock() -> None:
    clock = ManualClock()
    me, _ = comms(clock)
    from_teammate(me, drone_state(2, seq=NOW_US + 1))
    assert set(me.peers()) == {2}
    clock.advance(1.9)
    assert set(me.peers()) == {2} and me.peer_age_s(2) == 1.9
    clock.advance(0.2)
    assert me.peers() == {}
    (event,) = me.drain_peer_events()
    assert (event.drone_id, event.kind) == (2, PeerEventKind.STALE)
    assert event.last_state is not None and event.last_state.seq == NOW_US + 1


def test_older_or_repeated_sequence_numbers_are_dropped() -> None:
    clock = ManualClock()
    me, _ = comms(clock)
    from_teammate(me, drone_state(2, 5.0, seq=NOW_US + 5))
    from_teammate(me, drone_state(2, 99.0, seq=NOW_US + 5))  # replayed
    from_teammate(me, drone_state(2, 99.0, seq=NOW_US + 3))  # late
    assert me.peers()[2].x_m == 5.0
    assert me.drops == {"stale_seq": 2}


def test_liveliness_join_vanish_and_restart() -> None:
    clock = ManualClock()
    me, _ = comms(clock)
    me.handle_liveliness(KEYS.alive(2), alive=True)
    me.handle_liveliness(KEYS.alive(1), alive=True)  # our own token
    me.handle_liveliness(KEYS.alive("gs"), alive=True)  # the ground station
    assert me.alive_peers == {2}
    from_teammate(me, drone_state(2, seq=NOW_US + 40))
    me.handle_liveliness(KEYS.alive(2), alive=False)
    assert me.peers() == {} and me.alive_peers == frozenset()
    kinds = [(e.drone_id, e.kind) for e in me.drain_peer_events()]
    assert kinds == [(2, PeerEventKind.JOINED), (2, PeerEventKind.VANISHED)]
    # the restarted drone's seqs (its wall clock) go on above its last: accepted; a replay of
    # its old state is not
    me.handle_liveliness(KEYS.alive(2), alive=True)
    from_teammate(me, drone_state(2, seq=NOW_US + 39))
    assert me.peers() == {}
    from_teammate(me, drone_state(2, seq=NOW_US + 41))
    assert me.peers()[2].seq == NOW_US + 41


def test_own_echoes_are_ignored_and_alerts_commands_are_queued() -> None:
    clock = ManualClock()
    me, _ = comms(clock)
    from_teammate(me, drone_state(1, seq=NOW_US + 1))
    assert me.peers() == {} and me.drops == {}
    alert = target_alert(3, AlertKind.SUSPECTED, make_target_id(3, 1), 1.0, 2.0,
                         confidence=0.5).model_copy(update={"seq": NOW_US})
    from_teammate(me, alert, Channel.ALERT)
    command = MissionCommand(sender=0, t_s=0, kind=CommandKind.RETURN)
    me.handle(KEYS.broadcast_cmd, encode(GS.sign(command, KEYS.broadcast_cmd)))
    assert me.drain_alerts() == [alert] and me.drain_alerts() == []
    (got,) = me.drain_commands()
    assert isinstance(got, MissionCommand) and got.kind is CommandKind.RETURN


def test_commands_not_signed_by_the_ground_station_are_dropped_and_counted() -> None:
    me, _ = comms(ManualClock())
    command = MissionCommand(sender=0, t_s=0, kind=CommandKind.ABORT)
    signed = GS.sign(command, KEYS.broadcast_cmd)
    me.handle(KEYS.broadcast_cmd, encode(command))  # unsigned
    me.handle(KEYS.broadcast_cmd, encode(memory_signer().sign(command, KEYS.broadcast_cmd)))
    me.handle(KEYS.drone(1, Channel.CMD), encode(signed))  # signed for the broadcast key
    me.handle(KEYS.broadcast_cmd, encode(signed))
    me.handle(KEYS.broadcast_cmd, encode(signed))  # replayed
    assert len(me.drain_commands()) == 1
    assert me.auth_refusals == {"unsigned": 1, "bad_signature": 1, "wrong_target": 1,
                                "replayed": 1}
    assert me.drops["replayed"] == 1


def test_without_a_trusted_key_every_command_is_refused() -> None:
    me = DroneComms(FakeBus(), KEYS, 1, ManualClock())  # type: ignore[arg-type]
    command = GS.sign(MissionCommand(sender=0, t_s=0, kind=CommandKind.ABORT), KEYS.broadcast_cmd)
    me.handle(KEYS.broadcast_cmd, encode(command))
    assert me.drain_commands() == [] and me.auth_refusals == {"no_trusted_key": 1}


def test_published_messages_are_stamped_and_decodable() -> None:
    clock = ManualClock(start_s=7.0)
    me, bus = comms(clock)
    me.publish_state(drone_state(1, seq=0))
    me.publish_state(drone_state(1, seq=0))  # the same microsecond: the seq still goes up
    decoder = WireDecoder(KEYS)
    decoded = [decoder.decode(k, p) for k, p, _ in bus.sent]
    assert [m.seq for m in decoded if m] == [NOW_US, NOW_US + 1]
    assert all(m is not None and m.t_s == 7.0 and m.sender == 1 for m in decoded)
    for key, payload, attachment in bus.sent:  # tagged for every other node
        for node in (0, 2, 3):
            assert AUTHS[node].check(1, key, payload, attachment) is None


def test_bad_messages_are_counted_never_raised() -> None:
    clock = ManualClock()
    me, _ = comms(clock)
    key = KEYS.drone(2, Channel.STATE)
    garbage = b"\xff\x00garbage"
    me.handle(key, garbage, AUTHS[2].tag(key, garbage))
    nan = encode(drone_state(2, seq=NOW_US + 1)).replace(b'"x_m":0.0', b'"x_m":NaN')
    me.handle(key, nan, AUTHS[2].tag(key, nan))
    from_teammate(me, drone_state(3, seq=NOW_US + 1), on=2, by=2)  # drone 2 says it is 3
    assert me.drops == {"not_json": 1, "non_finite": 1, "spoofed_sender": 1}
    assert me.peers() == {} and math.isfinite(clock.now_s())


def test_states_published_carry_the_refusal_counts() -> None:
    me, bus = comms(ManualClock())
    me.handle(KEYS.broadcast_cmd, encode(MissionCommand(sender=0, t_s=0, kind=CommandKind.ABORT)))
    me.publish_state(drone_state(1))
    decoded = WireDecoder(KEYS).decode(*bus.sent[-1][:2])
    assert decoded is not None and decoded.refused == {"unsigned": 1}  # type: ignore[attr-defined]


def test_teammates_messages_without_their_senders_tag_never_reach_the_mission() -> None:
    """An outsider's state (no tag, or a made-up one) with a huge seq, drone 3 speaking as
    drone 2 (its own tags on drone 2's key), a tag made for another key, an old state: all
    dropped and counted; drone 2's real state is kept."""
    me, _ = comms(ManualClock())
    real = drone_state(2, 5.0, seq=NOW_US + 1)
    from_teammate(me, real)
    key = KEYS.drone(2, Channel.STATE)
    forged = encode(drone_state(2, 99.0, seq=2**62))
    me.handle(key, forged)  # no tag
    me.handle(key, forged, b"\x01" + bytes((1,)) + b"\x00" * 16)  # a made-up tag for drone 1
    from_teammate(me, drone_state(2, 99.0, seq=2**62), by=3)  # drone 3's tags on drone 2's key
    alert_key = KEYS.drone(2, Channel.ALERT)
    me.handle(key, forged, AUTHS[2].tag(alert_key, forged))  # drone 2's tag, for another key
    from_teammate(me, drone_state(2, 99.0, seq=NOW_US - 60_000_000))  # a minute old
    assert me.peers()[2] == real
    assert me.teammate_refusals == {"unsigned": 1, "bad_signature": 3, "outside_window": 1}
    alert = target_alert(2, AlertKind.CONFIRMED, make_target_id(2, 1), 1.0, 2.0,
                         confidence=0.9).model_copy(update={"seq": NOW_US + 5})
    from_teammate(me, alert, Channel.ALERT)
    from_teammate(me, alert, Channel.ALERT)  # replayed
    assert me.drain_alerts() == [alert]
    assert me.teammate_refusals["replayed"] == 1


def test_without_node_keys_no_teammate_is_heard() -> None:
    me = DroneComms(FakeBus(), KEYS, 1, ManualClock(), wall=fixed_wall)  # type: ignore[arg-type]
    from_teammate(me, drone_state(2, seq=NOW_US))
    assert me.peers() == {} and me.teammate_refusals == {"no_trusted_key": 1}

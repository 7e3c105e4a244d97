"""DroneComms without a network: peers kept fresh by the injected clock, sequence numbers,
liveliness, own echoes, drops counted by reason."""

from __future__ import annotations

import math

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
    encode,
    make_target_id,
)
from tests.support.keys import memory_signer
from tests.support.states import drone_state, target_alert

KEYS = Keys("m")
GS = memory_signer()


class FakeBus:
    def __init__(self) -> None:
        self.sent: list[tuple[str, bytes]] = []

    def put(self, key: str, payload: bytes, *, express: bool = False) -> None:
        self.sent.append((key, payload))


def comms(clock: ManualClock) -> tuple[DroneComms, FakeBus]:
    bus = FakeBus()
    verifier = Verifier(GS.public_key_hex)
    return DroneComms(bus, KEYS, 1, clock, stale_after_s=2.0,  # type: ignore[arg-type]
                      verifier=verifier), bus


def test_peers_go_stale_by_the_injected_clock() -> None:
    clock = ManualClock()
    me, _ = comms(clock)
    me.handle(KEYS.drone(2, Channel.STATE), encode(drone_state(2, seq=1)))
    assert set(me.peers()) == {2}
    clock.advance(1.9)
    assert set(me.peers()) == {2} and me.peer_age_s(2) == 1.9
    clock.advance(0.2)
    assert me.peers() == {}
    (event,) = me.drain_peer_events()
    assert (event.drone_id, event.kind) == (2, PeerEventKind.STALE)
    assert event.last_state is not None and event.last_state.seq == 1


def test_older_or_repeated_sequence_numbers_are_dropped() -> None:
    clock = ManualClock()
    me, _ = comms(clock)
    key = KEYS.drone(2, Channel.STATE)
    me.handle(key, encode(drone_state(2, 5.0, seq=5)))
    me.handle(key, encode(drone_state(2, 99.0, seq=5)))  # replayed
    me.handle(key, encode(drone_state(2, 99.0, seq=3)))  # late
    assert me.peers()[2].x_m == 5.0
    assert me.drops == {"stale_seq": 2}


def test_liveliness_join_vanish_and_restart() -> None:
    clock = ManualClock()
    me, _ = comms(clock)
    me.handle_liveliness(KEYS.alive(2), alive=True)
    me.handle_liveliness(KEYS.alive(1), alive=True)  # our own token
    me.handle_liveliness(KEYS.alive("gs"), alive=True)  # the ground station
    assert me.alive_peers == {2}
    me.handle(KEYS.drone(2, Channel.STATE), encode(drone_state(2, seq=40)))
    me.handle_liveliness(KEYS.alive(2), alive=False)
    assert me.peers() == {} and me.alive_peers == frozenset()
    kinds = [(e.drone_id, e.kind) for e in me.drain_peer_events()]
    assert kinds == [(2, PeerEventKind.JOINED), (2, PeerEventKind.VANISHED)]
    # the restarted drone counts its seq from 1 again: accepted
    me.handle_liveliness(KEYS.alive(2), alive=True)
    me.handle(KEYS.drone(2, Channel.STATE), encode(drone_state(2, seq=1)))
    assert me.peers()[2].seq == 1


def test_own_echoes_are_ignored_and_alerts_commands_are_queued() -> None:
    clock = ManualClock()
    me, _ = comms(clock)
    me.handle(KEYS.drone(1, Channel.STATE), encode(drone_state(1, seq=1)))
    assert me.peers() == {}
    alert = target_alert(3, AlertKind.SUSPECTED, make_target_id(3, 1), 1.0, 2.0, confidence=0.5)
    me.handle(KEYS.drone(3, Channel.ALERT), encode(alert))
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
    me.publish_state(drone_state(1, seq=0))
    decoder = WireDecoder(KEYS)
    decoded = [decoder.decode(k, p) for k, p in bus.sent]
    assert [m.seq for m in decoded if m] == [1, 2]
    assert all(m is not None and m.t_s == 7.0 and m.sender == 1 for m in decoded)


def test_bad_messages_are_counted_never_raised() -> None:
    clock = ManualClock()
    me, _ = comms(clock)
    key = KEYS.drone(2, Channel.STATE)
    me.handle(key, b"\xff\x00garbage")
    me.handle(key, encode(drone_state(2, seq=1)).replace(b'"x_m":0.0', b'"x_m":NaN'))
    me.handle(key, encode(drone_state(3, seq=1)))
    assert me.drops == {"not_json": 1, "non_finite": 1, "spoofed_sender": 1}
    assert me.peers() == {} and math.isfinite(clock.now_s())


def test_states_published_carry_the_refusal_counts() -> None:
    me, bus = comms(ManualClock())
    me.handle(KEYS.broadcast_cmd, encode(MissionCommand(sender=0, t_s=0, kind=CommandKind.ABORT)))
    me.publish_state(drone_state(1))
    decoded = WireDecoder(KEYS).decode(*bus.sent[-1])
    assert decoded is not None and decoded.refused == {"unsigned": 1}  # type: ignore[attr-defined]

"""The transport's receive path with signing on, fed captured frames directly (no sockets; the
same holes over real UDP are in tests/integration/stub/test_transport.py)."""

from __future__ import annotations

from swarmcore.linkspec import parse_link
from swarmcore.mavlink import MavlinkTransport, Received, SigningConfig, mavlink2
from tests.unit.mavlink.frames import KEY, TIMESTAMP_NEAR_MAX, Sender, with_timestamp

GCS_PORT = ("127.0.0.1", 50001)
OTHER_PORT = ("127.0.0.1", 50002)


def vehicle(**signing: object) -> MavlinkTransport:
    return MavlinkTransport(
        parse_link("udpin:127.0.0.1:14540"), system_id=1, component_id=1,
        signing=SigningConfig(key=KEY, **signing),  # type: ignore[arg-type]
    )


def received(link: MavlinkTransport) -> list[Received]:
    out = []
    while (rx := link.recv_nowait()) is not None:
        out.append(rx)
    return out


def test_a_signed_command_replayed_from_another_port_is_refused_and_steers_nothing() -> None:
    link = vehicle()
    frame = Sender().arm()
    link._data_received(frame, GCS_PORT, datagram=True)
    link._data_received(frame, OTHER_PORT, datagram=True)  # the captured frame, replayed
    assert [rx.peer for rx in received(link)] == [GCS_PORT]
    assert link.last_peer == GCS_PORT  # udpin still answers the ground station
    assert link.stats.bad_signature == 1 and link.stats.replayed == 1


def test_a_replay_from_the_same_port_and_an_old_frame_are_refused() -> None:
    link = vehicle()
    gcs = Sender()
    old = gcs.arm()
    new = gcs.arm()
    link._data_received(new, GCS_PORT, datagram=True)
    link._data_received(new, GCS_PORT, datagram=True)
    link._data_received(old, OTHER_PORT, datagram=True)
    assert len(received(link)) == 1
    assert link.stats.replayed == 2


def test_a_new_stream_more_than_a_minute_old_is_refused() -> None:
    link = vehicle()
    gcs = Sender()
    gcs.codec.signing.timestamp -= 61 * 100_000  # captured 61 s ago
    link._data_received(gcs.arm(), GCS_PORT, datagram=True)
    assert received(link) == [] and link.stats.replayed == 1
    gcs.codec.signing.timestamp += 61 * 100_000  # a live sender
    link._data_received(gcs.arm(), GCS_PORT, datagram=True)
    assert len(received(link)) == 1


def test_timestamp_poisoning_frame_leaves_the_genuine_stream_flowing() -> None:
    link = vehicle()
    gcs = Sender()
    link._data_received(gcs.heartbeat(), GCS_PORT, datagram=True)
    forged = with_timestamp(gcs.arm(), TIMESTAMP_NEAR_MAX)  # same stream, bad signature
    link._data_received(forged, GCS_PORT, datagram=True)
    link._data_received(forged, OTHER_PORT, datagram=True)
    for _ in range(5):
        link._data_received(gcs.heartbeat(), GCS_PORT, datagram=True)
    got = received(link)
    assert len(got) == 6 and all(rx.msg.get_type() == "HEARTBEAT" for rx in got)
    assert link.stats.bad_signature == 2 and link.stats.replayed == 0


def test_timestamp_poisoning_of_a_stream_not_yet_heard_changes_nothing() -> None:
    link = vehicle()
    gcs = Sender()
    link._data_received(with_timestamp(gcs.arm(), TIMESTAMP_NEAR_MAX), OTHER_PORT, datagram=True)
    link._data_received(gcs.arm(), GCS_PORT, datagram=True)
    assert [rx.msg.get_type() for rx in received(link)] == ["COMMAND_LONG"]


def test_unsigned_allow_listed_frames_are_delivered_but_do_not_move_the_reply_peer() -> None:
    link = vehicle(allow_unsigned=frozenset({mavlink2.MAVLINK_MSG_ID_HEARTBEAT}))
    link._data_received(Sender().heartbeat(), GCS_PORT, datagram=True)
    link._data_received(Sender(system_id=200, key=None).heartbeat(), OTHER_PORT, datagram=True)
    # a wrongly signed allow-listed frame passes as unsigned, and steers nothing either
    wrong = Sender(system_id=201, key=bytes(32)).heartbeat()
    link._data_received(wrong, OTHER_PORT, datagram=True)
    got = received(link)
    assert [rx.msg.get_signed() for rx in got] == [True, False, False]
    assert link.last_peer == GCS_PORT


def test_without_required_signing_the_reply_peer_follows_any_speaker() -> None:
    link = MavlinkTransport(parse_link("udpin:127.0.0.1:14540"), system_id=1, component_id=1)
    link._data_received(Sender(key=None).heartbeat(), GCS_PORT, datagram=True)
    link._data_received(Sender(system_id=200, key=None).heartbeat(), OTHER_PORT, datagram=True)
    assert link.last_peer == OTHER_PORT



def test_own_signed_frames_reflected_back_are_refused_as_replays() -> None:
    sent: list[bytes] = []
    link = MavlinkTransport(
        parse_link("udpin:127.0.0.1:14540"), system_id=1, component_id=1,
        signing=SigningConfig(key=KEY),
        tap=lambda direction, data, _t: sent.append(data) if direction == "tx" else None,
    )
    link._opened = True  # no socket: the write is replaced
    link._write = lambda _buf, _peer: True  # type: ignore[method-assign]
    assert link.send(mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3), GCS_PORT)
    link._data_received(sent[-1], OTHER_PORT, datagram=True)  # our own frame, reflected
    assert received(link) == [] and link.stats.replayed == 1

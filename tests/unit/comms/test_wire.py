"""The wire schema: round trips, and every reason a message is dropped, counted."""

from __future__ import annotations

import json
import math
from functools import partial

import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarmcore.wire import (
    AUTH_REFUSALS,
    GROUND_STATION_ID,
    AlertKind,
    Channel,
    CommandKind,
    DropReason,
    Keys,
    MissionCommand,
    MissionStart,
    PlanAck,
    PlanOffer,
    WireDecoder,
    WireModel,
    canonical_target_id,
    encode,
    make_target_id,
    nearest_target,
)
from tests.support.states import drone_state, target_alert

KEYS = Keys("m1")
DIGEST = "ab" * 32


# a moving drone's state and a confirmed target's alert
state = partial(drone_state, sender=2, x_m=1.0, y_m=-2.0, t_s=12.5, battery=0.8, seq=7,
                yaw_rad=0.3, vx_m_s=1.5, vz_m_s=-0.1)
alert = partial(target_alert, sender=2, kind=AlertKind.CONFIRMED, target_id=make_target_id(2, 1),
                t_s=3.0, seq=1, ring_radius_m=15.0)


MESSAGES: list[tuple[str, WireModel]] = [
    (KEYS.drone(2, Channel.STATE), state()),
    (KEYS.drone(2, Channel.ALERT), alert()),
    (
        KEYS.drone(3, Channel.PLAN),
        PlanOffer(sender=0, t_s=0.0, mission_id="m1", drone_id=3, digest=DIGEST, plan_text="{}"),
    ),
    (KEYS.drone(3, Channel.PLAN_ACK), PlanAck(sender=3, t_s=1.0, digest=DIGEST, accepted=True)),
    (KEYS.broadcast_cmd, MissionStart(sender=0, t_s=0.0, start_unix_s=1.8e9)),
    (KEYS.drone(4, Channel.CMD), MissionCommand(sender=0, t_s=0.0, kind=CommandKind.RETURN)),
]


@pytest.mark.parametrize(("key", "message"), MESSAGES, ids=lambda m: getattr(m, "type", None))
def test_every_message_type_round_trips(key: str, message: WireModel) -> None:
    decoder = WireDecoder(KEYS)
    assert decoder.decode(key, encode(message)) == message
    assert decoder.accepted == 1 and not decoder.drops


@given(
    x=st.floats(-1e5, 1e5),
    y=st.floats(-1e5, 1e5),
    seq=st.integers(0, 2**62),
    battery=st.floats(0.0, 1.0),
)
def test_state_round_trips_exactly(x: float, y: float, seq: int, battery: float) -> None:
    message = state(x_m=x, y_m=y, seq=seq, battery_frac=battery)
    assert WireDecoder(KEYS).decode(KEYS.drone(2, Channel.STATE), encode(message)) == message


def _state_dict(**changes: object) -> dict[str, object]:
    raw: dict[str, object] = json.loads(encode(state()))
    raw.update(changes)
    return raw


def _json(raw: object) -> bytes:
    return json.dumps(raw).encode()  # json.dumps writes NaN/Infinity tokens, as a bad peer might


STATE_KEY = KEYS.drone(2, Channel.STATE)
DROP_CASES: list[tuple[str, str, bytes]] = [
    ("random bytes", STATE_KEY, bytes(range(256))),
    ("not an object", STATE_KEY, b"[1, 2, 3]"),
    ("truncated json", STATE_KEY, encode(state())[:-5]),
    ("future version", STATE_KEY, _json(_state_dict(v=2))),
    ("no version", STATE_KEY, _json({k: v for k, v in _state_dict().items() if k != "v"})),
    ("NaN position", STATE_KEY, _json(_state_dict(x_m=math.nan))),
    ("infinite speed", STATE_KEY, _json(_state_dict(vx_m_s=math.inf))),
    ("overflowing literal", STATE_KEY, encode(state()).replace(b'"x_m":1.0', b'"x_m":1e999')),
    ("missing field", STATE_KEY, _json({k: v for k, v in _state_dict().items() if k != "z_m"})),
    ("extra field", STATE_KEY, _json(_state_dict(evil=1))),
    ("unknown phase", STATE_KEY, _json(_state_dict(phase="dancing"))),
    ("battery above 1", STATE_KEY, _json(_state_dict(battery_frac=1.5))),
    ("unknown type", STATE_KEY, _json(_state_dict(type="teleport"))),
    ("spoofed sender", STATE_KEY, encode(state(sender=3))),
    (
        "ground station impostor",
        KEYS.broadcast_cmd,
        encode(MissionCommand(sender=5, t_s=0.0, kind=CommandKind.ABORT)),
    ),
    (
        "plan for another drone",
        KEYS.drone(3, Channel.PLAN),
        encode(
            PlanOffer(sender=0, t_s=0, mission_id="m1", drone_id=4, digest=DIGEST, plan_text="")
        ),
    ),
    ("alert on a state key", STATE_KEY, encode(alert())),
    ("other mission", "sar/m2/drone/2/state", encode(state())),
    ("unknown channel", "sar/m1/drone/2/selfie", encode(state())),
    ("too large", STATE_KEY, b" " * 1_100_000),
]
EXPECTED_REASON = {
    "random bytes": DropReason.NOT_JSON,
    "not an object": DropReason.NOT_JSON,
    "truncated json": DropReason.NOT_JSON,
    "future version": DropReason.WRONG_VERSION,
    "no version": DropReason.WRONG_VERSION,
    "NaN position": DropReason.NON_FINITE,
    "infinite speed": DropReason.NON_FINITE,
    "overflowing literal": DropReason.NON_FINITE,
    "missing field": DropReason.BAD_SCHEMA,
    "extra field": DropReason.BAD_SCHEMA,
    "unknown phase": DropReason.BAD_SCHEMA,
    "battery above 1": DropReason.BAD_SCHEMA,
    "unknown type": DropReason.BAD_SCHEMA,
    "spoofed sender": DropReason.SPOOFED_SENDER,
    "ground station impostor": DropReason.SPOOFED_SENDER,
    "plan for another drone": DropReason.SPOOFED_SENDER,
    "alert on a state key": DropReason.WRONG_CHANNEL,
    "other mission": DropReason.UNKNOWN_KEY,
    "unknown channel": DropReason.UNKNOWN_KEY,
    "too large": DropReason.TOO_LARGE,
}


@pytest.mark.parametrize(("name", "key", "payload"), DROP_CASES, ids=[c[0] for c in DROP_CASES])
def test_bad_message_is_dropped_and_counted_by_reason(name: str, key: str, payload: bytes) -> None:
    decoder = WireDecoder(KEYS)
    assert decoder.decode(key, payload) is None
    assert dict(decoder.drops) == {EXPECTED_REASON[name].value: 1}
    assert decoder.accepted == 0


def test_every_decoder_drop_reason_has_a_case() -> None:
    consumer_reasons = {DropReason.STALE_SEQ, DropReason.QUEUE_FULL, *AUTH_REFUSALS}
    assert set(EXPECTED_REASON.values()) == set(DropReason) - consumer_reasons


@given(st.binary(max_size=512))
def test_decoder_never_raises_on_arbitrary_bytes(payload: bytes) -> None:
    decoder = WireDecoder(KEYS)
    decoder.decode(STATE_KEY, payload)
    assert decoder.accepted + sum(decoder.drops.values()) == 1


def test_keys_parse_what_they_build() -> None:
    assert KEYS.parse(KEYS.drone(17, Channel.ALERT)) is not None
    info = KEYS.parse(KEYS.drone(17, Channel.ALERT))
    assert info is not None and (info.channel, info.drone_id) == (Channel.ALERT, 17)
    cmd = KEYS.parse(KEYS.broadcast_cmd)
    assert cmd is not None and (cmd.channel, cmd.drone_id) == (Channel.CMD, None)
    assert KEYS.parse_alive(KEYS.alive(9)) == 9
    assert KEYS.parse_alive(KEYS.alive("gs")) is None
    assert KEYS.drone(1, Channel.STATE) == "sar/m1/drone/1/state"
    assert KEYS.alive(1) == "sar/m1/alive/1"
    with pytest.raises(ValueError, match="mission id"):
        Keys("a/b")
    assert GROUND_STATION_ID == 0


def test_two_drones_seeing_one_survivor_agree_on_one_id() -> None:
    id_a, id_b = make_target_id(1, 3), make_target_id(2, 1)
    assert canonical_target_id([id_a, id_b]) == canonical_target_id([id_b, id_a]) == id_a
    known = {id_b: (26.0, 72.0), make_target_id(3, 1): (100.0, 0.0)}
    assert nearest_target(known, 27.5, 71.0, radius_m=5.0) == id_b
    assert nearest_target(known, 60.0, 60.0, radius_m=5.0) is None

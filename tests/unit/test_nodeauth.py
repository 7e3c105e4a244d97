"""Node keys and pairwise tags (swarmcore.nodeauth): files 0600 and refused when exposed, tags
that only the sender and the receiver can make, the ground station's checked decoder."""

from __future__ import annotations

import stat
import time
from pathlib import Path

import pytest

from swarmcore.bus import BusSample
from swarmcore.errors import ConfigError
from swarmcore.nodeauth import (
    CheckedDecoder,
    NodeAuth,
    ensure_node_keys,
    generate_node_key,
    ground_station_auth,
    load_node_key,
    node_key_name,
    seq_in_window,
)
from swarmcore.wire import Channel, Keys, encode
from tests.support.keys import memory_auths
from tests.support.states import drone_state


def test_key_files_are_private_and_refused_when_exposed(tmp_path: Path) -> None:
    public = generate_node_key(tmp_path / "k", 3)
    private = tmp_path / "k" / node_key_name(3)
    assert stat.S_IMODE(private.stat().st_mode) == 0o600
    assert (tmp_path / "k" / "drone3_x25519.pub").read_text().strip() == public
    with pytest.raises(ConfigError, match="exists"):
        generate_node_key(tmp_path / "k", 3)
    load_node_key(private)
    private.chmod(0o640)
    with pytest.raises(ConfigError, match="chmod 600"):
        load_node_key(private)
    with pytest.raises(ConfigError, match="no node key"):
        load_node_key(tmp_path / "k" / node_key_name(4))
    (tmp_path / "bad.key").write_text("not a key")
    (tmp_path / "bad.key").chmod(0o600)
    with pytest.raises(ConfigError, match="not a PEM"):
        load_node_key(tmp_path / "bad.key")


def test_ensure_makes_only_the_missing_keys(tmp_path: Path) -> None:
    first, made = ensure_node_keys(tmp_path, [0, 1, 2])
    assert made == [0, 1, 2] and sorted(first) == [0, 1, 2]
    again, made = ensure_node_keys(tmp_path, [2, 1, 0, 5])
    assert made == [5] and {k: again[k] for k in (0, 1, 2)} == first


def test_a_tag_proves_the_sender_to_its_receiver_only() -> None:
    auths = memory_auths("m", [0, 1, 2, 3])
    key = Keys("m").drone(1, Channel.STATE)
    payload = b'{"hello": 1}'
    attachment = auths[1].tag(key, payload)
    assert len(attachment) == 1 + 3 * 17
    for receiver in (0, 2, 3):
        assert auths[receiver].check(1, key, payload, attachment) is None
        assert auths[receiver].check(1, key, payload + b" ", attachment) == "bad_signature"
        assert auths[receiver].check(1, key.replace("state", "alert"), payload,
                                     attachment) == "bad_signature"
    # drone 3 speaking as drone 1: its tags are made with its own pair keys
    assert auths[2].check(1, key, payload, auths[3].tag(key, payload)) == "bad_signature"
    assert auths[2].check(1, key, payload, None) == "unsigned"
    assert auths[2].check(1, key, payload, b"\x02" + attachment[1:]) == "malformed_signature"
    assert auths[2].check(9, key, payload, attachment) == "no_trusted_key"


def test_another_mission_gives_other_pair_keys() -> None:
    here, there = memory_auths("m", [1, 2]), memory_auths("n", [1, 2])
    key = "sar/m/drone/1/state"
    assert here[2].check(1, key, b"x", there[1].tag(key, b"x")) == "bad_signature"


def test_a_node_key_the_plan_does_not_list_is_a_clear_error(tmp_path: Path) -> None:
    keys, _ = ensure_node_keys(tmp_path, [0, 1])
    ensure_node_keys(tmp_path / "other", [1])
    with pytest.raises(ConfigError, match="wrong --node-key"):
        NodeAuth(load_node_key(tmp_path / "other" / node_key_name(1)), 1, "m", keys)


def test_the_ground_stations_decoder_keeps_only_tagged_fresh_drone_messages(
    tmp_path: Path,
) -> None:
    from swarmcore.nodeauth import public_hex

    ensure_node_keys(tmp_path, [0, 1])
    gs = ground_station_auth(tmp_path, "m", [1])
    drone = NodeAuth(load_node_key(tmp_path / node_key_name(1)), 1, "m",
                     {0: public_hex(load_node_key(tmp_path / node_key_name(0)).public_key())})
    decoder = CheckedDecoder(Keys("m"), gs)
    key = Keys("m").drone(1, Channel.STATE)
    fresh = encode(drone_state(1, seq=int(time.time() * 1e6)))
    old = encode(drone_state(1, seq=int((time.time() - 120) * 1e6)))
    assert decoder.decode(BusSample(key, fresh, attachment=drone.tag(key, fresh))) is not None
    assert decoder.decode(BusSample(key, fresh)) is None
    assert decoder.decode(BusSample(key, old, attachment=drone.tag(key, old))) is None
    assert decoder.drops == {"unsigned": 1, "outside_window": 1}
    assert CheckedDecoder(Keys("m"), None).decode(
        BusSample(key, fresh, attachment=drone.tag(key, fresh))) is None


def test_seq_window() -> None:
    now = time.time()
    assert seq_in_window(int(now * 1e6), now)
    assert not seq_in_window(int((now - 31) * 1e6), now)
    assert not seq_in_window(int((now + 31) * 1e6), now)

"""swarmcore.auth: the ground station's signature on plan offers and commands, each refusal with
its reason; key files and their modes."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from swarmcore.auth import (
    PRIVATE_KEY_FILE,
    PUBLIC_KEY_FILE,
    WINDOW_S,
    Signer,
    Verifier,
    generate_key_pair,
    load_private_key,
    read_public_key,
)
from swarmcore.errors import ConfigError
from swarmcore.wire import (
    CommandKind,
    DropReason,
    Keys,
    MissionCommand,
    MissionStart,
    WireDecoder,
    encode,
)
from tests.support.keys import memory_signer

KEYS = Keys("m1")
NOW_S = 1_790_000_000.0


def signer_at(unix_s: float) -> Signer:
    base = memory_signer()
    return Signer(base._key, wall=lambda: unix_s)


def verifier_for(signer: Signer, unix_s: float = NOW_S) -> Verifier:
    return Verifier(signer.public_key_hex, wall=lambda: unix_s)


def abort() -> MissionCommand:
    return MissionCommand(sender=0, t_s=0.0, kind=CommandKind.ABORT, reason="test")


def received(key: str, message: MissionCommand | MissionStart) -> MissionCommand | MissionStart:
    """The message as a drone decodes it from the wire."""
    decoded = WireDecoder(KEYS).decode(key, encode(message))
    assert isinstance(decoded, MissionCommand | MissionStart)
    return decoded


def test_a_signed_command_is_accepted_once_after_the_wire() -> None:
    gs = signer_at(NOW_S)
    verifier = verifier_for(gs)
    signed = received(KEYS.broadcast_cmd, gs.sign(abort(), KEYS.broadcast_cmd))
    assert verifier.check(KEYS.broadcast_cmd, signed) is None
    assert verifier.check(KEYS.broadcast_cmd, signed) is DropReason.REPLAYED


def test_successive_signatures_have_increasing_seqs_and_all_pass() -> None:
    gs = signer_at(NOW_S)  # a frozen clock: the seq still increases
    verifier = verifier_for(gs)
    key = KEYS.drone(2, KEYS.parse(KEYS.broadcast_cmd).channel)  # type: ignore[union-attr]
    seqs = []
    for _ in range(3):
        signed = gs.sign(abort(), key)
        seqs.append(signed.seq)
        assert verifier.check(key, signed) is None
    assert seqs == sorted(set(seqs))


def test_an_older_seq_is_refused_as_a_replay() -> None:
    gs = signer_at(NOW_S)
    verifier = verifier_for(gs)
    first, second = gs.sign(abort(), KEYS.broadcast_cmd), gs.sign(abort(), KEYS.broadcast_cmd)
    assert verifier.check(KEYS.broadcast_cmd, second) is None
    assert verifier.check(KEYS.broadcast_cmd, first) is DropReason.REPLAYED


def test_another_key_is_a_bad_signature() -> None:
    verifier = verifier_for(signer_at(NOW_S))
    forged = signer_at(NOW_S).sign(abort(), KEYS.broadcast_cmd)
    assert verifier.check(KEYS.broadcast_cmd, forged) is DropReason.BAD_SIGNATURE


def test_unsigned_and_no_key() -> None:
    gs = signer_at(NOW_S)
    assert verifier_for(gs).check(KEYS.broadcast_cmd, abort()) is DropReason.UNSIGNED
    signed = gs.sign(abort(), KEYS.broadcast_cmd)
    assert Verifier(None).check(KEYS.broadcast_cmd, signed) is DropReason.NO_TRUSTED_KEY


def test_a_changed_field_breaks_the_signature() -> None:
    gs = signer_at(NOW_S)
    signed = gs.sign(abort(), KEYS.broadcast_cmd)
    verifier = verifier_for(gs)
    for update in ({"kind": CommandKind.RETURN}, {"seq": signed.seq + 1},
                   {"reason": "other"}):
        assert verifier.check(KEYS.broadcast_cmd, signed.model_copy(update=update)) \
            is DropReason.BAD_SIGNATURE
    assert signed.auth is not None
    moved = signed.model_copy(update={"auth": signed.auth.model_copy(
        update={"unix_s": NOW_S + 1.0})})
    assert verifier.check(KEYS.broadcast_cmd, moved) is DropReason.BAD_SIGNATURE


def test_wrong_mission_or_drone_is_refused() -> None:
    gs = signer_at(NOW_S)
    verifier = verifier_for(gs)
    other_mission = Keys("m2").broadcast_cmd
    signed = gs.sign(abort(), other_mission)
    assert verifier.check(KEYS.broadcast_cmd, signed) is DropReason.WRONG_TARGET
    for_drone_2 = gs.sign(abort(), "sar/m1/drone/2/cmd")
    assert verifier.check("sar/m1/drone/3/cmd", for_drone_2) is DropReason.WRONG_TARGET
    assert verifier.check("sar/m1/drone/2/cmd", for_drone_2) is None


@pytest.mark.parametrize("offset_s", [-(WINDOW_S + 1.0), WINDOW_S + 1.0])
def test_outside_the_time_window(offset_s: float) -> None:
    gs = signer_at(NOW_S + offset_s)
    signed = gs.sign(abort(), KEYS.broadcast_cmd)
    assert verifier_for(gs).check(KEYS.broadcast_cmd, signed) is DropReason.OUTSIDE_WINDOW


def test_inside_the_time_window() -> None:
    gs = signer_at(NOW_S - WINDOW_S + 1.0)
    assert verifier_for(gs).check(KEYS.broadcast_cmd, gs.sign(abort(), KEYS.broadcast_cmd)) \
        is None


@pytest.mark.parametrize("sig", ["zz" * 64, "ab" * 10, "ab" * 65])
def test_malformed_signature(sig: str) -> None:
    gs = signer_at(NOW_S)
    signed = gs.sign(abort(), KEYS.broadcast_cmd)
    assert signed.auth is not None
    bad = signed.model_copy(update={"auth": signed.auth.model_copy(update={"sig": sig})})
    assert verifier_for(gs).check(KEYS.broadcast_cmd, bad) is DropReason.MALFORMED_SIGNATURE


def test_start_is_signed_like_the_commands() -> None:
    gs = signer_at(NOW_S)
    start = MissionStart(sender=0, t_s=0.0, start_unix_s=NOW_S + 30)
    signed = received(KEYS.broadcast_cmd, gs.sign(start, KEYS.broadcast_cmd))
    assert verifier_for(gs).check(KEYS.broadcast_cmd, signed) is None


def test_a_refused_message_does_not_advance_the_seq() -> None:
    gs = signer_at(NOW_S)
    verifier = verifier_for(gs)
    genuine = gs.sign(abort(), KEYS.broadcast_cmd)
    forged = signer_at(NOW_S).sign(abort(), KEYS.broadcast_cmd)
    forged = forged.model_copy(update={"seq": 2**62})
    assert verifier.check(KEYS.broadcast_cmd, forged) is DropReason.BAD_SIGNATURE
    assert verifier.check(KEYS.broadcast_cmd, genuine) is None


# -- key files ---------------------------------------------------------------------------------


def test_key_pair_files_modes_and_no_overwrite(tmp_path: Path) -> None:
    key_dir = tmp_path / "keys"
    public = generate_key_pair(key_dir)
    assert (key_dir / PRIVATE_KEY_FILE).stat().st_mode & 0o777 == 0o600
    assert read_public_key(key_dir) == public == read_public_key(key_dir / PUBLIC_KEY_FILE)
    assert Signer.load(key_dir).public_key_hex == public
    with pytest.raises(ConfigError, match="exists"):
        generate_key_pair(key_dir)
    assert generate_key_pair(key_dir, force=True) != public


def test_a_private_key_readable_by_others_is_refused(tmp_path: Path) -> None:
    generate_key_pair(tmp_path)
    os.chmod(tmp_path / PRIVATE_KEY_FILE, 0o644)
    with pytest.raises(ConfigError, match="chmod 600"):
        load_private_key(tmp_path)


def test_missing_or_garbage_keys_are_one_line_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="keys init"):
        load_private_key(tmp_path)
    (tmp_path / PUBLIC_KEY_FILE).write_text("not a key\n")
    with pytest.raises(ConfigError, match="not hex"):
        read_public_key(tmp_path)
    (tmp_path / PUBLIC_KEY_FILE).write_text("ab" * 16 + "\n")
    with pytest.raises(ConfigError, match="16 bytes"):
        read_public_key(tmp_path)

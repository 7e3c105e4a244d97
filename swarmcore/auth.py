"""The ground station's Ed25519 key, and signed plan offers and commands.

Only the ground station may offer plans and send `start`, `abort`, `return` and `resume`
(`swarmcore.wire.SignedMessage`). It signs each with its private key (`Signer`); each drone
accepts one only when `Verifier.check` finds it signed by the key it trusts, for the key
expression it arrived on, inside the time window and with a sequence number above the last it
accepted on that key. Everything else is refused with a `DropReason` (counted, never executed).

The signature covers the canonical JSON of the message with `auth.sig` empty (sorted keys, no
spaces), after the domain tag `SIGNED_DOMAIN`: the message's content, its `seq`, the key
expression it was signed for (`auth.to`) and its signing time (`auth.unix_s`).

Replays: a message is refused when its signing time is more than `WINDOW_S` from the drone's wall
clock, or when its `seq` is not above the last accepted on that key expression. The signer's seq
is its wall clock in microseconds (kept strictly increasing in the process), so successive
ground station processes (distribute, then start, then return...) need no shared counter. A
companion that restarts forgets its last seqs: for the first `WINDOW_S` it would accept once more
a command signed in the last `WINDOW_S` seconds for its own mission and key. That is a command the
operator issued a moment ago to this very drone and that `groundstation` itself repeats; every
command is safe to repeat (start carries one absolute time; abort, return, resume are
idempotent), so the replay does nothing the operator did not ask for. Older ones are refused.

Key files (`groundstation keys init`): `gs_ed25519.key` (PKCS#8 PEM, mode 0600; refused when
group or others may read it) and `gs_ed25519.pub` (the public key, 64 hex digits, one line).
"""

from __future__ import annotations

import json
import os
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar, cast

from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey

from swarmcore.errors import ConfigError
from swarmcore.keyfiles import hex_key_bytes, load_private_pem, write_private
from swarmcore.wire import Auth, DropReason, SignedMessage

WINDOW_S = 30.0
"""A signed message is accepted within this many seconds of its signing time (either way)."""
SIGNED_DOMAIN = b"sar-swarm/gs-signed/v1\n"
PRIVATE_KEY_FILE = "gs_ed25519.key"
PUBLIC_KEY_FILE = "gs_ed25519.pub"

M = TypeVar("M", bound=SignedMessage)


def default_key_dir() -> Path:
    """$XDG_CONFIG_HOME/sar-swarm (default ~/.config/sar-swarm): the ground station's keys."""
    base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(base) / "sar-swarm"


def signed_bytes(message: SignedMessage) -> bytes:
    """What the signature covers: the domain tag and the message with `auth.sig` empty."""
    data = message.model_dump(mode="json")
    if data.get("auth") is not None:
        data["auth"]["sig"] = ""
    return SIGNED_DOMAIN + json.dumps(
        data, sort_keys=True, separators=(",", ":"), allow_nan=False
    ).encode()


def public_key_hex(key: Ed25519PublicKey) -> str:
    return key.public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw).hex()


def parse_public_key(text: str, source: str = "public key") -> Ed25519PublicKey:
    """An Ed25519 public key from 64 hex digits; ConfigError (one line) if it is not one."""
    return Ed25519PublicKey.from_public_bytes(
        hex_key_bytes(text, source, "an Ed25519 public key"))


def read_public_key(path: Path) -> str:
    """The public key (hex) in `path` (a .pub file, or a key directory holding one)."""
    if path.is_dir():
        path = path / PUBLIC_KEY_FILE
    try:
        text = path.read_text().strip()
    except OSError as exc:
        raise ConfigError(f"cannot read the ground station key {path}: {exc.strerror}") from None
    return public_key_hex(parse_public_key(text, str(path)))


def generate_key_pair(key_dir: Path, *, force: bool = False) -> str:
    """A new key pair in `key_dir` (made 0700 if new); the public key (hex). ConfigError if a
    private key is there already and not `force`."""
    private = key_dir / PRIVATE_KEY_FILE
    if private.exists() and not force:
        raise ConfigError(f"{private} exists: keep it, or give --force to replace it (every "
                          "drone that pinned the old key must then be given the new one)")
    key_dir.mkdir(parents=True, exist_ok=True, mode=0o700)
    key = Ed25519PrivateKey.generate()
    pem = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                            serialization.NoEncryption())
    write_private(private, pem)
    public = public_key_hex(key.public_key())
    (key_dir / PUBLIC_KEY_FILE).write_text(public + "\n")
    return public


def load_private_key(key_dir: Path) -> Ed25519PrivateKey:
    """The private key in `key_dir`; ConfigError if missing, unreadable, or readable by others."""
    return load_private_pem(key_dir / PRIVATE_KEY_FILE, "ground station key",
                            Ed25519PrivateKey,  # type: ignore[type-abstract]
                            kind="Ed25519",
                            missing=f"run `groundstation keys init --dir {key_dir}`")


class Signer:
    """Signs the ground station's messages (thread-safe)."""

    def __init__(self, key: Ed25519PrivateKey, wall: Callable[[], float] = time.time) -> None:
        self._key = key
        self._wall = wall
        self._last_seq = 0
        self._lock = threading.Lock()
        self.public_key_hex = public_key_hex(key.public_key())

    @classmethod
    def load(cls, key_dir: Path) -> Signer:
        return cls(load_private_key(key_dir))

    def sign(self, message: M, key_expr: str) -> M:
        """`message` for `key_expr`, with a fresh seq and its signature."""
        now_s = self._wall()
        with self._lock:
            self._last_seq = max(self._last_seq + 1, int(now_s * 1e6))
            seq = self._last_seq
        unsigned = message.model_copy(
            update={"seq": seq, "auth": Auth(to=key_expr, unix_s=max(0.0, now_s))}
        )
        sig = self._key.sign(signed_bytes(unsigned)).hex()
        signed = unsigned.model_copy(
            update={"auth": Auth(to=key_expr, unix_s=max(0.0, now_s), sig=sig)}
        )
        return cast(M, signed)


class Verifier:
    """Checks the ground station's messages against the one key a drone trusts (thread-safe:
    zenoh calls it from its threads). Keeps the last seq accepted per key expression."""

    def __init__(
        self,
        public_key: str | None,
        *,
        window_s: float = WINDOW_S,
        wall: Callable[[], float] = time.time,
    ) -> None:
        self._key = None if public_key is None else parse_public_key(public_key)
        self.public_key_hex = public_key
        self.window_s = window_s
        self._wall = wall
        self._last_seq: dict[str, int] = {}
        self._lock = threading.Lock()

    def check(self, key_expr: str, message: SignedMessage) -> DropReason | None:
        """None if `message`, received on `key_expr`, is to be obeyed; else why not. An
        accepted message raises the key's last seq (so the same one is refused after)."""
        reason = self.check_signature(key_expr, message)
        if reason is not None:
            return reason
        with self._lock:
            last = self._last_seq.get(key_expr)
            if last is not None and message.seq <= last:
                return DropReason.REPLAYED
            self._last_seq[key_expr] = message.seq
        return None

    def check_signature(self, key_expr: str, message: SignedMessage) -> DropReason | None:
        """The checks of `check` except the sequence (nothing is recorded)."""
        if self._key is None:
            return DropReason.NO_TRUSTED_KEY
        return verify_with(self._key, key_expr, message, self._wall(), self.window_s)


def verify_with(
    key: Ed25519PublicKey, key_expr: str, message: SignedMessage, now_unix_s: float,
    window_s: float = WINDOW_S,
) -> DropReason | None:
    """Signature, target and time window of `message` against `key` (no replay state)."""
    auth = message.auth
    if auth is None or not auth.sig:
        return DropReason.UNSIGNED
    try:
        sig = bytes.fromhex(auth.sig)
    except ValueError:
        return DropReason.MALFORMED_SIGNATURE
    if len(sig) != 64:
        return DropReason.MALFORMED_SIGNATURE
    try:
        key.verify(sig, signed_bytes(message))
    except InvalidSignature:
        return DropReason.BAD_SIGNATURE
    if auth.to != key_expr:
        return DropReason.WRONG_TARGET
    if abs(auth.unix_s - now_unix_s) > window_s:
        return DropReason.OUTSIDE_WINDOW
    return None

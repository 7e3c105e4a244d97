"""Private key files: written 0600 from the start, refused when group or others may read them.

    write_private(path, pem)                          # 0600 whatever the umask; atomic
    key = load_private_pem(path, "node key", X25519PrivateKey, kind="X25519",
                           missing="make it with `groundstation keys add-drone N`")

Every error is a one-line ConfigError naming the file and what to do (`chmod 600 PATH`).
(The MAVLink signing key, 64 hex digits rather than PEM, has its own reader in
swarmcore.mavlink.signing.)
"""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import TypeVar

from cryptography.hazmat.primitives import serialization

from swarmcore.errors import ConfigError

K = TypeVar("K")


def write_private(path: Path, data: bytes) -> None:
    """`data` into `path`, mode 0600 from its creation (never wider, whatever the umask), in
    place of any file there only once it is all on disk."""
    tmp = path.with_name(path.name + ".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    try:
        os.fchmod(fd, 0o600)
        os.write(fd, data)
        os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, path)


def read_private(path: Path, what: str, *, missing: str) -> bytes:
    """The bytes of the private file `path` (a `what`); ConfigError when it is missing (saying
    `missing`), unreadable, or accessible by group or others."""
    try:
        mode = path.stat().st_mode
        data = path.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"no {what} {path}: {missing}") from None
    except OSError as exc:
        raise ConfigError(f"cannot read the {what} {path}: {exc.strerror}") from None
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise ConfigError(f"{path} is accessible by group or others (mode "
                          f"{stat.S_IMODE(mode):04o}): chmod 600 {path}")
    return data


def load_private_pem(path: Path, what: str, key_type: type[K], *, kind: str, missing: str) -> K:
    """The unencrypted PEM private key of `key_type` (called `kind` in errors) in `path`
    (`read_private`'s checks)."""
    data = read_private(path, what, missing=missing)
    try:
        key = serialization.load_pem_private_key(data, password=None)
    except (ValueError, TypeError):
        raise ConfigError(f"{path} is not a PEM private key") from None
    if not isinstance(key, key_type):
        raise ConfigError(f"{path} is not an {kind} key")
    return key


def hex_key_bytes(text: str, source: str, what: str) -> bytes:
    """The 32 bytes of a key written as 64 hex digits; ConfigError (one line) otherwise."""
    try:
        raw = bytes.fromhex(text.strip())
    except ValueError:
        raise ConfigError(f"{source}: not hex (expected 64 hex digits)") from None
    if len(raw) != 32:
        raise ConfigError(f"{source}: {len(raw)} bytes, {what} has 32")
    return raw

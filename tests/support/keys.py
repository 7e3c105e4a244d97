"""The ground station's signing key for tests, made in the test's own directory."""

from __future__ import annotations

from pathlib import Path

from swarmcore.auth import PRIVATE_KEY_FILE, Signer, generate_key_pair


def gs_signer(work: Path) -> Signer:
    """The signer of the key pair in `work`/keys (made on first use)."""
    key_dir = work / "keys"
    if not (key_dir / PRIVATE_KEY_FILE).exists():
        generate_key_pair(key_dir)
    return Signer.load(key_dir)


def memory_signer() -> Signer:
    """A signer with a fresh key that never touches the disk (unit tests)."""
    from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey

    return Signer(Ed25519PrivateKey.generate())

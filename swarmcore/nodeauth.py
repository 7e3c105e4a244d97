"""What drones publish, authenticated per sender: node keys and pairwise tags.

Every node has its own X25519 key pair: the ground station is node 0 (`gs_x25519.key`), drone N
is node N (`droneN_x25519.key`), made by `groundstation keys add-drone N` (or by `distribute` for
the drones of a plan that have none yet). The plan lists every node's public key
(`Plan.node_keys`, inside the ground station's signed offer).

Each pair of nodes (i, j) derives the same 32-byte key from its static keys,

    K_ij = HKDF-SHA256(X25519(private_i, public_j), info = DOMAIN | mission | min(i,j) | max(i,j))

and a node publishing `payload` on `key_expr` puts in the sample's attachment one tag for every
other node of the plan:

    attachment = VERSION | (j, HMAC-SHA256(K_ij, DOMAIN | key_expr | 0x00 | payload)[:16]) ...

Receiver j checks the tag addressed to it. Only i and j hold K_ij, so nobody else, a teammate
included, can make i's tag for j: a drone cannot speak as another drone, an outsider cannot speak
at all, and a tag made for one key expression does not fit another. The sender's `seq` (its wall
clock in microseconds, strictly increasing) is inside the payload: the receiver refuses a message
signed more than `WINDOW_S` from its own clock, and a state whose `seq` is not above the last one
(a replay).

Why tags and not an Ed25519 signature per message: at 20 drones a companion receives 190 states a
second. One Ed25519 verification costs 60-120 us here (`cryptography`, OpenSSL), 11-23 ms of CPU a
second, a fifth to a third of what the whole companion uses (0.06-0.07 cores, docs/benchmarks.md);
an HMAC costs about a microsecond. The price: a tag proves the sender to its receiver only, not to
a third party, which is all a receiver needs. `bench/bench_agent.py --auth` measures both.
"""

from __future__ import annotations

import hashlib
import hmac
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path

from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric.x25519 import X25519PrivateKey, X25519PublicKey
from cryptography.hazmat.primitives.kdf.hkdf import HKDF

from swarmcore.bus import DRONE_OWN_CHANNELS, BusSample
from swarmcore.errors import ConfigError
from swarmcore.keyfiles import hex_key_bytes, load_private_pem, write_private
from swarmcore.wire import GROUND_STATION_ID, DropReason, Keys, WireDecoder, WireModel

DOMAIN = b"sar-swarm/node-tag/v1\n"
VERSION = 1
TAG_BYTES = 16
WINDOW_S = 30.0
"""A tagged message is accepted within this many seconds of its sender's clock (either way)."""
FROM_DRONES = frozenset(DRONE_OWN_CHANNELS)
"""The channels drones publish on, each message tagged by its sender (the same the access
control lets each drone's certificate publish on)."""


# -- key files -------------------------------------------------------------------------------


def node_key_name(node_id: int) -> str:
    """The private key file's name of node `node_id` (0: the ground station)."""
    return "gs_x25519.key" if node_id == GROUND_STATION_ID else f"drone{node_id}_x25519.key"


def public_hex(key: X25519PublicKey) -> str:
    return key.public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw).hex()


def parse_node_public_key(text: str, source: str = "node key") -> X25519PublicKey:
    """An X25519 public key from 64 hex digits; ConfigError (one line) if it is not one."""
    return X25519PublicKey.from_public_bytes(
        hex_key_bytes(text, source, "an X25519 public key"))


def generate_node_key(key_dir: Path, node_id: int, *, force: bool = False) -> str:
    """A new key pair for `node_id` in `key_dir` (private 0600, `<name>.pub` beside it); its
    public key (hex). ConfigError if the private key exists and not `force`."""
    private = key_dir / node_key_name(node_id)
    if private.exists() and not force:
        raise ConfigError(f"{private} exists: keep it, or give --force to replace it")
    key_dir.mkdir(parents=True, exist_ok=True, mode=0o700)
    key = X25519PrivateKey.generate()
    pem = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                            serialization.NoEncryption())
    write_private(private, pem)
    public = public_hex(key.public_key())
    private.with_suffix(".pub").write_text(public + "\n")
    return public


def node_public_key(key_dir: Path, node_id: int) -> str | None:
    """The public key (hex) of `node_id` in `key_dir`, None if it has none yet."""
    path = (key_dir / node_key_name(node_id)).with_suffix(".pub")
    try:
        text = path.read_text()
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise ConfigError(f"cannot read {path}: {exc.strerror}") from None
    return public_hex(parse_node_public_key(text, str(path)))


def ensure_node_keys(key_dir: Path, node_ids: Iterable[int]) -> tuple[dict[int, str], list[int]]:
    """The public keys of `node_ids` in `key_dir`, made for those without one: (keys, made)."""
    keys: dict[int, str] = {}
    made: list[int] = []
    for node_id in sorted(set(node_ids)):
        public = node_public_key(key_dir, node_id)
        if public is None:
            public = generate_node_key(key_dir, node_id)
            made.append(node_id)
        keys[node_id] = public
    return keys, made


def load_node_key(path: Path, hint: str = "make it with `groundstation keys add-drone N` and "
                  "copy it to the drone (0600)") -> X25519PrivateKey:
    """The X25519 private key in `path`; ConfigError if missing (saying `hint`), unreadable or
    readable by group or others."""
    return load_private_pem(path, "node key", X25519PrivateKey,  # type: ignore[type-abstract]
                            kind="X25519", missing=hint)


# -- tags ------------------------------------------------------------------------------------


def _pair_key(own: X25519PrivateKey, own_id: int, peer: X25519PublicKey, peer_id: int,
              mission_id: str) -> bytes:
    low, high = sorted((own_id, peer_id))
    info = DOMAIN + mission_id.encode() + bytes((low, high))
    return HKDF(algorithm=hashes.SHA256(), length=32, salt=None, info=info).derive(
        own.exchange(peer)
    )


def _mac(pair_key: bytes, key_expr: str, payload: bytes) -> bytes:
    body = DOMAIN + key_expr.encode() + b"\x00" + payload
    return hmac.new(pair_key, body, hashlib.sha256).digest()[:TAG_BYTES]


class NodeAuth:
    """One node's pairwise keys with every other node of a plan: tags what it publishes,
    checks what it receives (thread-safe: nothing changes after construction)."""

    def __init__(self, private_key: X25519PrivateKey, node_id: int, mission_id: str,
                 node_keys: Mapping[int, str]) -> None:
        own_public = public_hex(private_key.public_key())
        listed = node_keys.get(node_id)
        if listed is not None and listed != own_public:
            raise ConfigError(f"the plan lists another key for node {node_id} ({listed[:12]}) "
                              f"than this node's ({own_public[:12]}): wrong --node-key?")
        self.node_id = node_id
        self._pairs = {
            peer_id: _pair_key(private_key, node_id, parse_node_public_key(pub), peer_id,
                               mission_id)
            for peer_id, pub in node_keys.items() if peer_id != node_id
        }
        self._header = bytes((VERSION,))

    @property
    def peers(self) -> frozenset[int]:
        return frozenset(self._pairs)

    def tag(self, key_expr: str, payload: bytes) -> bytes:
        """The attachment for `payload` published on `key_expr`: a tag for every other node."""
        parts = [self._header]
        for peer_id, pair_key in self._pairs.items():
            parts.append(bytes((peer_id,)))
            parts.append(_mac(pair_key, key_expr, payload))
        return b"".join(parts)

    def check(self, sender: int, key_expr: str, payload: bytes,
              attachment: bytes | None) -> DropReason | None:
        """None if `payload` on `key_expr` carries `sender`'s valid tag for this node."""
        pair_key = self._pairs.get(sender)
        if pair_key is None:
            return DropReason.NO_TRUSTED_KEY
        if not attachment:
            return DropReason.UNSIGNED
        if attachment[0] != VERSION or (len(attachment) - 1) % (TAG_BYTES + 1):
            return DropReason.MALFORMED_SIGNATURE
        step = TAG_BYTES + 1
        for at in range(1, len(attachment), step):
            if attachment[at] == self.node_id:
                tag = attachment[at + 1:at + step]
                if hmac.compare_digest(tag, _mac(pair_key, key_expr, payload)):
                    return None
                return DropReason.BAD_SIGNATURE
        return DropReason.UNSIGNED


class SeqClock:
    """Sequence numbers from the wall clock in microseconds, strictly increasing (so a restarted
    sender goes on above its last one)."""

    def __init__(self, wall: Callable[[], float] = time.time) -> None:
        self._wall = wall
        self._last = 0
        self._lock = threading.Lock()

    def next(self) -> int:
        with self._lock:
            self._last = max(self._last + 1, int(self._wall() * 1e6))
            return self._last


def seq_in_window(seq: int, now_unix_s: float, window_s: float = WINDOW_S) -> bool:
    """Whether a `SeqClock` sequence number was taken within `window_s` of `now_unix_s`."""
    return abs(seq / 1e6 - now_unix_s) <= window_s


def ground_station_auth(key_dir: Path, mission_id: str, drone_ids: Iterable[int]) -> NodeAuth:
    """The ground station's NodeAuth (node 0) from `key_dir`: its private node key and the
    drones' public ones there (ConfigError, one line, when its own is missing or exposed)."""
    own = load_node_key(key_dir / node_key_name(GROUND_STATION_ID),
                        f"run `groundstation keys init --dir {key_dir}`")
    keys = {GROUND_STATION_ID: public_hex(own.public_key())}
    for drone_id in drone_ids:
        public = node_public_key(key_dir, drone_id)
        if public is not None:
            keys[drone_id] = public
    return NodeAuth(own, GROUND_STATION_ID, mission_id, keys)


class CheckedDecoder:
    """`WireDecoder` plus the sender's tag and seq window for what drones publish (state,
    alert, plan_ack): the ground station's reading of the drones. Thread-safe; never raises.
    Without `auth` every drone message is dropped (`no_trusted_key`)."""

    def __init__(self, keys: Keys, auth: NodeAuth | None,
                 wall: Callable[[], float] = time.time) -> None:
        self.keys = keys
        self.auth = auth
        self.decoder = WireDecoder(keys)
        self._wall = wall

    @property
    def drops(self) -> Counter[str]:
        return self.decoder.drops

    def decode(self, sample: BusSample) -> WireModel | None:
        if sample.deleted:
            return None
        info = self.keys.parse(sample.key)
        if info is not None and info.channel in FROM_DRONES and info.drone_id is not None:
            refused = (DropReason.NO_TRUSTED_KEY if self.auth is None else self.auth.check(
                info.drone_id, sample.key, sample.payload, sample.attachment))
            if refused is not None:
                self.decoder.count(refused)
                return None
        message = self.decoder.decode(sample.key, sample.payload)
        if message is not None and info is not None and info.channel in FROM_DRONES and (
            not seq_in_window(message.seq, self._wall())
        ):
            self.decoder.count(DropReason.OUTSIDE_WINDOW)
            return None
        return message

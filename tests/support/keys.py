"""The ground station's signing key for tests, made in the test's own directory."""

from __future__ import annotations

from pathlib import Path

from cryptography.hazmat.primitives.asymmetric.x25519 import X25519PrivateKey

from swarmcore.auth import PRIVATE_KEY_FILE, Signer, generate_key_pair
from swarmcore.nodeauth import NodeAuth, ensure_node_keys, node_key_name, public_hex
from swarmcore.plan import Plan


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


def keyed(plan: Plan, work: Path) -> Plan:
    """`plan` listing the node keys of `work`/keys (made there for the nodes without one), as
    `groundstation distribute` offers it."""
    keys, _ = ensure_node_keys(work / "keys", [0, *plan.drones])
    return plan.model_copy(update={"node_keys": keys})


def node_key_args(work: Path, sysid: int) -> list[str]:
    """The companion's `--node-key` for drone `sysid`'s key in `work`/keys (made if missing)."""
    ensure_node_keys(work / "keys", [sysid])
    return ["--node-key", str(work / "keys" / node_key_name(sysid))]


def memory_auths(mission_id: str, node_ids: list[int]) -> dict[int, NodeAuth]:
    """Every node's NodeAuth for a mission, from fresh keys that never touch the disk."""
    private = {n: X25519PrivateKey.generate() for n in node_ids}
    public = {n: public_hex(k.public_key()) for n, k in private.items()}
    return {n: NodeAuth(private[n], n, mission_id, public) for n in node_ids}


def gs_auth(work: Path, plan: Plan) -> NodeAuth:
    """The ground station's NodeAuth from `work`/keys for `plan`'s drones (keys made if
    missing)."""
    from swarmcore.nodeauth import ground_station_auth

    ensure_node_keys(work / "keys", [0, *plan.drones])
    return ground_station_auth(work / "keys", plan.mission_id, plan.drones)


def drone_auth(work: Path, mission_id: str, sysid: int, nodes: list[int]) -> NodeAuth:
    """Drone `sysid`'s NodeAuth from `work`/keys, for the nodes `nodes` (0 = the ground
    station), their keys made there if missing."""
    from swarmcore.nodeauth import load_node_key

    keys, _ = ensure_node_keys(work / "keys", [0, *nodes, sysid])
    return NodeAuth(load_node_key(work / "keys" / node_key_name(sysid)), sysid, mission_id, keys)

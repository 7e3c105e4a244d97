"""What `groundstation simulate --secure` adds to a run: every zenoh session on TLS with mutual
authentication and the swarm's access control, and MAVLink signing between each companion and
its stub vehicle.

In the run's directory: `tls/` (a CA made for the run, the certificates of `gs` and of every
drone, keys 0600, `groundstation.certs`), `bus/drone<N>.yaml` (each companion's bus
configuration, given with `--bus-config`: its tls/127.0.0.1 endpoints, its certificate, the
access control for the mission) and `keys/mavlink.key` (one signing key for the swarm, 0600,
given to every companion and stub with `--signing-key-file`).
"""

from __future__ import annotations

import secrets
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import yaml

from groundstation.certs import NodeFiles, make_swarm_certs
from swarmcore.bus import GROUND_STATION_NAME, BusConfig, SwarmAccess, drone_common_name
from swarmcore.keyfiles import write_private

SIGNING_KEY_FILE = "mavlink.key"


@dataclass(frozen=True)
class SecureRun:
    """The certificates, access control and signing key of one simulated run."""

    out: Path
    nodes: dict[str, NodeFiles]
    access: SwarmAccess
    signing_key_file: Path

    @classmethod
    def prepare(cls, out: Path, mission_id: str, drone_ids: Iterable[int]) -> SecureRun:
        """Make the run's CA, certificates and MAVLink key under `out`."""
        ids = sorted(drone_ids)
        nodes = make_swarm_certs(out / "tls", ids)
        keys = out / "keys"
        keys.mkdir(parents=True, exist_ok=True, mode=0o700)
        signing_key_file = keys / SIGNING_KEY_FILE
        write_private(signing_key_file, (secrets.token_hex(32) + "\n").encode())
        (out / "bus").mkdir(exist_ok=True)
        return cls(out, nodes, SwarmAccess(mission_id=mission_id, drone_ids=ids),
                   signing_key_file)

    def bus(self, node: str, plain: BusConfig) -> BusConfig:
        """`plain` (tcp/ endpoints) for `node` over TLS, with its certificate and the access
        control."""
        return plain.secured(self.nodes[node].tls(), self.access)

    def ground_station_bus(self, plain: BusConfig) -> BusConfig:
        return self.bus(GROUND_STATION_NAME, plain)

    def companion_args(self, sysid: int, listen: str, connect: list[str]) -> list[str]:
        """The companion's bus and signing flags: its bus configuration written to
        `bus/drone<N>.yaml` (the tcp/ endpoints `listen` and `connect`, over TLS)."""
        config = self.bus(drone_common_name(sysid), BusConfig(listen=[listen], connect=connect))
        path = self.out / "bus" / f"{drone_common_name(sysid)}.yaml"
        path.write_text(yaml.safe_dump({"bus": config.model_dump(mode="json")}, sort_keys=False))
        return ["--bus-config", str(path), "--signing-key-file", str(self.signing_key_file)]

    def stub_args(self) -> list[str]:
        return ["--signing-key-file", str(self.signing_key_file)]

"""deploy/'s TLS bus configurations load with the bus's own validators, listen on a mesh address
only (never 0.0.0.0), over TLS only, and open with real certificates in place of theirs."""

from __future__ import annotations

import ipaddress
from pathlib import Path

import pytest

from groundstation.certs import make_swarm_certs
from swarmcore.bus import BusConfig

DEPLOY = Path(__file__).resolve().parents[2] / "deploy"
FILES = ["bus-field-peer-tls.yaml", "bus-ground-router-tls.yaml"]


@pytest.mark.parametrize("name", FILES)
def test_tls_bus_files_listen_on_a_mesh_address_over_tls_only(name: str) -> None:
    config = BusConfig.from_file(DEPLOY / name)
    assert config.tls is not None and config.tls.mutual and config.access_control is not None
    for endpoint in config.listen:
        proto, _, address = endpoint.partition("/")
        host = ipaddress.ip_address(address.rsplit(":", 1)[0])
        assert proto == "tls" and host in ipaddress.ip_network("10.42.0.0/24"), endpoint
    assert not config.multicast_scouting or config.multicast_interface is not None


@pytest.mark.parametrize("name", FILES)
def test_tls_bus_files_make_a_zenoh_configuration(name: str, tmp_path: Path) -> None:
    config = BusConfig.from_file(DEPLOY / name)
    assert config.access_control is not None
    files = make_swarm_certs(tmp_path, config.access_control.drone_ids)
    node = files["gs" if config.mode == "router" else "drone1"]
    assert config.model_copy(update={"tls": node.tls()}).to_zenoh() is not None


def test_the_routers_certificates_are_found_beside_it() -> None:
    config = BusConfig.from_file(DEPLOY / "bus-ground-router-tls.yaml")
    assert config.tls is not None
    assert config.tls.certificate == DEPLOY / "tls" / "gs.crt"  # relative to the file's folder

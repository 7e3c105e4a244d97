"""The bus's TLS section and the swarm's access control (`swarmcore.bus`): what goes into zenoh's
configuration, and one-line errors for certificate files that cannot be used."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import pytest

from groundstation.certs import NodeFiles, make_ca, make_node_cert
from swarmcore.bus import BusConfig, SwarmAccess, TlsConfig, swarm_access_control
from swarmcore.errors import ConfigError


@pytest.fixture
def drone1(tmp_path: Path) -> NodeFiles:
    make_ca(tmp_path)
    return make_node_cert(tmp_path, "drone1")


def _rules_for(acl: dict[str, Any], subject: str) -> list[dict[str, Any]]:
    """The rules of every policy naming `subject`."""
    rules = {r["id"]: r for r in acl["rules"]}
    return [rules[rule] for policy in acl["policies"]
            if subject in policy["subjects"] for rule in policy["rules"]]


def test_a_drone_may_publish_only_its_own_keys_and_the_ground_station_the_missions() -> None:
    acl = swarm_access_control("m1", [2, 1])
    assert acl["enabled"] is True and acl["default_permission"] == "deny"
    subjects = {s["id"]: s["cert_common_names"] for s in acl["subjects"]}
    assert subjects == {"gs": ["gs"], "drone1": ["drone1"], "drone2": ["drone2"]}
    published = {
        subject: sorted(k for r in _rules_for(acl, subject) if "put" in r["messages"]
                        and "ingress" in r["flows"] for k in r["key_exprs"])
        for subject in subjects
    }
    assert published["drone2"] == ["sar/m1/alive/2", "sar/m1/drone/2/alert",
                                   "sar/m1/drone/2/plan_ack", "sar/m1/drone/2/state"]
    assert published["gs"] == ["sar/m1/**"]
    for subject in subjects:
        rules = _rules_for(acl, subject)
        ingress_puts = [r for r in rules if "put" in r["messages"] and "ingress" in r["flows"]]
        assert all("liveliness_token" in r["messages"] for r in ingress_puts)
        assert any("declare_subscriber" in r["messages"] and r["key_exprs"] == ["sar/**"]
                   for r in rules), subject
        assert any(r["flows"] == ["egress"] and "put" in r["messages"] for r in rules), subject


def test_any_mission_when_none_is_named() -> None:
    acl = swarm_access_control(None, [3])
    keys = {k for r in acl["rules"] for k in r["key_exprs"]}
    assert "sar/*/drone/3/state" in keys and "sar/*/**" in keys and "sar/**" in keys


def test_zenoh_takes_the_secure_configuration(drone1: NodeFiles) -> None:
    config = BusConfig(listen=["tls/127.0.0.1:7447"], connect=["tls/127.0.0.1:7448"],
                       tls=drone1.tls(), access_control=SwarmAccess(mission_id="m1",
                                                                    drone_ids=[1, 2]))
    zc = config.to_zenoh()
    tls = json.loads(zc.get_json("transport/link/tls"))
    assert tls["enable_mtls"] is True
    assert tls["connect_certificate"] == tls["listen_certificate"] == str(drone1.certificate)
    assert tls["root_ca_certificate"] == str(drone1.ca_certificate)
    assert json.loads(zc.get_json("transport/link/protocols")) == ["tls"]
    acl = json.loads(zc.get_json("access_control"))
    assert acl["enabled"] is True and len(acl["subjects"]) == 3


def test_defaults_have_no_tls_and_no_access_control() -> None:
    config = BusConfig()
    assert config.tls is None and config.access_control is None
    assert json.loads(config.to_zenoh().get_json("access_control/enabled")) is False


@pytest.mark.parametrize(("data", "says"), [
    ({"listen": ["tcp/127.0.0.1:0"], "tls": {"ca_certificate": "a", "certificate": "b",
                                            "private_key": "c"}}, "every endpoint is tls/"),
    ({"access_control": {"drone_ids": [1]}}, "needs tls"),
    ({"listen": ["tls/127.0.0.1:0"], "tls": {"ca_certificate": "a", "certificate": "b",
                                            "private_key": "c"},
      "access_control": {"drone_ids": [1, 1]}}, "distinct"),
    ({"listen": ["tls/127.0.0.1:0"], "tls": {"ca_certificate": "a", "certificate": "b",
                                            "private_key": "c"},
      "access_control": {"drone_ids": [1], "mission_id": "a/b"}}, "mission id"),
    ({"tls": {"ca_certificate": "a"}}, "certificate"),
])
def test_bad_security_settings_are_config_errors(data: dict[str, object], says: str) -> None:
    with pytest.raises(ConfigError, match=says):
        BusConfig.from_dict(data)


def _config(files: NodeFiles) -> BusConfig:
    return BusConfig(listen=["tls/127.0.0.1:0"], tls=files.tls())


def test_a_missing_certificate_is_one_line(drone1: NodeFiles) -> None:
    drone1.certificate.unlink()
    with pytest.raises(ConfigError) as error:
        _config(drone1).to_zenoh()
    assert str(error.value) == (f"cannot read the TLS certificate {drone1.certificate}: "
                                "No such file or directory")


def test_a_private_key_others_may_read_is_refused(drone1: NodeFiles) -> None:
    os.chmod(drone1.private_key, 0o640)
    with pytest.raises(ConfigError, match="chmod 600"):
        _config(drone1).to_zenoh()


@pytest.mark.parametrize("which", ["ca_certificate", "certificate", "private_key"])
def test_a_file_that_is_not_pem_is_refused(drone1: NodeFiles, which: str) -> None:
    path: Path = getattr(drone1, which)
    path.write_bytes(b"not a pem file\n")
    with pytest.raises(ConfigError, match=r"not .*PEM") as error:
        _config(drone1).to_zenoh()
    assert "\n" not in str(error.value)


def test_relative_certificate_paths_are_taken_from_the_files_folder(tmp_path: Path) -> None:
    path = tmp_path / "bus.yaml"
    path.write_text("bus:\n  listen: [tls/127.0.0.1:0]\n  tls:\n    ca_certificate: tls/ca.crt\n"
                    "    certificate: tls/drone1.crt\n    private_key: /abs/drone1.key\n")
    tls = BusConfig.from_file(path).tls
    assert tls is not None
    assert tls.ca_certificate == tmp_path / "tls/ca.crt"
    assert tls.certificate == tmp_path / "tls/drone1.crt"
    assert tls.private_key == Path("/abs/drone1.key")


def test_secured_turns_tcp_endpoints_into_tls(drone1: NodeFiles) -> None:
    plain = BusConfig(listen=["tcp/127.0.0.1:7447"], connect=["tcp/127.0.0.1:7448"],
                      lease_ms=2000)
    access = SwarmAccess(drone_ids=[1])
    config = plain.secured(drone1.tls(), access)
    assert config.listen == ["tls/127.0.0.1:7447"] and config.connect == ["tls/127.0.0.1:7448"]
    assert config.tls == drone1.tls() and config.access_control == access
    assert config.lease_ms == 2000
    assert isinstance(config.tls, TlsConfig)

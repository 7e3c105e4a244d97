"""The swarm's TLS certificates (`groundstation.certs`, `groundstation keys ca | cert`): who
they name, who signed them, the private keys' modes, no silent overwrite, one-line errors."""

from __future__ import annotations

import ipaddress
import os
from pathlib import Path

import pytest
from cryptography import x509
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import NameOID

from groundstation.certs import (
    CA_CERT,
    CA_KEY,
    check_node,
    make_ca,
    make_node_cert,
    make_swarm_certs,
)
from groundstation.cli import main
from swarmcore.errors import ConfigError


def _cert(path: Path) -> x509.Certificate:
    return x509.load_pem_x509_certificate(path.read_bytes())


def _mode(path: Path) -> int:
    return os.stat(path).st_mode & 0o777


def test_the_ca_is_a_p256_ca_with_a_0600_key(tmp_path: Path) -> None:
    cert_dir = tmp_path / "tls"
    ca = _cert(make_ca(cert_dir))
    assert ca.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
    key = ca.public_key()
    assert isinstance(key, ec.EllipticCurvePublicKey) and key.curve.name == "secp256r1"
    assert _mode(cert_dir / CA_KEY) == 0o600 and _mode(cert_dir) == 0o700


def test_a_node_certificate_names_the_node_and_its_hosts_and_is_signed_by_the_ca(
    tmp_path: Path,
) -> None:
    ca = _cert(make_ca(tmp_path))
    files = make_node_cert(tmp_path, "drone3", hosts=["10.42.0.13", "drone3.mesh"])
    cert = _cert(files.certificate)
    assert cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == "drone3"
    cert.verify_directly_issued_by(ca)
    san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert san.get_values_for_type(x509.IPAddress) == [ipaddress.ip_address("127.0.0.1"),
                                                       ipaddress.ip_address("10.42.0.13")]
    assert san.get_values_for_type(x509.DNSName) == ["localhost", "drone3.mesh"]
    assert not cert.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
    assert cert.not_valid_after_utc <= ca.not_valid_after_utc
    assert _mode(files.private_key) == 0o600
    assert files.ca_certificate == tmp_path / CA_CERT


def test_keys_are_0600_whatever_the_umask(tmp_path: Path) -> None:
    old = os.umask(0)
    try:
        make_ca(tmp_path)
        files = make_node_cert(tmp_path, "gs")
    finally:
        os.umask(old)
    assert _mode(tmp_path / CA_KEY) == _mode(files.private_key) == 0o600


def test_nothing_is_replaced_without_force(tmp_path: Path) -> None:
    make_ca(tmp_path)
    first = make_node_cert(tmp_path, "gs").certificate.read_bytes()
    with pytest.raises(ConfigError, match=r"exists.*--force"):
        make_ca(tmp_path)
    with pytest.raises(ConfigError, match=r"exists.*--force"):
        make_node_cert(tmp_path, "gs")
    assert (tmp_path / "gs.crt").read_bytes() == first
    assert make_node_cert(tmp_path, "gs", force=True).certificate.read_bytes() != first


@pytest.mark.parametrize("node", ["drone0", "drone251", "drone03", "ground", "gs ", "Drone1"])
def test_only_gs_and_drone_ids_are_node_names(node: str) -> None:
    with pytest.raises(ConfigError, match="gs or drone<N>"):
        check_node(node)
    assert check_node("drone250") == "drone250" and check_node("gs") == "gs"


def test_no_ca_and_bad_hosts_are_one_line_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="keys ca"):
        make_node_cert(tmp_path, "gs")
    make_ca(tmp_path)
    with pytest.raises(ConfigError, match="neither an IP address nor a DNS name"):
        make_node_cert(tmp_path, "gs", hosts=["bad host!"])
    assert not (tmp_path / "gs.key").exists()


def test_a_swarm_is_a_ca_and_every_nodes_certificate(tmp_path: Path) -> None:
    files = make_swarm_certs(tmp_path, [1, 2, 3])
    assert sorted(files) == ["drone1", "drone2", "drone3", "gs"]
    ca = _cert(tmp_path / CA_CERT)
    for node in files.values():
        _cert(node.certificate).verify_directly_issued_by(ca)


def test_the_keys_cli_makes_the_ca_and_certificates(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cert_dir = str(tmp_path / "tls")
    assert main(["keys", "ca", "--dir", cert_dir]) == 0
    assert main(["keys", "cert", "--node", "drone2", "--host", "10.42.0.12", "--dir",
                 cert_dir]) == 0
    assert "drone2.key" in capsys.readouterr().out
    assert main(["keys", "cert", "--node", "drone2", "--dir", cert_dir]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--force" in err[0]
    assert main(["keys", "cert", "--node", "uav7", "--dir", cert_dir]) == 1
    assert "gs or drone<N>" in capsys.readouterr().err

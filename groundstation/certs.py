"""The swarm's TLS certificates for zenoh: a CA and one certificate per node (`keys`).

    groundstation keys ca                          # ~/.config/sar-swarm/tls/ca.{crt,key}
    groundstation keys cert --node gs --host 10.42.0.1
    groundstation keys cert --node drone3 --host 10.42.0.13

Every node's zenoh session (`swarmcore.bus.TlsConfig`) trusts the CA and presents its own
certificate, with mutual authentication: a peer without a certificate of this CA is refused in
the TLS handshake. The common name says who the node is, `gs` or `drone<N>`, and zenoh's access
control (`swarmcore.bus.swarm_access_control`) says by that name what each may publish.

Keys are ECDSA P-256 (rustls, zenoh's TLS, also takes Ed25519; P-256 is what every TLS stack
takes). Certificates name `localhost` and 127.0.0.1, and the `--host` addresses (the node's mesh
address: peers connecting to it check the name). Private keys are PKCS#8 PEM written 0600, never
replaced without `force`. The CA's key signs new nodes in: keep it on the ground station only.
"""

from __future__ import annotations

import argparse
import datetime
import ipaddress
import re
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from swarmcore.auth import default_key_dir
from swarmcore.bus import GROUND_STATION_NAME, TlsConfig, drone_common_name
from swarmcore.errors import ConfigError
from swarmcore.keyfiles import write_private
from swarmcore.wire import MAX_DRONE_ID

CA_CERT = "ca.crt"
CA_KEY = "ca.key"
CA_DAYS = 3650
NODE_DAYS = 730
LOCAL_HOSTS = ("localhost", "127.0.0.1")
"""Every certificate names these: tests and `simulate --secure` run on the loopback."""

_NODE = re.compile(r"gs|drone([1-9][0-9]{0,2})")


def default_cert_dir() -> Path:
    """The `tls` folder of the ground station's key directory."""
    return default_key_dir() / "tls"


def check_node(node: str) -> str:
    """`node` if it is `gs` or `drone<N>` with N a drone id; ConfigError (one line) if not."""
    found = _NODE.fullmatch(node)
    if found is None or (found.group(1) is not None and int(found.group(1)) > MAX_DRONE_ID):
        raise ConfigError(f"node {node!r}: give gs or drone<N> with N 1-{MAX_DRONE_ID}")
    return node


@dataclass(frozen=True)
class NodeFiles:
    """Where one node's certificate and key are, and the swarm's CA certificate."""

    ca_certificate: Path
    certificate: Path
    private_key: Path

    def tls(self) -> TlsConfig:
        """The bus's TLS section for this node."""
        return TlsConfig(ca_certificate=self.ca_certificate, certificate=self.certificate,
                         private_key=self.private_key)


def node_files(cert_dir: Path, node: str) -> NodeFiles:
    return NodeFiles(cert_dir / CA_CERT, cert_dir / f"{node}.crt", cert_dir / f"{node}.key")


def _refuse_overwrite(paths: Iterable[Path], force: bool, what: str) -> None:
    if force:
        return
    for path in paths:
        if path.exists():
            raise ConfigError(f"{path} exists: keep it, or give --force to replace {what}")


def _pem_key(key: ec.EllipticCurvePrivateKey) -> bytes:
    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())


def _pem_cert(cert: x509.Certificate) -> bytes:
    return cert.public_bytes(serialization.Encoding.PEM)


def _key_usage(*, ca: bool) -> x509.KeyUsage:
    return x509.KeyUsage(digital_signature=True, content_commitment=False,
                         key_encipherment=False, data_encipherment=False, key_agreement=False,
                         key_cert_sign=ca, crl_sign=ca, encipher_only=False, decipher_only=False)


def _now() -> datetime.datetime:
    return datetime.datetime.now(datetime.UTC)


def make_ca(cert_dir: Path, *, force: bool = False, days: int = CA_DAYS) -> Path:
    """A new CA (`ca.crt`, `ca.key` 0600) in `cert_dir` (made 0700 if new); its certificate's
    path. ConfigError if one is there and not `force` (every node's certificate must then be
    made again)."""
    cert_path, key_path = cert_dir / CA_CERT, cert_dir / CA_KEY
    _refuse_overwrite([key_path, cert_path], force, "the CA (every node's certificate must "
                                                    "then be made again)")
    cert_dir.mkdir(parents=True, exist_ok=True, mode=0o700)
    key = ec.generate_private_key(ec.SECP256R1())
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "sar-swarm CA")])
    now = _now()
    cert = (
        x509.CertificateBuilder()
        .subject_name(name).issuer_name(name).public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(now + datetime.timedelta(days=days))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(_key_usage(ca=True), critical=True)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()),
                       critical=False)
        .sign(key, hashes.SHA256())
    )
    write_private(key_path, _pem_key(key))
    cert_path.write_bytes(_pem_cert(cert))
    return cert_path


def _load_ca(cert_dir: Path) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    cert_path, key_path = cert_dir / CA_CERT, cert_dir / CA_KEY
    try:
        key_data, cert_data = key_path.read_bytes(), cert_path.read_bytes()
    except FileNotFoundError as exc:
        raise ConfigError(f"no CA {exc.filename}: run `groundstation keys ca --dir "
                          f"{cert_dir}` first") from None
    except OSError as exc:
        raise ConfigError(f"cannot read the CA {exc.filename}: {exc.strerror}") from None
    try:
        key = serialization.load_pem_private_key(key_data, password=None)
        cert = x509.load_pem_x509_certificate(cert_data)
    except (ValueError, TypeError):
        raise ConfigError(f"the CA in {cert_dir} is not a PEM key and certificate") from None
    if not isinstance(key, ec.EllipticCurvePrivateKey):
        raise ConfigError(f"{key_path} is not an ECDSA key")
    return key, cert


def _subject_alt_names(hosts: Iterable[str]) -> list[x509.GeneralName]:
    names: list[x509.GeneralName] = []
    for host in dict.fromkeys([*LOCAL_HOSTS, *hosts]):  # in order, once each
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(host)))
        except ValueError:
            if not re.fullmatch(r"[A-Za-z0-9]([A-Za-z0-9.-]{0,251}[A-Za-z0-9])?", host):
                raise ConfigError(f"host {host!r} is neither an IP address nor a DNS name") \
                    from None
            names.append(x509.DNSName(host))
    return names


def make_node_cert(cert_dir: Path, node: str, *, hosts: Iterable[str] = (), force: bool = False,
                   days: int = NODE_DAYS) -> NodeFiles:
    """`node`'s certificate (common name `node`, signed by the CA in `cert_dir`) and its key
    (0600), `<node>.crt` and `<node>.key` in `cert_dir`. ConfigError if they exist and not
    `force`, or if there is no CA."""
    files = node_files(cert_dir, check_node(node))
    san = _subject_alt_names(hosts)
    _refuse_overwrite([files.private_key, files.certificate], force, f"{node}'s certificate")
    ca_key, ca_cert = _load_ca(cert_dir)
    key = ec.generate_private_key(ec.SECP256R1())
    now = _now()
    cert = (
        x509.CertificateBuilder()
        .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, node)]))
        .issuer_name(ca_cert.subject).public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(min(now + datetime.timedelta(days=days), ca_cert.not_valid_after_utc))
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(_key_usage(ca=False), critical=True)
        .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                              ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False)
        .add_extension(x509.SubjectAlternativeName(san), critical=False)
        .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()),
                       critical=False)
        .sign(ca_key, hashes.SHA256())
    )
    write_private(files.private_key, _pem_key(key))
    files.certificate.write_bytes(_pem_cert(cert))
    return files


def make_swarm_certs(cert_dir: Path, drone_ids: Iterable[int]) -> dict[str, NodeFiles]:
    """A fresh CA and the certificates of `gs` and every drone, for a run on the loopback
    (`groundstation simulate --secure`): node name -> its files. Replaces what is there."""
    make_ca(cert_dir, force=True)
    nodes = [GROUND_STATION_NAME, *(drone_common_name(i) for i in drone_ids)]
    return {node: make_node_cert(cert_dir, node, force=True) for node in nodes}


# -- `groundstation keys ca | cert` ------------------------------------------------------------


def add_cert_actions(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """`ca` and `cert`, under `groundstation keys`."""
    ca = sub.add_parser("ca", help="make the swarm's TLS CA (zenoh; private key 0600)")
    ca.add_argument("--dir", type=Path, default=None, metavar="DIR",
                    help=f"where to write it (default {default_cert_dir()})")
    ca.add_argument("--force", action="store_true",
                    help="replace the CA (every node's certificate must then be made again)")
    ca.set_defaults(func=run_ca)
    cert = sub.add_parser("cert", help="make a node's TLS certificate, signed by the CA")
    cert.add_argument("--node", required=True, metavar="NODE",
                      help="gs or drone<N>: the certificate's common name, what the access "
                           "control knows it by")
    cert.add_argument("--host", action="append", default=[], metavar="HOST",
                      help="an address or name peers reach it at (its mesh address; repeat); "
                           "localhost and 127.0.0.1 always")
    cert.add_argument("--dir", type=Path, default=None, metavar="DIR",
                      help=f"the CA's folder, where it is written (default {default_cert_dir()})")
    cert.add_argument("--force", action="store_true", help="replace the node's certificate")
    cert.set_defaults(func=run_cert)


def run_ca(args: argparse.Namespace) -> int:
    cert_dir: Path = args.dir if args.dir is not None else default_cert_dir()
    cert = make_ca(cert_dir, force=args.force)
    print(f"keys: CA {cert} (give it to every node) and {cert_dir / CA_KEY} (0600: it signs "
          "nodes in, keep it on the ground station)")
    return 0


def run_cert(args: argparse.Namespace) -> int:
    cert_dir: Path = args.dir if args.dir is not None else default_cert_dir()
    files = make_node_cert(cert_dir, args.node, hosts=args.host, force=args.force)
    print(f"keys: {args.node}'s certificate {files.certificate} and key {files.private_key} "
          f"(0600): install them with {files.ca_certificate} on {args.node}")
    return 0

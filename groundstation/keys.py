"""`groundstation keys`: the ground station's signing key (Ed25519, swarmcore.auth).

    groundstation keys init                    # ~/.config/sar-swarm/gs_ed25519.{key,pub}
    groundstation keys init --dir /etc/sar-gs --force
    groundstation keys show                    # print the public key
    groundstation keys add-drone 3             # drone 3's node key: drone3_x25519.{key,pub}

Plan offers and the operator's commands (`distribute`, `start`, `abort`, `return`, `resume`)
are signed with the private key (`--key-dir`, default `swarmcore.auth.default_key_dir()`:
$XDG_CONFIG_HOME/sar-swarm, else ~/.config/sar-swarm). The private key file is written 0600 and
refused when group or others may read it; `init` refuses to replace it without `--force`. The
public key goes to the drones inside the offered plan (pinned on their first plan) or by hand
(`companion --gs-key FILE`).

Node keys (X25519, swarmcore.nodeauth) authenticate what each node publishes: `init` also makes
the ground station's (`gs_x25519.key`), `add-drone N` drone N's (`droneN_x25519.key`, to be
copied to that drone, 0600, for `companion --node-key`). `distribute` lists the public halves in
the plan it offers and makes the ones still missing.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from swarmcore.auth import (
    PRIVATE_KEY_FILE,
    PUBLIC_KEY_FILE,
    Signer,
    default_key_dir,
    generate_key_pair,
    read_public_key,
)
from swarmcore.errors import ConfigError
from swarmcore.nodeauth import generate_node_key, node_key_name
from swarmcore.wire import GROUND_STATION_ID, MAX_DRONE_ID

NAME = "keys"


def add_key_argument(p: argparse.ArgumentParser) -> None:
    """--key-dir, for the commands that sign."""
    p.add_argument(
        "--key-dir", type=Path, default=None, metavar="DIR",
        help=f"the ground station's key pair ({PRIVATE_KEY_FILE}; default {default_key_dir()})",
    )


def key_dir_from(args: argparse.Namespace) -> Path:
    """--key-dir, or the default key directory."""
    key_dir: Path | None = getattr(args, "key_dir", None)
    return key_dir if key_dir is not None else default_key_dir()


def signer_from(args: argparse.Namespace) -> Signer:
    """The signer of --key-dir (ConfigError, one line, when the key is missing or exposed)."""
    return Signer.load(key_dir_from(args))


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        NAME, help="the ground station's signing key (init, show)",
        description="Make or show the Ed25519 key pair that signs plan offers and commands.",
    )
    sub = p.add_subparsers(dest="keys_command", required=True, metavar="ACTION")
    init = sub.add_parser("init", help="make a new key pair (private key 0600)")
    init.add_argument("--dir", type=Path, default=None, metavar="DIR",
                      help=f"where to write it (default {default_key_dir()})")
    init.add_argument("--force", action="store_true", help="replace an existing key pair")
    init.set_defaults(func=run_init)
    show = sub.add_parser("show", help="print the public key")
    show.add_argument("--dir", type=Path, default=None, metavar="DIR",
                      help=f"the key directory (default {default_key_dir()})")
    show.set_defaults(func=run_show)
    drone = sub.add_parser("add-drone", help="make a drone's node key (private key 0600)")
    drone.add_argument("sysid", type=int, help="the drone's system id (1-250)")
    drone.add_argument("--dir", type=Path, default=None, metavar="DIR",
                       help=f"the key directory (default {default_key_dir()})")
    drone.add_argument("--force", action="store_true", help="replace the drone's key")
    drone.set_defaults(func=run_add_drone)
    from groundstation.certs import add_cert_actions  # the TLS CA and node certificates
    add_cert_actions(sub)


def run_init(args: argparse.Namespace) -> int:
    key_dir: Path = args.dir if args.dir is not None else default_key_dir()
    public = generate_key_pair(key_dir, force=args.force)
    print(f"keys: private key {key_dir / PRIVATE_KEY_FILE} (0600, back it up, keep it secret)")
    print(f"keys: public key {key_dir / PUBLIC_KEY_FILE}: {public}")
    generate_node_key(key_dir, GROUND_STATION_ID, force=True)
    print(f"keys: node key {key_dir / node_key_name(GROUND_STATION_ID)} (0600)")
    return 0


def run_add_drone(args: argparse.Namespace) -> int:
    if not 1 <= args.sysid <= MAX_DRONE_ID:
        raise ConfigError(f"drone {args.sysid}: a system id is 1-{MAX_DRONE_ID}")
    key_dir: Path = args.dir if args.dir is not None else default_key_dir()
    public = generate_node_key(key_dir, args.sysid, force=args.force)
    private = key_dir / node_key_name(args.sysid)
    print(f"keys: drone {args.sysid}'s node key {private} (0600): copy it to the drone "
          f"(companion --node-key), then delete it here if you like; public {public}")
    return 0


def run_show(args: argparse.Namespace) -> int:
    key_dir: Path = args.dir if args.dir is not None else default_key_dir()
    Signer.load(key_dir)  # the private key is there and not exposed
    print(read_public_key(key_dir))
    return 0

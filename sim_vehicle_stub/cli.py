"""The `sim_vehicle_stub` command line.

    sim_vehicle_stub --sysid 1 --autopilot px4 --link udpout:127.0.0.1:14540 --home 42.0,12.0,0
                     [--speedup K] [--signing-key-file FILE | --signing-key HEX]
                     [--truth-log PATH] [--ready-after-s S]
                     [--prearm-after-s S]
                     [--offboard-loss-s S] [--px4-set-mode-double-ack] [--guided-timeout-s S]
                     [--battery-mah MAH]
                     [--wind-speed-m-s V --wind-seed N] [--gps-noise-m SIGMA --gps-seed N]
                     [--param NAME=VALUE ...]

Bad arguments: one line on stderr and exit status 2, before anything is created (a signing key
file open to group or others is one: `chmod 600 FILE`).
SIGINT/SIGTERM stop the vehicle cleanly (exit 0); the truth log is flushed line by line.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import logging
import math
import signal
import sys
from pathlib import Path
from typing import NoReturn

from sim_vehicle_stub.kinematics import KinematicLimits
from sim_vehicle_stub.personality import PERSONALITIES
from sim_vehicle_stub.server import RunOptions, run_stub
from sim_vehicle_stub.state import StubConfig
from swarmcore.errors import ConfigError, LinkError
from swarmcore.geodesy import parse_lat_lon_alt
from swarmcore.linkspec import parse_link
from swarmcore.logsetup import configure_logging
from swarmcore.mavlink import parse_signing_key, read_signing_key_file

PROG = "sim_vehicle_stub"
MAX_SPEEDUP = 1000.0


class _OneLineParser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


def _positive(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def _non_negative(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value >= 0.0):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text!r}")
    return value


def _sysid(text: str) -> int:
    value = int(text)
    if not 1 <= value <= 254:
        raise argparse.ArgumentTypeError(f"must be in 1..254, got {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    p = _OneLineParser(prog=PROG, description="A MAVLink kinematic vehicle (PX4 or ArduPilot).")
    p.add_argument("--sysid", type=_sysid, default=1, help="MAVLink system id (1..254)")
    p.add_argument("--autopilot", choices=sorted(PERSONALITIES), default="px4")
    p.add_argument("--link", default="udpout:127.0.0.1:14540",
                   help="udpout:HOST:PORT, udpin:HOST:PORT, tcpin:HOST:PORT, tcp:, serial:")
    p.add_argument("--gcs-link", action="append", default=[], metavar="SPEC",
                   help="a further MAVLink link, e.g. for a ground station (repeatable), as "
                        "PX4's and ArduPilot's extra MAVLink ports")
    p.add_argument("--home", default="42.0,12.0,0",
                   help="LAT,LON[,ALT_AMSL] (deg, deg, m above mean sea level): the boot point")
    p.add_argument("--speedup", type=_positive, default=1.0, help="simulated time per wall time")
    key = p.add_mutually_exclusive_group()
    key.add_argument("--signing-key-file", type=Path, default=None,
                     help="a file of 64 hex digits, mode 0600: MAVLink 2 signing on")
    key.add_argument("--signing-key", default=None,
                     help="64 hex digits: MAVLink 2 signing on (tests; a file keeps it out of ps)")
    p.add_argument("--truth-log", type=Path, default=None, help="JSON-lines truth log path")
    p.add_argument("--truth-rate-hz", type=_positive, default=10.0)
    p.add_argument("--ready-after-s", type=_non_negative, default=None,
                   help="simulated seconds until the EKF has an absolute position "
                        "(default: px4 5, ardupilot 40)")
    p.add_argument("--prearm-after-s", type=_non_negative, default=None,
                   help="simulated seconds until the pre-arm health bit (default: px4 with the "
                        "position, ardupilot 18 s before it)")
    p.add_argument("--offboard-loss-s", type=_non_negative, default=None,
                   help="PX4 COM_OF_LOSS_T")
    p.add_argument("--px4-set-mode-double-ack", action="store_true",
                   help="answer DO_SET_MODE twice (ACCEPTED, then the result), as PX4 main "
                        "did before its PR #27343")
    p.add_argument("--guided-timeout-s", type=_positive, default=None,
                   help="ArduPilot GUID_TIMEOUT")
    p.add_argument("--battery-mah", type=_positive, default=None,
                   help="battery capacity, mAh (default 3300, as ArduCopter SITL's copter)")
    p.add_argument("--wind-speed-m-s", type=_non_negative, default=0.0)
    p.add_argument("--wind-seed", type=int, default=0)
    p.add_argument("--gps-noise-m", type=_non_negative, default=0.0)
    p.add_argument("--gps-seed", type=int, default=0)
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="set a modelled autopilot parameter at boot (repeatable)")
    p.add_argument("--allow-remote", action="store_true",
                   help="allow a link address other than loopback")
    p.add_argument("--log-level", default="INFO",
                   choices=["DEBUG", "INFO", "WARNING", "ERROR"])
    return p


def config_from_args(args: argparse.Namespace) -> tuple[StubConfig, RunOptions]:
    """Validate everything; ConfigError (one line) for anything unusable."""
    link, *gcs_links = (parse_link(text) for text in (args.link, *args.gcs_link))
    for spec in (link, *gcs_links):
        if spec.kind != "serial" and not spec.is_loopback and not args.allow_remote:
            raise ConfigError(f"link {spec} is not on loopback (pass --allow-remote to allow it)")
    home = parse_lat_lon_alt(args.home)
    if args.speedup > MAX_SPEEDUP:
        raise ConfigError(f"--speedup {args.speedup} is above {MAX_SPEEDUP:g}")
    key = None
    if args.signing_key_file is not None:
        key = read_signing_key_file(args.signing_key_file)
    elif args.signing_key is not None:
        key = parse_signing_key(args.signing_key)
    params: dict[str, float] = {}
    personality = PERSONALITIES[args.autopilot]
    names = {spec.name for spec in personality.params}
    for item in args.param:
        name, sep, value_text = item.partition("=")
        name = name.strip().upper()
        if not sep or name not in names:
            raise ConfigError(f"--param {item!r}: expected NAME=VALUE with NAME one of "
                              f"{', '.join(sorted(names))}")
        try:
            params[name] = float(value_text)
        except ValueError:
            raise ConfigError(f"--param {item!r}: {value_text!r} is not a number") from None
    if args.offboard_loss_s is not None:
        if args.autopilot != "px4":
            raise ConfigError("--offboard-loss-s applies to --autopilot px4")
        params["COM_OF_LOSS_T"] = args.offboard_loss_s
    if args.px4_set_mode_double_ack and args.autopilot != "px4":
        raise ConfigError("--px4-set-mode-double-ack applies to --autopilot px4")
    if args.guided_timeout_s is not None:
        if args.autopilot != "ardupilot":
            raise ConfigError("--guided-timeout-s applies to --autopilot ardupilot")
        params["GUID_TIMEOUT"] = args.guided_timeout_s
    if args.battery_mah is not None:
        params["BAT1_CAPACITY" if args.autopilot == "px4" else "BATT_CAPACITY"] = args.battery_mah
        if args.autopilot == "ardupilot" and "BATT_LOW_MAH" not in params:
            params["BATT_LOW_MAH"] = 0.2 * args.battery_mah
    if args.truth_log is not None:
        parent = args.truth_log.resolve().parent
        if not parent.is_dir():
            raise ConfigError(f"--truth-log: directory {parent} does not exist")
        if args.truth_log.is_dir():
            raise ConfigError(f"--truth-log: {args.truth_log} is a directory")
    config = StubConfig(
        home=home, system_id=args.sysid, autopilot=args.autopilot,
        ready_after_s=args.ready_after_s, prearm_after_s=args.prearm_after_s,
        wind_speed_m_s=args.wind_speed_m_s,
        wind_seed=args.wind_seed, gps_noise_m=args.gps_noise_m, gps_seed=args.gps_seed,
        params=params, limits=KinematicLimits(),
        px4_set_mode_double_ack=args.px4_set_mode_double_ack,
    )
    # the parameter ranges are checked by building the parameter store once
    from sim_vehicle_stub.params import ParamStore

    store = ParamStore(personality.params, personality.param_bytewise)
    for name, value in params.items():
        try:
            store.set_initial(name, value)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
    options = RunOptions(
        link=link, speedup=args.speedup, signing_key=key, truth_log=args.truth_log,
        truth_rate_hz=args.truth_rate_hz, extra_links=tuple(gcs_links),
    )
    return config, options


async def _main_async(config: StubConfig, options: RunOptions) -> None:
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for signum in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError, RuntimeError):
            loop.add_signal_handler(signum, stop.set)
    await run_stub(config, options, stop)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        config, options = config_from_args(args)
    except ConfigError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    configure_logging(args.log_level, drone_id=config.system_id)
    logging.getLogger("pymavlink").setLevel(logging.WARNING)
    try:
        asyncio.run(_main_async(config, options))
    except LinkError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())

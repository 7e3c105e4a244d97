"""The `groundstation` command line: one subcommand per module.

Each subcommand module provides `add_parser(subparsers)`, which registers its parser and sets
`func` (args -> exit code). Add a command by adding its module to `_COMMANDS`.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from types import ModuleType

from groundstation import distribute, keys, monitor, operate, report, simulate
from groundstation.planning import command as plan_command
from groundstation.web import command as web
from swarmcore.errors import SwarmError
from swarmcore.logsetup import configure_logging

_COMMANDS: tuple[ModuleType, ...] = (
    plan_command, keys, distribute, operate, monitor, simulate, report, web,
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="groundstation", description="Ground station of the SAR drone swarm."
    )
    parser.add_argument("--log-level", default="WARNING", help="DEBUG, INFO, WARNING, ERROR")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in _COMMANDS:
        module.add_parser(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    configure_logging(args.log_level)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except SwarmError as exc:
        print(f"groundstation {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"groundstation {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

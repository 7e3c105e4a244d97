"""The `sim_vehicle_stub` command line."""

from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> int:
    print("sim_vehicle_stub: not implemented yet (see the open issues)", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())

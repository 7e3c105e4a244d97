"""The `groundstation` command line."""

from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> int:
    print("groundstation: not implemented yet (see the open issues)", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())

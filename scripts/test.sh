#!/usr/bin/env bash
# The whole test suite: lint, types, then unit, integration and scenario tests.
# Extra arguments go to pytest (e.g. scripts/test.sh tests/unit -x).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck source=setup.sh
source "$root/scripts/setup.sh"
cd "$root"
echo "== ruff" >&2
ruff check companion groundstation sim_vehicle_stub swarmcore tests bench scripts
echo "== mypy" >&2
mypy
echo "== pytest" >&2
exec python -m pytest "$@"

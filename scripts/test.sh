#!/usr/bin/env bash
# The whole test suite: lint, types, then unit, integration and scenario tests.
# Extra arguments go to pytest (e.g. scripts/test.sh tests/unit -x).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck source=setup.sh
source "$root/scripts/setup.sh"
# The live map's browser test (tests/integration/web) drives Debian's chromium: installed here
# when missing, best effort and quietly; without apt (or without root) that test skips.
if [ ! -x /usr/bin/chromium ] || [ ! -x /usr/bin/chromedriver ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get > /dev/null 2>&1; then
    echo "setup: installing chromium and chromium-driver for the browser test" >&2
    { apt-get install -y -qq chromium chromium-driver > /dev/null 2>&1 \
      || { apt-get update -qq > /dev/null 2>&1 \
           && apt-get install -y -qq chromium chromium-driver > /dev/null 2>&1; }; } \
      || echo "setup: chromium not installed; the browser test will skip" >&2
  fi
fi
cd "$root"
echo "== ruff" >&2
ruff check companion groundstation sim_vehicle_stub swarmcore tests bench scripts
echo "== mypy" >&2
mypy
echo "== pytest" >&2
exec python -m pytest "$@"

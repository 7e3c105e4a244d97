#!/usr/bin/env bash
# Creates .venv (once) and installs the project with its dev extras (again whenever
# pyproject.toml changes). Sourced by the other scripts; safe to run on its own.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${SAR_VENV:-$root/.venv}"
python="${PYTHON:-python3}"

if [ ! -x "$venv/bin/python" ]; then
  echo "setup: creating virtual environment in $venv" >&2
  "$python" -m venv "$venv"
fi
stamp="$venv/.sar-installed"
want="$(sha256sum "$root/pyproject.toml" | cut -d' ' -f1)"
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  echo "setup: installing sar-swarm and its pinned dependencies (a minute or two)" >&2
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check --upgrade "pip>=24" >&2
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check -e "$root[dev]" >&2
  echo "$want" > "$stamp"
fi
export PATH="$venv/bin:$PATH"
export MAVLINK20=1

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

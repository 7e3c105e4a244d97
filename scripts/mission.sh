#!/usr/bin/env bash
# The main job: the simulated SAR mission of the paper on loopback, with its figures.
# Usage: scripts/mission.sh [RUN_DIR] [more groundstation simulate options]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck source=setup.sh
source "$root/scripts/setup.sh"
cd "$root"
out="${1:-run}"
shift || true
exec groundstation simulate --scenario paper --out "$out" --force "$@"

#!/usr/bin/env bash
# The main job: the simulated SAR mission on loopback, with its figures.
# Until the full mission exists (issue 6) this flies one stub vehicle through a short scripted
# flight over real MAVLink, and says so.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck source=setup.sh
source "$root/scripts/setup.sh"
cd "$root"
out="${1:-run}"
exec python scripts/scripted_flight.py --out "$out"

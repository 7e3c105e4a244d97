#!/usr/bin/env bash
# The main job: the simulated SAR mission of the paper on loopback, with its figures.
# Usage: scripts/mission.sh [RUN_DIR] [groundstation simulate options], in any order:
#   scripts/mission.sh --drones 6          # into run/
#   scripts/mission.sh run2 --drones 6     # into run2/
# RUN_DIR (default `run`, relative to the repository) is the first argument that is neither an
# option nor an option's value (or `--out DIR`). Every option but --force and -h/--help takes a value
# (`--drones 6` or `--drones=6`). A previous run (a directory `simulate` made and marked) is
# replaced; any other non-empty directory is refused by `simulate` and nothing is deleted.
# MISSION_DRY_RUN=1 prints the command instead of running it.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
out=""
args=()
while [ $# -gt 0 ]; do
  case "$1" in
    --out=*) out="${1#--out=}" ;;
    --out) out="${2:-}"; if [ $# -gt 1 ]; then shift; fi ;;
    --force | -h | --help | --*=*) args+=("$1") ;;
    --) shift; args+=("$@"); break ;;
    -*)
      args+=("$1")
      if [ $# -gt 1 ]; then args+=("$2"); shift; fi
      ;;
    *)
      if [ -z "$out" ]; then out="$1"; else args+=("$1"); fi
      ;;
  esac
  shift
done
out="${out:-run}"
cd "$root"
force=()
if [ -f "$out/.sar-swarm-run" ]; then  # groundstation.simulate.RUN_MARKER: a run we made
  force=(--force)
fi
command=(groundstation simulate --scenario paper --out "$out" "${force[@]}" "${args[@]}")
if [ -n "${MISSION_DRY_RUN:-}" ]; then
  printf '%q ' "${command[@]}"
  echo
  exit 0
fi
# shellcheck source=setup.sh
source "$root/scripts/setup.sh"
exec "${command[@]}"

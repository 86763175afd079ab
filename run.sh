#!/usr/bin/env bash
# The two commands of the README:
#   ./run.sh demo   set up .venv and run the simulated CRAFT cell demo (bag, .rrd, figures in runs/demo)
#   ./run.sh test   set up .venv and run the whole test suite
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
"$repo/scripts/setup_venv.sh"
source "$repo/scripts/ros_env.sh"
case "${1:-}" in
  demo) shift; exec "$repo/.venv/bin/cdpr" sim --scenario demo --out "$repo/runs/demo" "$@" ;;
  test) shift; cd "$repo"; exec "$repo/.venv/bin/python" -m pytest "$@" ;;
  *) echo "usage: ./run.sh demo|test [args...]" >&2; exit 2 ;;
esac

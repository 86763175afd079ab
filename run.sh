#!/usr/bin/env bash
# The two commands of the README:
#   ./run.sh demo   set up .venv and run the simulated CRAFT cell demo (bag, .rrd, figures in runs/demo)
#   ./run.sh test   set up .venv and run the whole test suite
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
"$repo/scripts/setup_venv.sh"
source "$repo/scripts/ros_env.sh"
# ./run.sh test ARGS: pytest ARGS. Without ARGS, the whole suite in two parts so that both cores
# work: (1) the paper experiments (lockstep cell runs, tests/test_paper_experiments.py) in the
# background, on a ROS domain of their own above the 1..100 the other tests draw from, beside
# every other test but (2) the ones that time the wall clock, kill nodes or compare two runs
# tick by tick, which then run alone. The background part's output is printed when it has
# ended; the exit status is 1 when a test of any part failed (130 on Ctrl-C).
PAPER_TESTS=(tests/test_paper_experiments.py)
ALONE_TESTS=(tests/test_faults.py tests/test_replay_loop.py tests/test_composed_cell.py)
run_test_suite() {
  local pytest=("$repo/.venv/bin/python" -m pytest)
  if (( $# )); then exec "${pytest[@]}" "$@"; fi
  local status=0 ignore=() file
  paper_log="$(mktemp)"
  trap 'rm -f "$paper_log"' EXIT
  for file in "${PAPER_TESTS[@]}" "${ALONE_TESTS[@]}"; do ignore+=(--ignore="$file"); done
  # own process group, so an interrupt can stop it with the cell it runs
  CDPR_KEEP_DOMAIN_ID=1 ROS_DOMAIN_ID=$((101 + $$ % 100)) \
    setsid "${pytest[@]}" -p no:cacheprovider "${PAPER_TESTS[@]}" >"$paper_log" 2>&1 &
  paper=$!
  trap 'kill -TERM -- "-$paper" 2>/dev/null; exit 130' INT TERM
  echo "== part 1/2: ${PAPER_TESTS[*]} in the background (output after the other tests)"
  "${pytest[@]}" "${ignore[@]}" || status=1
  wait "$paper" || status=1
  trap - INT TERM
  echo "== part 1/2: ${PAPER_TESTS[*]}"
  cat "$paper_log"
  echo "== part 2/2: ${ALONE_TESTS[*]}, alone"
  "${pytest[@]}" "${ALONE_TESTS[@]}" || status=1
  return "$status"
}

case "${1:-}" in
  demo) shift; exec "$repo/.venv/bin/cdpr" sim --scenario demo --out "$repo/runs/demo" "$@" ;;
  test) shift; cd "$repo"; run_test_suite "$@" ;;
  *) echo "usage: ./run.sh demo|test [args...]" >&2; exit 2 ;;
esac

#!/usr/bin/env bash
# The two commands of the README:
#   ./run.sh demo   set up .venv and run the simulated CRAFT cell demo (bag, .rrd, figures in runs/demo)
#   ./run.sh test   set up .venv and run the whole test suite
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
"$repo/scripts/setup_venv.sh"
source "$repo/scripts/ros_env.sh"
# ./run.sh test ARGS: pytest ARGS. Without ARGS, the whole suite in two parts so that both cores
# work. Part 1: the lockstep cell runs that only read what the cell wrote (BACKGROUND_TESTS) in
# the background, on a ROS domain of their own above the 1..100 the other tests draw from,
# beside every other test but ALONE_TESTS (they time the wall clock, kill nodes or compare two
# runs tick by tick). Part 2: ALONE_TESTS, alone. The background output is printed when it has
# ended; the exit status is 1 when a test of either part failed, 130 on Ctrl-C / SIGTERM.
BACKGROUND_TESTS=(tests/test_paper_experiments.py tests/test_sensor_faults.py tests/test_safety_chain.py)
ALONE_TESTS=(tests/test_faults.py tests/test_replay_loop.py tests/test_composed_cell.py)
run_test_suite() {
  local pytest=("$repo/.venv/bin/python" -m pytest)
  if (( $# )); then exec "${pytest[@]}" "$@"; fi
  local status=0 ignore=() file
  for file in "${BACKGROUND_TESTS[@]}" "${ALONE_TESTS[@]}"; do ignore+=(--ignore="$file"); done
  background_log="$(mktemp)"
  trap 'rm -f "$background_log"' EXIT
  # every pytest in a process group of its own; an interrupt is passed on to each, so each
  # stops its cell nodes as on Ctrl-C
  set -m
  part_pids=()
  trap 'kill -INT -- "${part_pids[@]/#/-}" 2>/dev/null; wait; exit 130' INT TERM
  echo "== part 1/2: ${BACKGROUND_TESTS[*]} in the background (output at its end), the rest"
  CDPR_KEEP_DOMAIN_ID=1 ROS_DOMAIN_ID=$((101 + $$ % 100)) \
    "${pytest[@]}" -p no:cacheprovider "${BACKGROUND_TESTS[@]}" >"$background_log" 2>&1 &
  part_pids=($!)
  "${pytest[@]}" "${ignore[@]}" &
  part_pids+=($!)
  wait "${part_pids[1]}" || status=1
  wait "${part_pids[0]}" || status=1
  echo "== part 1/2, background: ${BACKGROUND_TESTS[*]}"
  cat "$background_log"
  echo "== part 2/2: ${ALONE_TESTS[*]}, alone"
  "${pytest[@]}" "${ALONE_TESTS[@]}" &
  part_pids=($!)
  wait "${part_pids[0]}" || status=1
  return "$status"
}

case "${1:-}" in
  demo) shift; exec "$repo/.venv/bin/cdpr" sim --scenario demo --out "$repo/runs/demo" "$@" ;;
  test) shift; cd "$repo"; run_test_suite "$@" ;;
  *) echo "usage: ./run.sh demo|test [args...]" >&2; exit 2 ;;
esac

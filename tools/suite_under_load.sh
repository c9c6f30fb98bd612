#!/bin/bash
# The whole test suite N times in a row (default 2) with a busy-loop CPU hog pinned to one
# core (default core 1), as CI would run it (CI=true: a skip fails). Prints one line per run.
# Use: tools/suite_under_load.sh [RUNS] [CORE]   (from the repository root, after make venv)
set -u
runs=${1:-2}; core=${2:-1}
cd "$(dirname "$0")/.."
taskset -c "$core" python3 -c 'while True: pass' &
hog=$!
trap 'kill $hog 2>/dev/null' EXIT INT TERM
echo "hog pid $hog on core $core, tree $(git rev-parse --short HEAD), start $(date -u +%T)"
fail=0
for i in $(seq "$runs"); do
  s=$(date +%s)
  CI=true make test > "suite_under_load.$i.log" 2>&1
  rc=$?
  [ $rc -eq 0 ] || fail=1
  echo "run $i: rc $rc, $(( $(date +%s) - s )) s, $(tail -1 "suite_under_load.$i.log")"
done
exit $fail

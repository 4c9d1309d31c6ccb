#!/usr/bin/env bash
# Evaluates every run of a sweep folder on hardware targets (the revolutions protocol, stored
# in RUN/targets/), two at a time, skipping the ones already complete; the table scripts
# call it after their sweep. Interrupt it and run it again: finished evaluations are kept.
#
#   bash leaderboards/evaluate-targets.sh RUNS TARGET [TARGET ...]
set -euo pipefail
if [ $# -lt 2 ] || [ ! -d "$1" ]; then
  echo "usage: bash leaderboards/evaluate-targets.sh RUNS TARGET [TARGET ...] (RUNS: a sweep's folder)" >&2
  exit 2
fi
RUNS=$(cd "$1" && pwd)  # before the cd below, so RUNS may be relative to the caller's folder
shift
cd "$(dirname "$0")/.."
BIN=.venv/bin/rxr-bench
for run in "$RUNS"/*/; do
  [ -f "$run/config.json" ] || continue  # the sweep's logs/ folder is not a run
  for target in "$@"; do
    if ! grep -qs '"complete": true' "$run/targets/$target-revolutions.json"; then
      printf '%s\0%s\0' "$run" "$target"
    fi
  done
done | xargs -0 -r -n 2 -P 2 sh -c '"$0" evaluate "$1" --target "$2" > /dev/null' "$BIN"

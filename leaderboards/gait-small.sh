#!/usr/bin/env bash
# Makes the gait-small table (not shipped yet: its sweep is under way): gait on cube and U,
# methods rxr_ipt, rxr, sgs, fi and the references hold and random, seeds 0-2, budget small,
# MuJoCo, as one sweep (two runs at a time, one simulator thread each) on a 2-core machine,
# then every run on the sim and sim2real hardware targets; about five hours. Interrupt it
# at any time and run it again: complete runs are kept, interrupted ones resume from their
# last checkpoint. RUNS may name another folder (e.g. one outside the work tree).
#
#   python3 dev.py test >/dev/null || true   # or `python3 dev.py run`: sets up .venv
#   bash leaderboards/gait-small.sh
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=.venv/bin/rxr-bench
RUNS=${RUNS:-leaderboards/runs/gait-small-sweep}
METHODS=rxr_ipt,rxr,sgs,fi,hold,random

"$BIN" sweep --methods "$METHODS" --tasks gait --objects cube,U --seeds 0-2 \
  --budget small --workers 2 --threads 1 --out "$RUNS" --no-progress

for run in "$RUNS"/*/; do
  for target in sim sim2real; do
    if ! grep -qs '"complete": true' "$run/targets/$target-revolutions.json"; then
      printf '%s\0%s\0' "$run" "$target"
    fi
  done
done | xargs -0 -n 2 -P 2 sh -c '"$0" evaluate "$1" --target "$2" > /dev/null' "$BIN"

"$BIN" leaderboard "$RUNS" --methods "$METHODS" --out leaderboards/gait-small.md
"$BIN" leaderboard "$RUNS" --methods "$METHODS" --format json --out leaderboards/gait-small.json

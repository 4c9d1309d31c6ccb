#!/usr/bin/env bash
# Reproduces leaderboards/gait-mini.md and gait-mini.json: gait on cube and U, methods rxr_ipt,
# rxr, sgs and fi, seeds 0-2, budget mini, MuJoCo. Two workers (one per object, one simulator
# thread each) on a 2-core machine; about an hour. Interrupt it at any time and run it again:
# complete runs are kept, interrupted ones resume from their last checkpoint.
#
#   python3 dev.py test >/dev/null || true   # or `python3 dev.py run`: sets up .venv
#   bash leaderboards/gait-mini.sh
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=.venv/bin/rxr-bench
RUNS=leaderboards/runs/gait-mini

worker() {
  local object=$1 seed method dir
  for seed in 0 1 2; do
    for method in rxr_ipt rxr sgs fi; do
      dir=$RUNS/$method-gait-$object-s$seed
      if [ -f "$dir/status.json" ] && grep -q '"complete"' "$dir/status.json"; then
        continue
      elif [ -f "$dir/config.json" ]; then
        "$BIN" run --resume "$dir" --threads 1 --no-progress
      else
        "$BIN" run --method "$method" --task gait --object "$object" --budget mini \
          --seed "$seed" --out "$dir" --threads 1 --no-progress
      fi
    done
  done
}

worker cube &
worker U &
wait

"$BIN" leaderboard "$RUNS" --methods rxr_ipt,rxr,sgs,fi --out leaderboards/gait-mini.md
"$BIN" leaderboard "$RUNS" --methods rxr_ipt,rxr,sgs,fi --format json \
  --out leaderboards/gait-mini.json

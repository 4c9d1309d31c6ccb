#!/usr/bin/env bash
# Reproduces leaderboards/gait-mini.md and gait-mini.json: gait on cube and U, methods rxr_ipt,
# rxr, sgs and fi, seeds 0-2, budget mini, MuJoCo, as one sweep (two runs at a time, one
# simulator thread each) on a 2-core machine; about an hour. Interrupt it at any time and run
# it again: complete runs are kept, interrupted ones resume from their last checkpoint.
#
#   python3 dev.py test >/dev/null || true   # or `python3 dev.py run`: sets up .venv
#   bash leaderboards/gait-mini.sh
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=.venv/bin/rxr-bench
RUNS=leaderboards/runs/gait-mini-sweep

"$BIN" sweep --methods rxr_ipt,rxr,sgs,fi --tasks gait --objects cube,U --seeds 0-2 \
  --budget mini --workers 2 --threads 1 --out "$RUNS"

"$BIN" leaderboard "$RUNS" --methods rxr_ipt,rxr,sgs,fi --out leaderboards/gait-mini.md
"$BIN" leaderboard "$RUNS" --methods rxr_ipt,rxr,sgs,fi --format json \
  --out leaderboards/gait-mini.json

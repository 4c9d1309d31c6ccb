#!/usr/bin/env bash
# Reproduces leaderboards/gait-mini.md and gait-mini.json: gait on cube and U, methods rxr_ipt,
# rxr, sgs and fi, seeds 0-2, budget mini, MuJoCo, as one sweep (two runs at a time, one
# simulator thread each) on a 2-core machine, then every run on the sim and sim2real hardware
# targets; about an hour and a quarter. Interrupt it at any time and run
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

# Every run on the hardware targets sim (no limits) and sim2real (the paper's limits).
bash leaderboards/evaluate-targets.sh "$RUNS" sim sim2real

"$BIN" leaderboard "$RUNS" --methods rxr_ipt,rxr,sgs,fi --out leaderboards/gait-mini.md
"$BIN" leaderboard "$RUNS" --methods rxr_ipt,rxr,sgs,fi --format json \
  --out leaderboards/gait-mini.json

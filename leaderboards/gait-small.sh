#!/usr/bin/env bash
# Reproduces leaderboards/gait-small.md and gait-small.json: gait on cube and U, methods
# rxr_ipt, rxr, sgs, fi and the references hold and random, seeds 0-2, budget small (the main
# job's), MuJoCo, as one sweep (two runs at a time, one simulator thread each) on a 2-core
# machine, then every run on the sim and sim2real hardware targets: three to four hours (the
# 24 training runs took 8-13 min each when not interrupted, two at a time, plus the trees;
# the 72 target evaluations 9 min; on the faster 2-core machine of December 24, 2 h 13 min in
# all). Interrupt it
# at any time and run it again: complete runs are kept, interrupted ones resume from their
# last checkpoint. RUNS may name another folder (e.g. one outside the work tree).
#
#   python3 dev.py test >/dev/null || true   # or `python3 dev.py run`: sets up .venv
#   bash leaderboards/gait-small.sh
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=.venv/bin/rxr-bench
RUNS=${RUNS:-leaderboards/runs/gait-small-sweep}

"$BIN" sweep --methods rxr_ipt,rxr,sgs,fi,hold,random --tasks gait --objects cube,U --seeds 0-2 \
  --budget small --workers 2 --threads 1 --out "$RUNS" --no-progress

bash leaderboards/evaluate-targets.sh "$RUNS" sim sim2real
"$BIN" rescore "$RUNS"  # results of an older protocol version the current one can rescore

"$BIN" leaderboard "$RUNS" --methods rxr_ipt,rxr,sgs,fi,hold,random --out leaderboards/gait-small.md
"$BIN" leaderboard "$RUNS" --methods rxr_ipt,rxr,sgs,fi,hold,random --format json \
  --out leaderboards/gait-small.json

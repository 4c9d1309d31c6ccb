"""Copies of a run's checkpoint taken while it trains, scored on a validation set and the
evaluation set: the learning curve on states the run never trained on.

    python docs/measurements/checkpoints.py watch RUN       # beside the run: a copy every 30 s
    python docs/measurements/checkpoints.py score RUN.snaps # afterwards

``score`` uses one 1,000-node tree for each set (seeds 2000003 and 1000003: evaluation set
v2), as docs/learning.md's figures of December 18 did.
"""

from __future__ import annotations

import shutil
import sys
import time
from dataclasses import replace
from pathlib import Path

from common import checkpoint_policy, hold, parts, summary


def watch(run: Path) -> None:
    snaps = run.with_name(run.name + ".snaps")
    while not (run / "evaluation.json").exists():
        time.sleep(30)
        if (run / "checkpoint.pt").exists() and (run / "curve.csv").exists():
            copy = snaps / f"it{len((run / 'curve.csv').read_text().splitlines()) - 1:03d}"
            if not copy.exists():
                copy.mkdir(parents=True)
                shutil.copy(run / "config.json", copy)
                shutil.copy(run / "checkpoint.pt", copy)


def score(snaps: Path) -> None:
    from rxr_bench.budgets import get_budget
    from rxr_bench.evaluation.evalset import (
        EVAL_SET_SEED,
        EVAL_TREE_SEED,
        VALIDATION_SET_SEED,
        VALIDATION_TREE_SEED,
        build_state_set,
    )
    from rxr_bench.training.validation import Validator

    task, sim = parts()
    budget = replace(get_budget("small"), eval_tree_nodes=1000, eval_tree_count=1)
    validation = Validator(
        task,
        sim,
        build_state_set(sim, task, "cube", budget, VALIDATION_TREE_SEED, VALIDATION_SET_SEED, 32),
    )
    evaluation = Validator(
        task, sim, build_state_set(sim, task, "cube", budget, EVAL_TREE_SEED, EVAL_SET_SEED, 32)
    )
    print(
        f"hold: validation {summary(validation(hold, 0))}  "
        f"evaluation {summary(evaluation(hold, 0))}",
        flush=True,
    )
    for copy in sorted(snaps.glob("it*")):
        policy, steps = checkpoint_policy(copy, task, sim)
        print(
            f"step {steps:7d}: validation {summary(validation(policy, steps))}  "
            f"evaluation {summary(evaluation(policy, steps))}",
            flush=True,
        )


if __name__ == "__main__":
    {"watch": watch, "score": score}[sys.argv[1]](Path(sys.argv[2]))

"""Runs' last weights (and ``hold``) on 64 of the small budget's rxr_tree training resets.

python docs/measurements/own_resets.py RUN...
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from common import checkpoint_policy, hold, parts, summary, training_source

from rxr_bench.evaluation.evalset import EvalSet
from rxr_bench.training.validation import Validator

task, sim = parts()
states = training_source(sim).states()
pick = np.sort(np.random.default_rng(5).choice(len(states), 64, replace=False))
goals = np.tile([1.0, 0.0, 0.0, 0.0], (64, 1))
score = Validator(task, sim, EvalSet("gait", "cube", "mujoco", states[pick], goals, "", 0))
print(f"hold: {summary(score(hold, 0))}", flush=True)
for run in sys.argv[1:]:
    policy, steps = checkpoint_policy(Path(run), task, sim)
    print(f"{run} (step {steps}): {summary(score(policy, steps))}", flush=True)

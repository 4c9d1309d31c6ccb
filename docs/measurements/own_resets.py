"""Runs' last weights (and ``hold``) on 64 of the small budget's rxr_tree training resets.

python docs/measurements/own_resets.py RUN...
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from common import checkpoint_policy, hold, parts, summary

from rxr_bench.budgets import get_budget, reset_source_sizes
from rxr_bench.evalset import EvalSet
from rxr_bench.plugins import get_registry
from rxr_bench.validation import Validator

task, sim = parts()
spec = get_registry().get("reset_source", "rxr_tree")
sizes = reset_source_sizes(get_budget("small"))
options = {k: v for k, v in sizes.items() if k in spec.defaults()}
states = spec.load_factory()(sim, "gait", seed=0, **options).states()
pick = np.sort(np.random.default_rng(5).choice(len(states), 64, replace=False))
goals = np.tile([1.0, 0.0, 0.0, 0.0], (64, 1))
score = Validator(task, sim, EvalSet("gait", "cube", "mujoco", states[pick], goals, "", 0))
print(f"hold: {summary(score(hold, 0))}", flush=True)
for run in sys.argv[1:]:
    policy, steps = checkpoint_policy(Path(run), task, sim)
    print(f"{run} (step {steps}): {summary(score(policy, steps))}", flush=True)

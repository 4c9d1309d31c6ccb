"""The same policies on evaluation sets built the version-2 way (one tree) from other seeds.

    python docs/measurements/set_variance.py 1000003,2000003,1000004,1000005,1000006 RUN...

prints return / drop rate / rotation per episode of ``hold`` and of each run's last weights
on 32 states of a 1,000-node tree of each seed (drawn with the evaluation set's seed).
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

from common import checkpoint_policy, hold, parts, summary

from rxr_bench.budgets import get_budget
from rxr_bench.evaluation.evalset import EVAL_SET_SEED, build_state_set
from rxr_bench.training.validation import Validator

task, sim = parts()
budget = replace(get_budget("small"), eval_tree_nodes=1000, eval_tree_count=1)
policies = {"hold": hold}
for run in sys.argv[2:]:
    policies[Path(run).name] = checkpoint_policy(Path(run), task, sim)[0]
for seed in (int(s) for s in sys.argv[1].split(",")):
    states = build_state_set(sim, task, "cube", budget, seed, EVAL_SET_SEED, 32)
    score = Validator(task, sim, states)
    rows = "  ".join(f"{name} {summary(score(p, 0))}" for name, p in policies.items())
    print(f"tree seed {seed}: {rows}", flush=True)

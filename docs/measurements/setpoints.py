"""Where runs' deterministic policies drive the setpoints from the cube's evaluation states.

For each run directory (its last weights), from the 32 evaluation states (small budget),
over 200 steps: the steps at which episodes dropped, and after 1, 5, 10, 30 and 100 steps
the mean distance of the setpoints from their start (rad per joint), the share of setpoints
at a joint limit, the mean action magnitude and the share of episodes still holding.

python docs/measurements/setpoints.py RUN...
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from common import checkpoint_policy, parts

from rxr_bench.budgets import get_budget
from rxr_bench.envs import EpisodeBatch
from rxr_bench.evaluation.evalset import build_eval_set

SNAPSHOTS = (1, 5, 10, 30, 100)
task, sim = parts()
states = build_eval_set(sim, task, "cube", get_budget("small")).states
low, high = sim.hand.joint_ranges[:, 0], sim.hand.joint_ranges[:, 1]
for run in sys.argv[1:]:
    policy, steps = checkpoint_policy(Path(run), task, sim)
    n = len(states)
    batch = EpisodeBatch(task, sim, n, "down", None)
    batch.reset(np.arange(n), np.random.default_rng(0), states=states)
    start = batch.readout.target.copy()
    holding, dropped_at = np.ones(n, bool), []
    print(f"{run} (step {steps})")
    for step in range(1, 201):
        actions = np.clip(policy(batch.observe()), -1.0, 1.0)
        _, info = batch.step(actions)
        dropped_at += [step] * int((holding & info["dropped"]).sum())
        holding &= ~info["dropped"]
        if step in SNAPSHOTS:
            target = batch.readout.target
            at_limit = ((target <= low + 1e-3) | (target >= high - 1e-3)).mean()
            print(f"  step {step:3d}: |setpoint - start| {np.abs(target - start).mean():.3f} "
                  f"rad, at a limit {at_limit:.2f}, mean |action| {np.abs(actions).mean():.2f}, "
                  f"holding {holding.mean():.2f}")  # fmt: skip
    print(f"  drops at steps {dropped_at}")

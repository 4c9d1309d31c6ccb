"""How far the evaluation states' absolute setpoints lie from what a run's actor learned to
expect: for each run (trained with ``--task-option setpoints=true``), the evaluation states'
step-0 observations are scaled by the actor's input normalisation (the checkpoint's
``norm.mean`` and ``norm.var``), and for each state the largest |z| among its 15 setpoint
inputs is taken. Printed per run: its mean over the pinches (held by the fingertips alone,
fewer than three of them at some step; ``eval_by_grasp.py``) and over the other states, and
the share of each group with a setpoint input beyond the normalisation's clip (the run's
``obs_clip``, 5 by default).

python docs/measurements/setpoint_inputs.py RUN...
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch
from common import absolute_setpoints, held_grasps, parts, pinches

from rxr_bench.budgets import get_budget
from rxr_bench.envs import EpisodeBatch, load_task
from rxr_bench.evaluation.evalset import build_eval_set

_, sim = parts("cube")
task = load_task("gait", {"setpoints": True})
states = build_eval_set(sim, task, "cube", get_budget("small")).states
three_tips, tips_only, _ = held_grasps(task, sim, states)
pinch = pinches(three_tips, tips_only)
batch = EpisodeBatch(task, sim, len(states), "down")
batch.reset(np.arange(len(states)), np.random.default_rng(0), states=states)
observation = batch.observe()

print(f"cube: {pinch.sum()} pinches of {len(states)} evaluation states")
print("run | largest setpoint |z|: pinches / others | beyond the clip: pinches / others")
for run in sys.argv[1:]:
    checkpoint = Path(run) / "checkpoint.pt"
    if not checkpoint.is_file():
        sys.exit(f"{run}: no checkpoint.pt (not a run directory)")
    stored = torch.load(checkpoint, weights_only=True)
    actor, clip = stored["net"]["actor"], stored["config"]["obs_clip"]
    mean, var = actor["norm.mean"].numpy(), actor["norm.var"].numpy()
    if mean.shape[-1] != observation.shape[-1]:
        sys.exit(f"{run}: its actor takes {mean.shape[-1]} inputs, not {observation.shape[-1]}"
                 " (trained without --task-option setpoints=true?)")  # fmt: skip
    z = np.abs((observation - mean) / np.sqrt(var + 1e-8))[:, absolute_setpoints(task)].max(axis=1)
    print(
        f"{Path(run).name} | {z[pinch].mean():.1f} / {z[~pinch].mean():.1f} | "
        f"{(z[pinch] > clip).mean():.2f} / {(z[~pinch] > clip).mean():.2f}"
    )

"""Where the fingers sit in each set of start states: every joint's setpoint as a fraction of
its range (0 the lower limit, 1 the upper), averaged over the five fingers' roll, first and
second flexion joints (mean +- standard deviation over states and fingers), each finger's
roll away from the initial grasp's (rad; mean absolute and signed), the share of setpoints
within 5 % of a limit and the object's mean yaw from the initial grasp's (wrapped to +-pi);
for the initial grasp, sgs's pool (64 grasps, seed 0) at closing-roll noises 0.2 (sgs v2's),
0.4 and 0.6 rad, the main job's training resets (rxr_tree, small budget, seed 0) and the
evaluation set (small budget).

python docs/measurements/finger_configurations.py [OBJECT]   (default: cube)
"""

from __future__ import annotations

import sys

import numpy as np
from common import parts, training_source

from rxr_bench.budgets import get_budget
from rxr_bench.evaluation.evalset import build_eval_set
from rxr_bench.plugins import get_registry


def describe(name: str, states: np.ndarray) -> None:
    ranges = sim.hand.joint_ranges
    targets = sim.controller_targets(states)
    frac = (targets - ranges[:, 0]) / (ranges[:, 1] - ranges[:, 0])
    per_joint = frac.reshape(len(targets), 5, 3)
    initial = sim.controller_targets(sim.initial_state()[None])
    roll_offset = np.abs(targets - initial)[:, 0::3].mean()
    signed = (targets - initial)[:, 0::3].mean()
    quats = sim.object_pose(states)[1]
    start = sim.object_pose(sim.initial_state()[None])[1]
    yaw = 2 * np.arctan2(quats[:, 3], quats[:, 0]) - 2 * np.arctan2(start[:, 3], start[:, 0])
    yaw = (yaw + np.pi) % (2 * np.pi) - np.pi
    joints = " ".join(
        f"{label} {per_joint[..., j].mean():.2f}+-{per_joint[..., j].std():.2f}"
        for j, label in enumerate(("roll", "flex1", "flex2"))
    )
    near = ((frac < 0.05) | (frac > 0.95)).mean()
    print(
        f"{name:22s} {len(targets):5d} states  {joints}  |roll - initial| {roll_offset:.3f} "
        f"rad (signed {signed:+.3f})  near a limit {near:.2f}  object yaw {yaw.mean():+.2f} rad",
        flush=True,
    )


obj = sys.argv[1] if len(sys.argv) > 1 else "cube"
task, sim = parts(obj)
describe("initial grasp", sim.initial_state()[None])
sgs = get_registry().get("reset_source", "sgs").load_factory()
for noise in (0.2, 0.4, 0.6):
    describe(f"sgs, roll noise {noise}", sgs(sim, "gait", seed=0, pool=64, roll_noise=noise).pool)
describe("training resets", training_source(sim).states())
describe("evaluation set", build_eval_set(sim, task, obj, get_budget("small")).states)

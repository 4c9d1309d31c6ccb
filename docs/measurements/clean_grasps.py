"""How clean the start states' grasps are: each state held under constant setpoints for a
whole 20-s episode (``hold``), the share of states that keep at least three fingertips on the
object at every step, the share with no other contact (palm, links) at any step, the share
with both ("clean": the alive bonus paid at every step and no contact penalty), the share
held by the fingertips alone with fewer than three of them at some step (pinches: the group
of evaluation states the gaiting policies drop most, ``eval_by_grasp.py``), and the mean
count of non-fingertip contacts per step, for an object's evaluation set (small budget) and
the main job's training resets (rxr_tree, small budget, seed 0).

python docs/measurements/clean_grasps.py [OBJECT]   (default: cube)
"""

from __future__ import annotations

import sys

import numpy as np
from common import held_grasps, parts, pinches, training_source

from rxr_bench.budgets import get_budget
from rxr_bench.evaluation.evalset import build_eval_set


def held_grasps_line(task, sim, states: np.ndarray) -> str:
    n = len(states)
    three_tips, tips_only, contacts = held_grasps(task, sim, states)
    clean = three_tips & tips_only
    pinch = pinches(three_tips, tips_only)
    return (
        f"{n:5d} states  >= 3 fingertips throughout {three_tips.mean():.2f}  no other contact "
        f"{tips_only.mean():.2f}  clean {clean.mean():.2f} ({clean.sum()})  "
        f"pinch {pinch.mean():.2f} ({pinch.sum()})  non-tip contacts "
        f"per step {contacts.mean() / task.episode_steps:.2f}"
    )


obj = sys.argv[1] if len(sys.argv) > 1 else "cube"
task, sim = parts(obj)
evaluation = build_eval_set(sim, task, obj, get_budget("small")).states
print(f"evaluation set   {held_grasps_line(task, sim, evaluation)}", flush=True)
print(f"training resets  {held_grasps_line(task, sim, training_source(sim).states())}", flush=True)

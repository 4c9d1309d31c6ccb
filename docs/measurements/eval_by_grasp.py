"""A run's evaluation split by the start state's grasp: each evaluation state (small budget)
is held under constant setpoints for a whole episode and sorted by two questions
(:func:`common.held_grasps`): did at least three fingertips touch the object at every step,
and did nothing else (palm, links) touch it at any step. A state with both is clean. Each
run's stored per-episode results (``evaluation.json``, nothing is rerun) are then averaged
over the clean states and the others (return, share dropped, rotation per episode), and
over the four groups the two questions make.

python docs/measurements/eval_by_grasp.py OBJECT RUN...
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from common import held_grasps, parts, pinches, stored_episodes

from rxr_bench.budgets import get_budget
from rxr_bench.evaluation.evalset import build_eval_set


def describe(mine: dict[str, np.ndarray], rows: np.ndarray, steps: int) -> str:
    if not rows.any():
        return "none"
    dropped = mine["held_steps"][rows] < steps
    return (
        f"{mine['returns'][rows].mean():+7.2f} / drop {dropped.mean():.2f} / "
        f"{mine['rotation_z'][rows].mean():+.2f} rad"
    )


obj, runs = sys.argv[1], sys.argv[2:]
task, sim = parts(obj)
three_tips, tips_only, _ = held_grasps(
    task, sim, build_eval_set(sim, task, obj, get_budget("small")).states
)
clean = three_tips & tips_only
groups = {
    "3+ tips, tips only (clean)": clean,
    "3+ tips, other contacts": three_tips & ~tips_only,
    "fewer than 3 tips, tips only": pinches(three_tips, tips_only),
    "fewer than 3 tips, other contacts": ~three_tips & ~tips_only,
}
episodes = {run: stored_episodes(run) for run in runs}
for run, mine in episodes.items():
    if len(mine["returns"]) != len(clean):
        sys.exit(f"{run}: {len(mine['returns'])} episodes, the evaluation set has {len(clean)}")

print(f"{obj}: {clean.sum()} clean evaluation states of {len(clean)}")
print("run | clean states: return / drop / rotation | other states: return / drop / rotation")
for run, mine in episodes.items():
    print(
        f"{Path(run).name} | {describe(mine, clean, task.episode_steps)} | "
        f"{describe(mine, ~clean, task.episode_steps)}"
    )
print()
print("run | " + " | ".join(f"{name} ({rows.sum()})" for name, rows in groups.items()))
for run, mine in episodes.items():
    cells = (describe(mine, rows, task.episode_steps) for rows in groups.values())
    print(f"{Path(run).name} | " + " | ".join(cells))

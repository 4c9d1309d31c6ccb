"""How much setpoint motion the start states survive: scripted perturbations of holding still.

From the 32 states of the cube's evaluation set (small budget) and 32 of the main job's
rxr_tree training resets (seed 0), 100 control steps (10 s) of one scripted motion each, and
the share of episodes that drop the object and their mean return. The motions, as actions
(a unit action moves a setpoint ACTION_SCALE = 0.15 rad):

- ``hold``: zero actions (the reference: no episode drops);
- ``walk S``: Gaussian actions of std S every step, the training's exploration noise at
  ``init_std`` S about a zero mean (setpoints random-walk: actions are setpoint changes);
- ``drift S``: one random direction per episode (largest joint at S), every step;
- ``close S`` / ``open S``: every joint S towards closing / opening, every step;
- ``jitter R``: setpoints redrawn every step R rad (std) about the start setpoints, i.e.
  noise that does not accumulate (what absolute setpoint actions would explore with).

python docs/measurements/fragility.py [--kp K]

``--kp K`` scores the same states (grown, checked and drawn with the hand's own gain) on a
hand whose position gain is ``K`` N·m/rad instead of ``HAND.kp``: whether a stiffer hand
would hold these grasps under the same motions. A diagnostic only: another gain is another
hand (version), and its trees would be other trees.
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np
from common import parts, training_source

from rxr_bench.budgets import get_budget
from rxr_bench.envs import EpisodeBatch
from rxr_bench.evaluation.evalset import build_eval_set
from rxr_bench.hand import HAND
from rxr_bench.task import ACTION_SCALE

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--kp", type=float, default=HAND.kp, help="the scoring hand's position gain")
args = parser.parse_args()
STEPS = 100
task, sim = parts()
budget = get_budget("small")
evaluation = build_eval_set(sim, task, "cube", budget).states
resets = training_source(sim).states()
training = resets[np.sort(np.random.default_rng(1).choice(len(resets), 32, replace=False))]
if args.kp != HAND.kp:  # the same states, scored on another hand
    _, sim = parts(hand=replace(HAND, kp=args.kp))


def score(states: np.ndarray, motion: str, size: float) -> tuple[float, float]:
    rng = np.random.default_rng(0)
    n = len(states)
    batch = EpisodeBatch(task, sim, n, "down", None)
    batch.reset(np.arange(n), rng, states=states)
    start = batch.readout.target.copy()
    direction = rng.normal(size=(n, 15))
    direction /= np.abs(direction).max(axis=1, keepdims=True)
    alive, returns = np.ones(n, bool), np.zeros(n)
    for _ in range(STEPS):
        if motion == "hold":
            actions = np.zeros((n, 15))
        elif motion == "walk":
            actions = rng.normal(size=(n, 15)) * size
        elif motion == "drift":
            actions = direction * size
        elif motion in ("close", "open"):
            actions = np.full((n, 15), size if motion == "close" else -size)
        else:  # jitter: a new setpoint about the start's, one step away at most
            wanted = start + rng.normal(size=(n, 15)) * size
            actions = (wanted - batch.readout.target) / ACTION_SCALE
        reward, info = batch.step(np.clip(actions, -1.0, 1.0))
        returns += reward * alive
        alive &= ~info["dropped"]
    return 1.0 - alive.mean(), returns.mean()


print(f"hand kp {sim.hand.kp:g} N·m/rad")
print("motion         evaluation set (drop / return)   training resets (drop / return)")
for motion, size in [("hold", 0.0), ("walk", 0.05), ("walk", 0.2), ("walk", 0.5), ("drift", 0.05),
                     ("drift", 0.2), ("close", 0.05), ("open", 0.05), ("jitter", 0.0375),
                     ("jitter", 0.075)]:  # fmt: skip
    e, t = score(evaluation, motion, size), score(training, motion, size)
    print(f"{motion:6s} {size:6.4f}  {e[0]:.2f} / {e[1]:6.1f}  {t[0]:.2f} / {t[1]:6.1f}")

"""How a run's deterministic policy turns the cube from the start grasp: the revolutions
protocol's trials (placed grasps 0, 1, ...; 60 s each), printed per 10-s window while the
trial lasts: the rotation gained (as the protocol's ``rotation_z``), the share of steps with
at least three fingertips on the cube (the gait reward's grasp), the mean fingertips
touching, each finger's share of steps in contact, how many fingertip contacts were made or
broken (re-grasps move these), the mean setpoint offset from the start (rad per joint) and
the mean reward per step. ``hold`` instead of a run directory scores zero actions.

python docs/measurements/grasp_trials.py RUN|hold [TRIALS]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from common import checkpoint_policy, hold, parts

from rxr_bench.envs import EpisodeBatch

WINDOW = 100
"""Control steps per printed window (10 s)."""
STEPS = 600

task, sim = parts()
run, trials = sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 10
policy = hold if run == "hold" else checkpoint_policy(Path(run), task, sim)[0]
batch = EpisodeBatch(task, sim, trials, "down", None)
batch.reset(np.arange(trials), np.random.default_rng(0), states=np.stack(
    [sim.placed_grasp(i) for i in range(trials)]
))  # fmt: skip
start = batch.readout.target.copy()
holding = np.ones(trials, bool)
contacts = batch.readout.tip_contact.copy()
steps: list[dict[str, np.ndarray]] = []
for _ in range(STEPS):
    reward, info = batch.step(np.clip(policy(batch.observe()), -1.0, 1.0))
    now = batch.readout.tip_contact.copy()
    steps.append({
        "holding": holding.copy(), "rotation": info["rotation_z"].copy(), "reward": reward,
        "tips": info["tips_in_contact"].copy(), "contacts": now,
        "changes": (now != contacts).sum(axis=-1),
        "offset": np.abs(batch.readout.target - start).mean(axis=-1),
    })  # fmt: skip
    contacts = now
    holding &= ~info["dropped"]
    if not holding.any():
        break
for trial in range(trials):
    print(f"trial {trial}:")
    before = 0.0
    for first in range(0, len(steps), WINDOW):
        window = [s for s in steps[first : first + WINDOW] if s["holding"][trial]]
        if not window:
            break
        rotation = window[-1]["rotation"][trial]
        tips = np.array([s["tips"][trial] for s in window])
        fingers = np.mean([s["contacts"][trial] for s in window], axis=0)
        print(
            f"  {first // 10:3d} s, {len(window) / 10:4.1f} s held: rotation "
            f"{rotation - before:+6.2f} rad (total {rotation:+6.2f}), >= 3 tips "
            f"{np.mean(tips >= 3):.2f}, tips {tips.mean():.2f}, fingers {np.round(fingers, 2)}, "
            f"contact changes {sum(int(s['changes'][trial]) for s in window):3d}, offset "
            f"{window[-1]['offset'][trial]:.2f} rad, reward/step "
            f"{np.mean([s['reward'][trial] for s in window]):+.3f}"
        )
        before = rotation

"""Where a policy's gait return comes from: the reward's terms, step by step, for runs' last
weights (and ``hold``), deterministically, over one 20-s episode from the fixed initial grasp
(``fi``'s one start state) and from the 32 states of evaluation set v3.

python docs/measurements/reward_terms.py RUN...

Per policy and start set: the return; rotation (rad, before any drop); drop rate; the share
of steps with the alive bonus (>= 3 fingertips touching); the mean reward per step, the mean
count of non-fingertip contacts and the share of steps with the object more than 1 cm from
where it started (the drift penalty's free zone), each over steps 40-199 of the episodes
still running (what a policy does once its first 4 s are over).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from common import Policy, checkpoint_policy, hold, parts

from rxr_bench.budgets import get_budget
from rxr_bench.envs import EpisodeBatch
from rxr_bench.evaluation.evalset import build_eval_set
from rxr_bench.plugins import get_registry

LATE = 40
"""Steps after which a policy's behaviour counts as settled (4 s)."""


def terms(policy: Policy, task, sim, states: np.ndarray) -> str:
    n = len(states)
    batch = EpisodeBatch(task, sim, n, "down")
    batch.reset(np.arange(n), np.random.default_rng(0), states=states)
    running = np.ones(n, dtype=bool)
    returns, rotation = np.zeros(n), np.zeros(n)
    dropped = np.zeros(n, dtype=bool)
    alive, late_reward, late_contacts, late_drift, late_count = 0, 0.0, 0.0, 0, 0
    for step in range(task.episode_steps):
        reward, info = batch.step(np.asarray(policy(batch.observe()), dtype=float))
        returns[running] += reward[running]
        dropped |= running & info["dropped"]
        keep = running & ~info["dropped"]
        rotation[keep] = info["rotation_z"][keep]
        alive += int((keep & (info["tips_in_contact"] >= 3)).sum())
        if step >= LATE:
            drift = np.linalg.norm(batch.readout.object_pos - batch.episodes.initial_pos, axis=-1)
            late_reward += float(reward[keep].sum())
            late_contacts += float(info["non_tip_contacts"][keep].sum())
            late_drift += int((drift[keep] > 0.01).sum())
            late_count += int(keep.sum())
        running = keep
    late = max(late_count, 1)
    return (
        f"return {returns.mean():7.2f}  rotation {rotation.mean():5.2f}  drop {dropped.mean():.2f}"
        f"  alive {alive / (n * task.episode_steps):.2f}  | after 4 s: reward/step"
        f" {late_reward / late:6.3f}  non-tip contacts {late_contacts / late:5.1f}"
        f"  drift > 1 cm {late_drift / late:.2f}"
    )


task, sim = parts()
grasp = get_registry().get("reset_source", "fi").load_factory()(sim, "gait", seed=0).states()[:1]
evaluation = build_eval_set(sim, task, "cube", get_budget("small")).states
policies: list[tuple[str, Policy]] = [("hold", hold)]
for run in sys.argv[1:]:
    policies.append((Path(run).name, checkpoint_policy(Path(run), task, sim)[0]))
for name, policy in policies:
    print(name, flush=True)
    print(f"  initial grasp   {terms(policy, task, sim, grasp)}", flush=True)
    print(f"  evaluation set  {terms(policy, task, sim, evaluation)}", flush=True)

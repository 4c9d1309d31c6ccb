"""How well behaviour cloning predicts IPT's labels: for each window W, the demonstrations of
the main job's tree (budget ``small``, gait, cube, MuJoCo; from the shared tree cache or grown
once) with each path state observed from itself and its W - 1 nearest ancestors as an
episode's start (``ipt`` option ``window``), cloned as ipt v4 cloned them (the run's actor,
its normalisation from one batch of rollouts on the ``rxr_tree`` resets, ``bc_epochs``
epochs, the epoch of the lowest held-out MSE kept; ipt v5 keeps the epoch whose policy
returns the most in closed loop instead: ``ipt_closed_loop.py``). Prints the pairs, the labels'
variance and the held-out MSE before and after cloning: their ratio is how much of the
labels' variance cloning predicts on states it did not see. First, the spread of the joint
and setpoint inputs over the pairs (with window 1 the setpoint inputs are all 0: why ipt v4
does not normalise the actor's inputs by the demonstrations).

python docs/measurements/ipt_cloning.py W [W ...]   (docs/learning.md "IPT's labels": 1 8)
"""

from __future__ import annotations

import sys
import time

import numpy as np
import torch
from common import ipt_parts

from rxr_bench.budgets import get_budget
from rxr_bench.envs import EpisodeBatch
from rxr_bench.envs.torch_env import RxrTorchEnv
from rxr_bench.pretraining import PretrainContext
from rxr_bench.training.ppo import ActorCritic
from rxr_bench.training.ppo_config import PPOConfig
from rxr_bench_plugins.pretraining.ipt import clone, demonstrations, observe_rollouts


def main(windows: list[int]) -> None:
    task, sim, source = ipt_parts()
    config, budget = PPOConfig(), get_budget("small")
    try:
        for window in windows:
            torch.manual_seed(0)  # as a run seeds torch before making its networks
            batch = EpisodeBatch(task, sim, budget.num_envs, "down", source, 0)
            env = RxrTorchEnv(batch, source, seed=0, schedule_steps=budget.train_steps)
            net = ActorCritic.for_batch(batch, config)
            context = PretrainContext(sim, task, "gait", env, net, config, budget, seed=0)
            demos = demonstrations(context, 2.0, window)
            observations, labels, states = demos.observations, demos.labels, demos.states
            observe_rollouts(context)
            actor = net.actor
            start = time.perf_counter()
            result = clone(actor, observations, labels, epochs=budget.bc_epochs, seed=0,
                           states=states)  # fmt: skip
            variance = float(((labels - labels.mean(0)) ** 2).mean())
            joints = len(labels[0])  # inputs [q - s0, q_setpoint - s0, contacts]
            spread = observations.std(0)
            print(
                f"window {window}: inputs' spread over the pairs: q - s0 "
                f"{spread[:joints].min():.3f}-{spread[:joints].max():.3f}, q_setpoint - s0 "
                f"{spread[joints : 2 * joints].min():.3f}-{spread[joints : 2 * joints].max():.3f}"
            )
            print(
                f"window {window}: {len(observations)} pairs of {len(np.unique(states))} "
                f"states, label variance {variance:.4f}, held-out MSE "
                f"{result['bc_heldout_before']:.4f} -> {result['bc_heldout_after']:.4f} "
                f"(epoch {result['bc_epoch_kept']} kept), training MSE "
                f"{result['bc_mse_before']:.4f} -> {result['bc_mse_after']:.4f}, "
                f"{time.perf_counter() - start:.0f} s",
                flush=True,
            )
    finally:
        sim.close()


if __name__ == "__main__":
    main([int(w) for w in sys.argv[1:]] or [1])

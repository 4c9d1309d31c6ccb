"""What cloning does to the policy in closed loop: the main job's demonstrations (budget
``small``, gait, cube, MuJoCo, seed 0) cloned as ``ipt`` clones them, and after chosen epochs
the deterministic actor scored three ways: ipt v5's check (the mean return of one episode
from each of 32 held-out demonstrated states, :func:`closed_loop_return`), and the mean
return and drop rate of one episode from each of 32 training resets (drawn from the
``rxr_tree`` source's path nodes) and from each evaluation state. Prints, per epoch, the
held-out MSE (what ipt v3 and v4 chose the epoch by) beside them.

python docs/measurements/ipt_closed_loop.py [EPOCH ...]   (default 0 1 2 5 10 20 50 100 150 200)
"""

from __future__ import annotations

import sys

import numpy as np
import torch
from common import ipt_parts

from rxr_bench.budgets import get_budget
from rxr_bench.envs import EpisodeBatch
from rxr_bench.envs.torch_env import RxrTorchEnv
from rxr_bench.evaluation.evalset import EvalSet, build_eval_set
from rxr_bench.pretraining import PretrainContext
from rxr_bench.training.ppo import ActorCritic, deterministic
from rxr_bench.training.ppo_config import PPOConfig
from rxr_bench.training.validation import Validator
from rxr_bench_plugins.pretraining import ipt

TRAINING_STATES = 32


def main(epochs: list[int]) -> None:
    task, sim, source = ipt_parts()
    config, budget = PPOConfig(), get_budget("small")
    try:
        evaluation = build_eval_set(sim, task, "cube", budget, progress=True)
        rng = np.random.default_rng(0)
        drawn = source.states()[rng.choice(len(source.states()), TRAINING_STATES, replace=False)]
        root_quat = sim.object_pose(sim.initial_state())[1]
        training = EvalSet(
            task="gait", object="cube", simulator=sim.name, states=drawn,
            goals=task.goal_for(root_quat, rng, TRAINING_STATES), tree_key="training",
            tree_nodes=0,
        )  # fmt: skip
        torch.manual_seed(0)  # as a run seeds torch before making its networks
        batch = EpisodeBatch(task, sim, budget.num_envs, "down", source, 0)
        env = RxrTorchEnv(batch, source, seed=0, schedule_steps=budget.train_steps)
        net = ActorCritic.for_batch(batch, config)
        context = PretrainContext(sim, task, "gait", env, net, config, budget, seed=0)
        demos = ipt.demonstrations(context, ipt.BETA)
        ipt.observe_rollouts(context)
        held, train = ipt._split(len(demos.observations), 0, demos.states)
        obs, target = torch.from_numpy(demos.observations), torch.from_numpy(demos.labels)
        actor = net.actor
        policy = deterministic(net)
        check = ipt.closed_loop_return(context, demos)
        held_states = np.unique(demos.states[held])

        def score(epoch: int) -> None:
            error = ipt.squared_error(actor.mean_action, obs[held], target[held])
            line = [f"epoch {epoch:4d}: held-out MSE {error:.4f}"]
            line.append(f"v5 check {check(held_states):+7.2f}")
            for name, states_set in (("training", training), ("evaluation", evaluation)):
                row = Validator(task, sim, states_set)(policy, 0)
                line.append(f"{name} {row['mean_return']:+7.2f} / drop {row['drop_rate']:.2f}")
            print(", ".join(line), flush=True)

        if 0 in epochs:
            score(0)
        ipt.fit(actor.mean_action, actor.net.parameters(), obs[train], target[train],
                epochs=max(epochs), batch=ipt.BC_BATCH, learning_rate=ipt.BC_LEARNING_RATE,
                seed=0, after_epoch=lambda e: score(e) if e in epochs else None)  # fmt: skip
    finally:
        sim.close()


if __name__ == "__main__":
    main([int(e) for e in sys.argv[1:]] or [0, 1, 2, 5, 10, 20, 50, 100, 150, 200])

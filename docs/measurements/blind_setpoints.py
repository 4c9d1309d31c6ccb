"""Does a policy that observes the setpoints drop the pinches because of what those inputs
say? A run trained with ``--task-option setpoints=true`` is evaluated twice on its
evaluation set and revolutions protocol: as the benchmark scores it (the deterministic
policy), and with its 15 setpoint inputs replaced by the means its actor's input
normalisation learned (``norm.mean``; the statistics are shared by every turn of the hand,
so each finger's inputs then read the same, average setpoints), so the actor acts as if
every state's fingers sat where training's usually did. Printed for each: return / drop /
rotation per episode, the pinches' drop (``eval_by_grasp.py``), and the speed from the start
grasp.

python docs/measurements/blind_setpoints.py RUN...
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch
from common import absolute_setpoints, held_grasps, pinches

from rxr_bench.budgets import Budget
from rxr_bench.envs import load_task
from rxr_bench.evaluation.evalset import build_eval_set
from rxr_bench.resolve import RunRequest
from rxr_bench.runner import Run, evaluate_policy
from rxr_bench.training.ppo import deterministic


def blind(net, task):
    """The deterministic policy with the setpoint inputs held at the normalisation's means."""
    scored = deterministic(net)
    block = absolute_setpoints(task)
    means = net.actor.norm.mean[block].cpu().numpy()

    def policy(observations: np.ndarray) -> np.ndarray:
        observations = observations.copy()
        observations[..., block] = means
        return scored(observations)

    return policy


def line(name: str, evaluation: dict, pinch: np.ndarray, steps: int) -> str:
    evaluation = evaluation["protocols"]
    returns = evaluation["returns"]
    episodes = {k: np.asarray(v) for k, v in returns["per_episode"].items()}
    dropped = episodes["held_steps"] < steps
    turns = evaluation["revolutions"]["metrics"]
    return (
        f"  {name:26s} eval {returns['metrics']['mean_return']:+7.2f} / drop "
        f"{dropped.mean():.2f} / {episodes['rotation_z'].mean():+.2f} rad | pinches drop "
        f"{dropped[pinch].mean():.2f} | start grasp {turns['mean_speed']:.3f} rad/s, median "
        f"{turns['median_revolutions']:.0f} revolutions"
    )


torch.set_num_threads(1)
for directory in map(Path, sys.argv[1:]):
    if not (directory / "checkpoint.pt").is_file():
        sys.exit(f"{directory}: no checkpoint.pt (not a run directory)")
    run = Run(directory, progress=False, log=False)
    config = run.config()
    request, budget = RunRequest(**config["request"]), Budget(**config["budget"])
    if not request.task_options.get("setpoints"):
        sys.exit(f"{directory}: trained without --task-option setpoints=true")
    task = load_task(request.task, request.task_options)
    sim = run._simulator(request)
    net = run.load_net(task, sim, run.load_checkpoint())
    three_tips, tips_only, _ = held_grasps(
        task, sim, build_eval_set(sim, task, request.object, budget).states
    )
    pinch = pinches(three_tips, tips_only)
    print(f"{directory.name} ({pinch.sum()} pinches)")
    for name, policy in (
        ("deterministic", deterministic(net)),
        ("setpoints at their means", blind(net, task)),
    ):
        evaluation = evaluate_policy(policy, task, sim, request, budget)
        print(line(name, evaluation, pinch, task.episode_steps), flush=True)
    sim.close()

"""A run's last weights evaluated twice on its own evaluation set and revolutions protocol:
with the deterministic policy the benchmark scores (the squashed mean action) and with the
Gaussian policy training collected with (mean + std * noise, clipped), to tell whether a
rotation seen during training needs the exploration noise.

python docs/measurements/sampled_policy.py RUN...
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch

from rxr_bench.budgets import Budget
from rxr_bench.envs import load_task
from rxr_bench.resolve import RunRequest
from rxr_bench.runner import Run, evaluate_policy
from rxr_bench.training.ppo import deterministic


def sampled(net, seed: int = 0):
    """The collection policy: the actor's Gaussian, drawn with its own generator."""
    generator = torch.Generator().manual_seed(seed)

    @torch.no_grad()
    def policy(observations: np.ndarray) -> np.ndarray:
        loc, scale = net.actor(torch.from_numpy(observations).to(net.device))
        noise = torch.randn(loc.shape, generator=generator, dtype=loc.dtype).to(net.device)
        return (loc + scale * noise).cpu().numpy()

    return policy


def line(name: str, evaluation: dict) -> str:
    evaluation = evaluation["protocols"]
    returns = evaluation["returns"]["metrics"]
    turns = evaluation["revolutions"]["metrics"]
    rotation = np.mean(evaluation["returns"]["per_episode"]["rotation_z"])
    return (
        f"  {name:13s} eval {returns['mean_return']:+7.2f} / drop {returns['drop_rate']:.2f} / "
        f"{rotation:+.2f} rad | start grasp {turns['mean_speed']:.3f} rad/s, median "
        f"{turns['median_revolutions']:.0f} revolutions"
    )


torch.set_num_threads(1)
for directory in map(Path, sys.argv[1:]):
    run = Run(directory, progress=False, log=False)
    config = run.config()
    request, budget = RunRequest(**config["request"]), Budget(**config["budget"])
    task = load_task(request.task, request.task_options)
    sim = run._simulator(request)
    state = run.load_checkpoint()
    net = run.load_net(task, sim, state)
    print(f"{directory.name} (steps {state['steps']})")
    for name, policy in (("deterministic", deterministic(net)), ("sampled", sampled(net))):
        print(line(name, evaluate_policy(policy, task, sim, request, budget)), flush=True)
    sim.close()

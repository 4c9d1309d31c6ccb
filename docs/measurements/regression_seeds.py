"""The learning regression test's run (tests/test_learning_regression.py) for other seeds and
PPO settings: the figures its docstring quotes.

For each seed: 40,960 PPO steps from the fixed grasp (``fi``), then the trained actor, the
untrained one and ``hold`` from the ten placed start grasps for 10 s (deterministic). Prints
the trained actor's median rotation, how many trials turn more than 0.3 rad, its drops, the
largest rotation of the untrained actor and of ``hold``, and how much the last fifth of
training episodes returned above the first fifth.

python docs/measurements/regression_seeds.py SEED [SEED ...] [--ppo KEY=VALUE ...]
    (run from the repository root; the test itself uses seed 0 and pose_penalty=0)
"""

from __future__ import annotations

import argparse
import copy
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch

from rxr_bench.build import build_simulator
from rxr_bench.envs import EpisodeBatch, load_task
from rxr_bench.envs.torch_env import RxrTorchEnv
from rxr_bench.plugins import get_registry
from rxr_bench.runner import RUN_TORCH_THREADS, deterministic
from rxr_bench.training.ppo import ActorCritic, PPOTrainer, torch_threads
from rxr_bench.training.ppo_config import ppo_config, ppo_overrides

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the repository, for tests/
from tests.test_learning_regression import COPIES, ROLLOUT, TRAIN_STEPS, _rotation


def one_seed(seed: int, overrides: dict) -> str:
    torch.manual_seed(seed)
    sim = build_simulator(get_registry(), "mujoco", "cube", options={"nthread": 2})
    try:
        task = load_task("gait")
        source = get_registry().get("reset_source", "fi").load_factory()(sim, "gait", seed=seed)
        batch = EpisodeBatch(task, sim, COPIES, "down", source)
        env = RxrTorchEnv(batch, source, seed=seed)
        config = ppo_config(overrides)
        net = ActorCritic.for_batch(batch, config)
        untrained = copy.deepcopy(net)
        checkpoint = Path(tempfile.mkdtemp()) / "checkpoint.pt"
        trainer = PPOTrainer(env, net, config, TRAIN_STEPS, ROLLOUT, 4, 1024, seed, checkpoint)
        trainer.train()
        trained, dropped = _rotation(deterministic(net), task, sim)
        before, _ = _rotation(deterministic(untrained), task, sim)
        held, _ = _rotation(lambda o: np.zeros((len(o), sim.hand.n_joints)), task, sim)
    finally:
        sim.close()
    returns = [row["mean_return"] for row in trainer.curve if np.isfinite(row["mean_return"])]
    fifth = max(1, len(returns) // 5)
    rise = np.mean(returns[-fifth:]) - np.mean(returns[:fifth])
    return (f"seed {seed}: median {np.median(trained):.2f} rad, {(trained > 0.3).sum()} of 10 "
            f"above 0.3 rad, {int(dropped.sum())} dropped; untrained at most "
            f"{abs(before).max():.3f}, hold at most {abs(held).max():.3f}; "
            f"return rise {rise:.1f}")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("seeds", type=int, nargs="+")
    parser.add_argument("--ppo", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    overrides = ppo_overrides(args.ppo)
    with torch_threads(RUN_TORCH_THREADS):
        for seed in args.seeds:
            print(one_seed(seed, overrides), flush=True)


if __name__ == "__main__":
    main()

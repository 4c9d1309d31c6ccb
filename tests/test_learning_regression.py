"""Learning happens: a short PPO run turns the cube, where the untrained policy and holding
still do not. Real MuJoCo, the real trainer; about two minutes on 2 cores.

The short run trains from the fixed initial grasp (``fi``: no tree to grow) and is judged from
the ten placed start grasps of the revolutions protocol (the initial grasp with each trial's
placement error), deterministically, over 10 s. What it learns at this length is an in-grasp
twist: the rotation about +z, the reward's main term, measured against the untrained actor
(which starts as holding still: its last layer starts near zero) and against ``hold``. It
fails if collection, the loss or the reset source stops working (a broken one gives no
rotation).

The run uses torch on one thread, as a run does (``runner.RUN_TORCH_THREADS``), whatever an
earlier test left: the thread count changes float summation order, and a 40k-step policy is
chaotic in it. It trains with the suite's PPO defaults (the symmetric actor, ``init_std``
0.1) except the pose penalty, which is off: that shaping holds a policy near its start grasp
by design, and at 41k steps from one grasp it kept seeds 1-3 to medians of 0.03-0.17 rad
(seed 0: 0.52), so with it a broken trainer and a working one would look alike here. So the
test judges turning. Measured with this configuration on one thread (suite 0.3, December
22), seeds 0-3: the trained actor's median rotation is 0.71-1.37 rad and all 10 trials turn
more than 0.3 rad, none dropping; the untrained actor and ``hold`` turn at most 0.102 rad in
any trial; the last fifth of training episodes return 3.4-11.8 more than the first fifth."""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from rxr_bench.build import build_simulator
from rxr_bench.envs import EpisodeBatch, load_task
from rxr_bench.envs.torch_env import RxrTorchEnv
from rxr_bench.plugins import get_registry
from rxr_bench.protocols import EpisodePlan, run_episodes
from rxr_bench.runner import RUN_TORCH_THREADS, deterministic
from rxr_bench.training.ppo import ActorCritic, PPOConfig, PPOTrainer, torch_threads

TRAIN_STEPS = 40_960
COPIES, ROLLOUT = 16, 128
EVAL_STEPS = 100
SEED = 0


def _rotation(policy, task, sim) -> tuple[np.ndarray, np.ndarray]:
    """Rotation about z (rad) before any drop, and whether each trial dropped, over
    EVAL_STEPS from the ten placed start grasps (the evaluation's own episode runner)."""
    plan = EpisodePlan(starts=10, horizon=EVAL_STEPS, from_grasp=True)
    records = run_episodes(policy, task, sim, None, plan)  # placed grasps: no evaluation set
    return records.rotation_z, records.dropped


@dataclass
class ShortRun:
    """What the test judges: rotations from the ten placed grasps (rad) of the trained
    actor, the untrained one and ``hold``, the trained actor's drops, and the training
    returns in order (episodes that ended in each PPO iteration)."""

    trained: np.ndarray
    dropped: np.ndarray
    untrained: np.ndarray
    held: np.ndarray
    returns: list[float]


def short_run(seed: int, config: PPOConfig, checkpoint: Path) -> ShortRun:
    """TRAIN_STEPS of PPO from the fixed grasp, then the three policies from the placed
    grasps (also docs/measurements/regression_seeds.py, for other seeds and settings)."""
    with torch_threads(RUN_TORCH_THREADS):
        torch.manual_seed(seed)
        sim = build_simulator(get_registry(), "mujoco", "cube", options={"nthread": 2})
        try:
            task = load_task("gait")
            fi = get_registry().get("reset_source", "fi").load_factory()
            source = fi(sim, "gait", seed=seed)
            batch = EpisodeBatch(task, sim, COPIES, "down", source)
            env = RxrTorchEnv(batch, source, seed=seed)
            net = ActorCritic.for_batch(batch, config)  # as a run makes it
            untrained = copy.deepcopy(net)
            trainer = PPOTrainer(env, net, config, TRAIN_STEPS, ROLLOUT, 4, 1024, seed,
                                 checkpoint)  # fmt: skip
            trainer.train()
            trained, dropped = _rotation(deterministic(net), task, sim)
            before, _ = _rotation(deterministic(untrained), task, sim)
            held, _ = _rotation(lambda o: np.zeros((len(o), sim.hand.n_joints)), task, sim)
        finally:
            sim.close()
    returns = [row["mean_return"] for row in trainer.curve if np.isfinite(row["mean_return"])]
    return ShortRun(trained, dropped, before, held, returns)


def test_a_short_run_learns_to_turn_the_cube(tmp_path) -> None:
    config = PPOConfig(pose_penalty=0.0)  # see the module's docstring
    run = short_run(SEED, config, tmp_path / "checkpoint.pt")
    # training's own returns rose: the last fifth of episodes against the first fifth
    fifth = max(1, len(run.returns) // 5)
    assert np.mean(run.returns[-fifth:]) > np.mean(run.returns[:fifth]) + 2.0, run.returns
    # the untrained actor and holding still turn the cube by creep alone; the trained one
    # turns it from most placed grasps (before any drop), by a median of at least 0.4 rad
    assert abs(run.untrained).max() < 0.2 and abs(run.held).max() < 0.2, (run.untrained, run.held)
    trained = run.trained
    assert np.median(trained) > 0.4 and (trained > 0.3).sum() >= 7, (trained, run.dropped)

"""PPO training speed: against the batched environment alone and against stable-baselines3."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from rxr_bench.budgets import get_budget
from rxr_bench.envs import BatchedTaskEnv, EpisodeBatch, TaskEnv, build_parts
from rxr_bench.ppo import ActorCritic, PPOConfig, PPOTrainer
from rxr_bench.torch_env import RxrTorchEnv

# The default budget's PPO settings, for both learners.
_SMALL = get_budget("small")
N, ROLLOUT, EPOCHS, MINIBATCH = (
    _SMALL.num_envs,
    _SMALL.rollout_steps,
    _SMALL.ppo_epochs,
    _SMALL.minibatch,
)
ITERATIONS = 2
ENV_FLOOR, SB3_FLOOR = 0.5, 2.0


def _ours() -> float:
    task, sim = build_parts("gait", "cube", "mujoco", "down", {"nthread": 2}, None)
    batch = EpisodeBatch(task, sim, N)
    env = RxrTorchEnv(batch, None, seed=0)
    config = PPOConfig()
    net = ActorCritic.create(batch.observation_space.shape[0], batch.critic_size, 15, config)
    with tempfile.TemporaryDirectory() as folder:
        trainer = PPOTrainer(env, net, config, N * ROLLOUT * ITERATIONS, ROLLOUT, EPOCHS,
                             MINIBATCH, 0, Path(folder) / "checkpoint.pt")  # fmt: skip
        started = time.perf_counter()
        trainer.train()
        elapsed = time.perf_counter() - started
    sim.close()
    return trainer.steps / elapsed


def _env_alone() -> float:
    env = BatchedTaskEnv(N, task="gait", object="cube", sim_options={"nthread": 2})
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-0.5, 0.5, (ROLLOUT, N, 15)).astype(np.float32)
    started = time.perf_counter()
    for action in actions:
        env.step(action)
    elapsed = time.perf_counter() - started
    env.close()
    return N * ROLLOUT / elapsed


def _stable_baselines3() -> float:
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    vec = DummyVecEnv([lambda: TaskEnv("gait", "cube")] * N)
    model = PPO(
        "MlpPolicy", vec, n_steps=ROLLOUT, batch_size=MINIBATCH, n_epochs=EPOCHS,
        policy_kwargs={"net_arch": [256, 256]}, device="cpu", verbose=0, seed=0,
    )  # fmt: skip
    started = time.perf_counter()
    model.learn(total_timesteps=N * ROLLOUT * ITERATIONS)
    elapsed = time.perf_counter() - started
    vec.close()
    return model.num_timesteps / elapsed


def test_ppo_training_speed(benchmark) -> None:
    torch.set_num_threads(1)  # both learners, as in rxr-bench run
    env_alone = _env_alone()
    ours = _ours()
    sb3 = _stable_baselines3()
    benchmark.extra_info.update(
        ppo_steps_per_s=ours, env_steps_per_s=env_alone, sb3_steps_per_s=sb3,
        ratio_to_env=ours / env_alone, ratio_to_sb3=ours / sb3,
    )  # fmt: skip
    print(
        f"\nPPO (collection + updates) {ours:,.0f} env steps/s; batched env alone "
        f"{env_alone:,.0f}/s: ratio {ours / env_alone:.2f} (floor {ENV_FLOOR}); "
        f"stable-baselines3 PPO {sb3:,.0f}/s: ratio {ours / sb3:.2f} (floor {SB3_FLOOR})"
    )
    benchmark.pedantic(lambda: None, rounds=1, iterations=1)
    assert ours / env_alone >= ENV_FLOOR
    assert ours / sb3 >= SB3_FLOOR

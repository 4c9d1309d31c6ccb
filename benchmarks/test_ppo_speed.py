"""PPO training speed: against the batched environment alone and against stable-baselines3."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from benchmarks.conftest import short, verdict
from rxr_bench.budgets import get_budget
from rxr_bench.envs import BatchedTaskEnv, EpisodeBatch, TaskEnv, build_parts
from rxr_bench.ppo import LEARNING_THREADS, ActorCritic, PPOConfig, PPOTrainer, torch_threads
from rxr_bench.torch_env import RxrTorchEnv

# The default budget's PPO settings, for both learners.
_SMALL = get_budget("small")
N, ROLLOUT, EPOCHS, MINIBATCH = (
    _SMALL.num_envs,
    _SMALL.rollout_steps,
    _SMALL.ppo_epochs,
    _SMALL.minibatch,
)
ITERATIONS = 1 if short() else 2
ROUNDS = 2 if short() else 3
ENV_FLOOR, ENV_TARGET = 0.4, 0.5
SB3_FLOOR, SB3_TARGET = 1.0, 2.0
"""Issue 6 asks for 2x stable-baselines3; measured 1.4-2.0x (best of rounds), with the
environment alone at 2.4-3.2x in the same runs: PPO spends ~78% of its time in the
environment's step (whose physics costs more under the policy's noisy actions than under
this benchmark's uniform ones), the rest in torchrl's collector and the policy (~15%) and
the updates (~7%)."""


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


def _stable_baselines3(threads: int) -> float:
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    vec = DummyVecEnv([lambda: TaskEnv("gait", "cube")] * N)
    model = PPO(
        "MlpPolicy", vec, n_steps=ROLLOUT, batch_size=MINIBATCH, n_epochs=EPOCHS,
        policy_kwargs={"net_arch": [256, 256]}, device="cpu", verbose=0, seed=0,
    )  # fmt: skip
    with torch_threads(threads):
        started = time.perf_counter()
        model.learn(total_timesteps=N * ROLLOUT * ITERATIONS)
        elapsed = time.perf_counter() - started
    vec.close()
    return model.num_timesteps / elapsed


def test_ppo_training_speed(benchmark) -> None:
    """Ours collects with one torch thread beside the simulator's two and updates with
    LEARNING_THREADS; stable-baselines3 learns with LEARNING_THREADS torch threads, the same
    cores (with one thread it measured the same: 560 and 567 against 602 and 553 steps/s).
    The three are measured in turn, best of each over the rounds, so a load on the machine
    falls on all alike. Also prints the ceiling of the SB3 ratio: the batched environment
    alone against SB3, what a PPO costing nothing beyond its environment steps would reach."""
    torch.set_num_threads(1)  # collection, as in rxr-bench run
    env_alone = ours = sb3 = 0.0
    for _ in range(ROUNDS):
        env_alone = max(env_alone, _env_alone())
        ours = max(ours, _ours())
        sb3 = max(sb3, _stable_baselines3(LEARNING_THREADS))
    benchmark.extra_info.update(
        ppo_steps_per_s=ours, env_steps_per_s=env_alone, sb3_steps_per_s=sb3,
        ratio_to_env=ours / env_alone, ratio_to_sb3=ours / sb3, env_to_sb3=env_alone / sb3,
    )  # fmt: skip
    print(
        f"\nPPO (collection + updates) {ours:,.0f} env steps/s; batched env alone "
        f"{env_alone:,.0f}/s: "
        + verdict("against env alone", ours / env_alone, ENV_FLOOR, ENV_TARGET)
        + "; "
        + f"stable-baselines3 PPO {sb3:,.0f}/s: "
        + verdict("against stable-baselines3", ours / sb3, SB3_FLOOR, SB3_TARGET)
        + f"; ceiling: the batched env alone is {env_alone / sb3:.2f}x stable-baselines3"
    )
    benchmark.pedantic(lambda: None, rounds=1, iterations=1)
    assert ours / env_alone >= ENV_FLOOR
    assert ours / sb3 >= SB3_FLOOR


UPDATE_FLOOR = 0.3


def measure_update(rounds: int) -> tuple[float, dict[str, float]]:
    """One PPO update (GAE, epochs of clipped-loss minibatches, norm update) against the
    same number of plain-torch minibatch steps on the same networks (forward both nets,
    a squared loss, backward, clip, Adam): the irreducible compute."""
    from torchrl.data import LazyTensorStorage, ReplayBuffer, SamplerWithoutReplacement

    from benchmarks.conftest import interleaved_best

    torch.set_num_threads(1)
    task, sim = build_parts("gait", "cube", "mujoco", "down", {"nthread": 2}, None)
    try:
        batch_env = EpisodeBatch(task, sim, N)
        env = RxrTorchEnv(batch_env, None, seed=0)
        config = PPOConfig()
        net = ActorCritic.create(batch_env.observation_space.shape[0], batch_env.critic_size,
                                 15, config)  # fmt: skip
        with tempfile.TemporaryDirectory() as folder:
            trainer = PPOTrainer(env, net, config, N * ROLLOUT, ROLLOUT, EPOCHS, MINIBATCH, 0,
                                 Path(folder) / "checkpoint.pt")  # fmt: skip
            collector = net.collector(env, N * ROLLOUT, N * ROLLOUT)
            batch = next(iter(collector))
            collector.shutdown()
        buffer = ReplayBuffer(
            storage=LazyTensorStorage(N * ROLLOUT),
            sampler=SamplerWithoutReplacement(),
            batch_size=MINIBATCH,
        )
        flat = batch.reshape(-1)
        obs, critic_obs = flat["observation"], flat["critic_observation"]
        params = list(net.actor.parameters()) + list(net.critic.parameters())
        optimizer = torch.optim.Adam(params, lr=config.learning_rate)
        steps = EPOCHS * max(1, N * ROLLOUT // MINIBATCH)

        def ours() -> None:
            trainer.update(batch.clone(), buffer)

        def bare() -> None:
            with torch_threads(LEARNING_THREADS):  # the threads the update has
                for _ in range(steps):
                    index = torch.randint(0, len(obs), (MINIBATCH,))
                    loc, scale = net.actor(obs[index])
                    value = net.critic(critic_obs[index])
                    loss = (loc**2).mean() + scale.mean() + (value**2).mean()
                    optimizer.zero_grad()
                    loss.backward()
                    torch.nn.utils.clip_grad_norm_(params, 1.0)
                    optimizer.step()

        best_ours, best_bare = interleaved_best(ours, bare, rounds)
        return best_bare / best_ours, {"update_s": best_ours, "bare_s": best_bare,
                                       "minibatch_steps": steps}  # fmt: skip
    finally:
        sim.close()


def test_one_ppo_update(benchmark) -> None:
    ratio, figures = measure_update(2 if short() else 5)
    benchmark.extra_info.update(ratio=ratio, **figures)
    print(f"\none PPO update {figures}: {verdict('against plain torch', ratio, UPDATE_FLOOR)}")
    benchmark.pedantic(lambda: None, rounds=1, iterations=1)
    assert ratio >= UPDATE_FLOOR

"""PPO training speed: against the batched environment alone and against stable-baselines3."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from benchmarks.conftest import Ratio, interleaved_times, short, verdict
from benchmarks.test_env_speed import BareRollout
from rxr_bench.budgets import get_budget
from rxr_bench.envs import BatchedTaskEnv, EpisodeBatch, TaskEnv, build_parts
from rxr_bench.envs.torch_env import RxrTorchEnv
from rxr_bench.training.ppo import (
    LEARNING_THREADS,
    ActorCritic,
    PPOConfig,
    PPOTrainer,
    torch_threads,
)

# The default budget's PPO settings, for both learners.
_SMALL = get_budget("small")
N, ROLLOUT, EPOCHS, MINIBATCH = (
    _SMALL.num_envs,
    _SMALL.rollout_steps,
    _SMALL.ppo_epochs,
    _SMALL.minibatch,
)
ITERATIONS = 1 if short() else 2
ROUNDS = 3
ENV_FLOOR, ENV_TARGET = 0.52, 0.5
"""Short mode (CI), three runs: best 0.69-0.72 (rounds 0.66-0.77); 0.75 of the lowest best."""
BARE_FLOOR = 0.25
"""Against a bare rollout of the same amount of physics (shares no code with the trainer or
the environment). Short mode (CI): best 0.49-0.52 (rounds 0.47-0.52) in three runs on
2026-12-16; on 2026-12-18 best 0.34 on the CI machine and 0.34-0.37 in three runs here, and
the commit that set the old floor of 0.37 (3a58dc4) measured 0.37 (rounds 0.31-0.47) on this
machine that day, so the ratio moved with the machine, not the code. The floor is 0.75 of
the lowest best since. The bare rollout's physics runs from one start without resets, so
its contact load differs from training's; the env-alone ratio above is the tighter guard."""
SB3_TARGET = 2.0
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


def _bare_physics() -> float:
    """Env steps/s of a bare ``mujoco.rollout`` of the physics of a rollout's worth of env
    steps: a baseline that shares no code with the environment or the trainer."""
    env = BatchedTaskEnv(N, task="gait", object="cube", sim_options={"nthread": 2})
    try:
        env.reset(seed=0)
        actions = np.random.default_rng(0).uniform(-0.5, 0.5, (ROLLOUT, N, 15))
        bare = BareRollout(env, actions.astype(np.float32))
        started = time.perf_counter()
        bare()
        elapsed = time.perf_counter() - started
        bare.close()
    finally:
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


def measure_training(rounds: int, with_sb3: bool = False) -> dict[str, object]:
    """PPO training (collection + updates, env steps/s) against the batched environment
    alone and against a bare rollout of the same amount of physics (both floors), and, with
    ``with_sb3``, against stable-baselines3 (a target, printed: SB3 steps the same TaskEnv,
    so an environment slowdown would hide in that ratio). Measured in turn, round by round,
    so a load on the machine falls on all alike."""
    torch.set_num_threads(1)  # collection, as in rxr-bench run
    ours, env_alone, bare, sb3 = [], [], [], []
    for _ in range(rounds):
        env_alone.append(_env_alone())
        bare.append(_bare_physics())
        ours.append(_ours())
        if with_sb3:
            sb3.append(_stable_baselines3(LEARNING_THREADS))
    result: dict[str, object] = {
        "ppo_steps_per_s": max(ours), "env_steps_per_s": max(env_alone),
        "bare_physics_env_steps_per_s": max(bare),
        "to_env": Ratio.of_rates(ours, env_alone), "to_bare": Ratio.of_rates(ours, bare),
    }  # fmt: skip
    if with_sb3:
        result.update(sb3_steps_per_s=max(sb3), to_sb3=Ratio.of_rates(ours, sb3))
    return result


def test_ppo_training_speed(benchmark) -> None:
    """Ours collects with one torch thread beside the simulator's two and updates with
    LEARNING_THREADS; stable-baselines3 (full mode only) learns with LEARNING_THREADS torch
    threads, the same cores."""
    figures = measure_training(ROUNDS, with_sb3=not short())
    to_env, to_bare = figures["to_env"], figures["to_bare"]
    assert isinstance(to_env, Ratio) and isinstance(to_bare, Ratio)
    line = (
        f"\nPPO (collection + updates) {figures['ppo_steps_per_s']:,.0f} env steps/s; batched "
        f"env alone {figures['env_steps_per_s']:,.0f}/s: "
        + verdict("against env alone", to_env, ENV_FLOOR, ENV_TARGET)
        + f"; bare physics {figures['bare_physics_env_steps_per_s']:,.0f}/s: "
        + verdict("against bare physics", to_bare, BARE_FLOOR)
    )
    if "to_sb3" in figures:
        line += f"; stable-baselines3 PPO {figures['sb3_steps_per_s']:,.0f}/s: " + verdict(
            "against stable-baselines3 (not asserted)", figures["to_sb3"], 0, SB3_TARGET
        )
    print(line)
    benchmark.extra_info.update({k: float(v) for k, v in figures.items()})  # type: ignore[arg-type]
    benchmark.pedantic(_ours, rounds=1, iterations=1)
    assert to_env.best >= ENV_FLOOR
    assert to_bare.best >= BARE_FLOOR


UPDATE_FLOOR = 0.5
"""Short mode (CI), three runs: best 0.67-0.70 (rounds 0.66-0.72); 0.75 of the lowest best."""


def measure_update(rounds: int, benchmark=None) -> tuple[Ratio, dict[str, float]]:
    """One PPO update (GAE, epochs of clipped-loss minibatches, norm update) against the
    same number of plain-torch minibatch steps on the same networks (forward both nets,
    a squared loss, backward, clip, Adam): the irreducible compute."""
    from torchrl.data import LazyTensorStorage, ReplayBuffer, SamplerWithoutReplacement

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

        times_ours, times_bare = interleaved_times([ours, bare], rounds)
        if benchmark is not None:
            benchmark.pedantic(ours, rounds=1, iterations=1)
        return Ratio.of(times_ours, times_bare), {
            "update_s": min(times_ours), "bare_s": min(times_bare), "minibatch_steps": steps,
        }  # fmt: skip
    finally:
        sim.close()


def test_one_ppo_update(benchmark) -> None:
    ratio, figures = measure_update(2 if short() else 5, benchmark)
    benchmark.extra_info.update(ratio=ratio.best, **figures)
    print(f"\none PPO update {figures}: {verdict('against plain torch', ratio, UPDATE_FLOOR)}")
    assert ratio.best >= UPDATE_FLOOR

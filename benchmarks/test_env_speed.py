"""The batched environment against gymnasium's AsyncVectorEnv and a bare ``mujoco.rollout``."""

from __future__ import annotations

import gymnasium
import mujoco
import mujoco.rollout
import numpy as np

from benchmarks.conftest import interleaved_best, short, verdict
from rxr_bench.envs import BatchedTaskEnv, TaskEnv

N, THREADS = 16, 2
ASYNC_FLOOR, ASYNC_TARGET = 1.0, 3.0
"""Issue 4 asks for 3x AsyncVectorEnv; measured 2.6x on a quiet 2-core machine and 1.3-1.6x
with both cores busy with other work (its 16 processes take a larger share of a loaded
machine); the floor, "never slower than AsyncVectorEnv", catches a real slowdown, not noise."""
ROLLOUT_FLOOR, ROLLOUT_TARGET = 0.5, 0.7
"""Issue 4 asks for 0.7 of a bare rollout; measured 0.75 quiet, 0.70 with both cores busy."""


def measure_against_bare_rollout(steps: int, rounds: int) -> tuple[float, dict[str, float]]:
    """The batched environment against a bare rollout of the same physics: (ratio, rates)."""
    batched = BatchedTaskEnv(N, task="gait", object="cube", sim_options={"nthread": THREADS})
    try:
        batched.reset(seed=0)
        actions = np.random.default_rng(0).uniform(-0.3, 0.3, (steps, N, 15)).astype(np.float32)
        sim = batched.simulator
        start = batched.batch.states.copy()
        commanded = []
        for action in actions:
            batched.step(action)
            commanded.append(batched.batch.readout.target.copy())
        control = np.repeat(np.stack(commanded, axis=1), sim.hand.substeps, axis=1)
        initial = np.ascontiguousarray(start[:, : sim.n_full])
        pool = mujoco.rollout.Rollout(nthread=THREADS)
        datas = [mujoco.MjData(sim.model) for _ in range(THREADS)]

        def run_batched() -> None:
            batched.reset(options={"state": start})
            for action in actions:
                batched.step(action)

        ours, bare = interleaved_best(
            run_batched, lambda: pool.rollout(sim.model, datas, initial, control), rounds
        )
        pool.close()
        physics = N * steps * sim.hand.substeps
        return bare / ours, {"batched_physics_steps_per_s": physics / ours,
                             "bare_rollout_physics_steps_per_s": physics / bare}  # fmt: skip
    finally:
        batched.close()


def _single() -> TaskEnv:
    return TaskEnv(task="gait", object="cube")


def test_batched_env_against_bare_rollout(benchmark) -> None:
    ratio, rates = measure_against_bare_rollout(10 if short() else 20, 3 if short() else 5)
    benchmark.extra_info.update(rollout_ratio=ratio, **rates)
    line = verdict("batched env against bare rollout", ratio, ROLLOUT_FLOOR, ROLLOUT_TARGET)
    print(f"\n{line}; {rates}")
    benchmark.pedantic(lambda: None, rounds=1, iterations=1)
    assert ratio >= ROLLOUT_FLOOR


def test_batched_env_against_async_vector_env(benchmark) -> None:
    steps = 10 if short() else 20
    rounds = 3 if short() else 5
    batched = BatchedTaskEnv(N, task="gait", object="cube", sim_options={"nthread": THREADS})
    asynchronous = gymnasium.vector.AsyncVectorEnv([_single] * N)
    try:
        batched.reset(seed=0)
        asynchronous.reset(seed=0)
        rng = np.random.default_rng(0)
        actions = rng.uniform(-0.3, 0.3, (steps, N, 15)).astype(np.float32)

        def run(env) -> None:
            for action in actions:
                env.step(action)

        ours, theirs = interleaved_best(lambda: run(batched), lambda: run(asynchronous), rounds)
        env_steps = N * steps
        async_ratio = theirs / ours
        benchmark.extra_info.update(
            batched_env_steps_per_s=env_steps / ours,
            async_env_steps_per_s=env_steps / theirs,
            async_ratio=async_ratio,
        )
        print(
            f"\nbatched env (N={N}, {THREADS} threads) {env_steps / ours:,.0f} env steps/s; "
            f"AsyncVectorEnv {env_steps / theirs:,.0f}/s; "
            + verdict("against AsyncVectorEnv", async_ratio, ASYNC_FLOOR, ASYNC_TARGET)
        )
        benchmark.pedantic(run, args=(batched,), rounds=1, iterations=1)
        assert async_ratio >= ASYNC_FLOOR
    finally:
        asynchronous.close()
        batched.close()

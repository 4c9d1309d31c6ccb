"""The batched environment against gymnasium's AsyncVectorEnv and a bare ``mujoco.rollout``."""

from __future__ import annotations

import gymnasium
import mujoco
import mujoco.rollout
import numpy as np

from benchmarks.conftest import interleaved_best
from rxr_bench.envs import BatchedTaskEnv, TaskEnv

N, THREADS, STEPS = 16, 2, 20
ASYNC_FLOOR = 3.0
ROLLOUT_FLOOR = 0.7


def _single() -> TaskEnv:
    return TaskEnv(task="gait", object="cube")


def test_batched_env_against_async_vector_env_and_bare_rollout(benchmark) -> None:
    batched = BatchedTaskEnv(N, task="gait", object="cube", sim_options={"nthread": THREADS})
    asynchronous = gymnasium.vector.AsyncVectorEnv([_single] * N)
    try:
        batched.reset(seed=0)
        asynchronous.reset(seed=0)
        rng = np.random.default_rng(0)
        actions = rng.uniform(-0.3, 0.3, (STEPS, N, 15)).astype(np.float32)

        def run(env) -> None:
            for action in actions:
                env.step(action)

        # The bare baseline does the same physics: the same start states and the setpoint
        # sequence the environment commanded, in one rollout call on the same model.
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
            run(batched)

        ours, theirs = interleaved_best(run_batched, lambda: run(asynchronous), 5)
        ours_again, bare = interleaved_best(
            run_batched, lambda: pool.rollout(sim.model, datas, initial, control), 5
        )
        pool.close()
        env_steps = N * STEPS
        physics = env_steps * sim.hand.substeps
        async_ratio = theirs / ours
        rollout_ratio = bare / ours_again
        benchmark.extra_info.update(
            batched_env_steps_per_s=env_steps / ours,
            async_env_steps_per_s=env_steps / theirs,
            async_ratio=async_ratio,
            batched_physics_steps_per_s=physics / ours_again,
            bare_rollout_physics_steps_per_s=physics / bare,
            rollout_ratio=rollout_ratio,
        )
        print(
            f"\nbatched env (N={N}, {THREADS} threads) {env_steps / ours:,.0f} env steps/s; "
            f"AsyncVectorEnv {env_steps / theirs:,.0f}/s: ratio {async_ratio:.2f} "
            f"(floor {ASYNC_FLOOR})\nbatched env {physics / ours_again:,.0f} physics steps/s; "
            f"bare rollout {physics / bare:,.0f}/s: ratio {rollout_ratio:.2f} "
            f"(floor {ROLLOUT_FLOOR})"
        )
        benchmark.pedantic(run, args=(batched,), rounds=2, iterations=1)
        assert rollout_ratio >= ROLLOUT_FLOOR
        assert async_ratio >= ASYNC_FLOOR
    finally:
        asynchronous.close()
        batched.close()

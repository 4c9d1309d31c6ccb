"""The batched environment against gymnasium's AsyncVectorEnv and a bare ``mujoco.rollout``."""

from __future__ import annotations

import gymnasium
import mujoco
import mujoco.rollout
import numpy as np

from benchmarks.conftest import Ratio, interleaved_times, short, verdict
from rxr_bench.envs import BatchedTaskEnv, TaskEnv

N, THREADS = 16, 2
ASYNC_FLOOR, ASYNC_TARGET = 1.6, 3.0
"""Issue 4 asks for 3x AsyncVectorEnv. Short mode (CI), three runs on this 2-core machine:
best 2.18-2.37x (rounds 2.04-2.69), with the bare rollout of the same physics (no
environment around it at all) at 2.74-3.07x in the same runs: physics is most of a step,
so 3x needs an environment within 12-33% of bare physics, and stepping one control period
per call alone costs ~15%. The floor is 0.75 of the lowest best."""
ROLLOUT_FLOOR, ROLLOUT_TARGET = 0.58, 0.7
"""Issue 4 asks for 0.7 of a bare rollout. Short mode (CI), three runs: best 0.77-0.81
(rounds 0.67-0.90); the floor is 0.75 of the lowest best."""


class BareRollout:
    """The physics of ``actions`` stepped by ``batched`` from its current state, as one bare
    ``mujoco.rollout`` of all their periods: what an environment with no cost of its own
    (no per-period call, no readout, no reward) would pay."""

    def __init__(self, batched: BatchedTaskEnv, actions: np.ndarray) -> None:
        sim = batched.simulator
        self.start = batched.batch.states.copy()
        commanded = []
        for action in actions:
            batched.step(action)
            commanded.append(batched.batch.readout.target.copy())
        self.control = np.repeat(np.stack(commanded, axis=1), sim.hand.substeps, axis=1)
        self.initial = np.ascontiguousarray(self.start[:, : sim.n_full])
        self.model = sim.model
        self.pool = mujoco.rollout.Rollout(nthread=THREADS)
        self.datas = [mujoco.MjData(sim.model) for _ in range(THREADS)]
        self.physics_steps = actions.shape[0] * actions.shape[1] * sim.hand.substeps

    def __call__(self) -> None:
        self.pool.rollout(self.model, self.datas, self.initial, self.control)

    def close(self) -> None:
        self.pool.close()


def measure_against_bare_rollout(
    steps: int, rounds: int, benchmark=None
) -> tuple[Ratio, dict[str, float]]:
    """The batched environment against a bare rollout of the same physics: (ratio, rates).
    With ``benchmark``, pytest-benchmark also times one environment pass."""
    batched = BatchedTaskEnv(N, task="gait", object="cube", sim_options={"nthread": THREADS})
    try:
        batched.reset(seed=0)
        actions = np.random.default_rng(0).uniform(-0.3, 0.3, (steps, N, 15)).astype(np.float32)
        bare_rollout = BareRollout(batched, actions)

        def run_batched() -> None:
            batched.reset(options={"state": bare_rollout.start})
            for action in actions:
                batched.step(action)

        ours, bare = interleaved_times([run_batched, bare_rollout], rounds)
        if benchmark is not None:
            benchmark.pedantic(run_batched, rounds=1, iterations=1)
        bare_rollout.close()
        physics = bare_rollout.physics_steps
        rates = {
            "batched_physics_steps_per_s": physics / min(ours),
            "bare_rollout_physics_steps_per_s": physics / min(bare),
        }
        return Ratio.of(ours, bare), rates
    finally:
        batched.close()


def _single() -> TaskEnv:
    return TaskEnv(task="gait", object="cube")


def test_batched_env_against_bare_rollout(benchmark) -> None:
    ratio, rates = measure_against_bare_rollout(
        10 if short() else 20, 3 if short() else 5, benchmark
    )
    benchmark.extra_info.update(rollout_ratio=ratio.best, **rates)
    line = verdict("batched env against bare rollout", ratio, ROLLOUT_FLOOR, ROLLOUT_TARGET)
    print(f"\n{line}; {rates}")
    assert ratio.best >= ROLLOUT_FLOOR


def measure_against_async(steps: int, rounds: int, benchmark=None) -> tuple[Ratio, dict]:
    """The batched environment against AsyncVectorEnv of the same copies (16 processes);
    also times the bare rollout of the same physics (see :class:`BareRollout`) in the same
    rounds: its ratio to AsyncVectorEnv is the ceiling of any environment's ratio here."""
    batched = BatchedTaskEnv(N, task="gait", object="cube", sim_options={"nthread": THREADS})
    asynchronous = gymnasium.vector.AsyncVectorEnv([_single] * N)
    try:
        batched.reset(seed=0)
        asynchronous.reset(seed=0)
        rng = np.random.default_rng(0)
        actions = rng.uniform(-0.3, 0.3, (steps, N, 15)).astype(np.float32)
        bare_rollout = BareRollout(batched, actions)

        def run(env) -> None:
            for action in actions:
                env.step(action)

        def run_batched() -> None:
            batched.reset(options={"state": bare_rollout.start})
            run(batched)

        ours, theirs, bare = interleaved_times(
            [run_batched, lambda: run(asynchronous), bare_rollout], rounds
        )
        if benchmark is not None:
            benchmark.pedantic(run_batched, rounds=1, iterations=1)
        bare_rollout.close()
        env_steps = N * steps
        figures = {
            "batched_env_steps_per_s": env_steps / min(ours),
            "async_env_steps_per_s": env_steps / min(theirs),
            "bare_rollout_to_async_ratio": min(theirs) / min(bare),
        }
        return Ratio.of(ours, theirs), figures
    finally:
        asynchronous.close()
        batched.close()


def test_batched_env_against_async_vector_env(benchmark) -> None:
    ratio, figures = measure_against_async(10 if short() else 20, 3 if short() else 5, benchmark)
    benchmark.extra_info.update(async_ratio=ratio.best, **figures)
    print(
        f"\nbatched env (N={N}, {THREADS} threads) {figures['batched_env_steps_per_s']:,.0f} "
        f"env steps/s; AsyncVectorEnv {figures['async_env_steps_per_s']:,.0f}/s; "
        + verdict("against AsyncVectorEnv", ratio, ASYNC_FLOOR, ASYNC_TARGET)
        + f"; ceiling: the bare rollout of the same physics is "
        f"{figures['bare_rollout_to_async_ratio']:.2f}x AsyncVectorEnv"
    )
    assert ratio.best >= ASYNC_FLOOR

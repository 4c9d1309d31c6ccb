"""The MuJoCo backend's batched step against a bare ``mujoco.rollout`` of the same work."""

from __future__ import annotations

import mujoco
import mujoco.rollout
import numpy as np

from benchmarks.conftest import interleaved_best
from rxr_bench.build import build_simulator
from rxr_bench.plugins import get_registry

BATCH, PERIODS, THREADS = 16, 10, 2
FLOOR = 0.9


def test_mujoco_batched_step_keeps_up_with_bare_rollout(benchmark) -> None:
    sim = build_simulator(get_registry(), "mujoco", "U", options={"nthread": THREADS})
    try:
        states = np.repeat(sim.initial_state()[None], BATCH, axis=0)
        rng = np.random.default_rng(0)
        targets = sim.readout(states).setpoint[:, None] + rng.normal(0, 0.1, (BATCH, PERIODS, 15))
        targets = np.clip(targets, sim.hand.joint_ranges[:, 0], sim.hand.joint_ranges[:, 1])
        # The bare baseline: the same compiled model, batch, controls and thread count.
        pool = mujoco.rollout.Rollout(nthread=THREADS)
        datas = [mujoco.MjData(sim.model) for _ in range(THREADS)]
        initial = states[:, : sim.n_full].copy()
        control = np.repeat(targets, sim.hand.substeps, axis=1)
        ours, bare = interleaved_best(
            lambda: sim.step(states, targets),
            lambda: pool.rollout(sim.model, datas, initial, control),
        )
        pool.close()
        steps = BATCH * PERIODS * sim.hand.substeps
        ratio = bare / ours
        benchmark.extra_info.update(
            ours_steps_per_s=steps / ours, bare_steps_per_s=steps / bare, ratio=ratio
        )
        print(
            f"\nmujoco batched step {steps / ours:,.0f} physics steps/s, bare rollout "
            f"{steps / bare:,.0f}/s: ratio {ratio:.3f} (floor {FLOOR})"
        )
        benchmark.pedantic(sim.step, args=(states, targets), rounds=3, iterations=1)
        assert ratio >= FLOOR
    finally:
        sim.close()

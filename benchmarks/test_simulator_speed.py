"""The MuJoCo backend's batched step against a bare ``mujoco.rollout`` of the same physics.

The hot path (environments and G-RRT step one control period per call) is measured against a
bare rollout call that does exactly the same physics: the same compiled model, batch,
controls, thread count and zero initial solver warm start. The floor applies to it.

A multi-period step is also printed against one continuous bare rollout: the backend starts
every control period from a zero warm start, so that states are exact at period boundaries
(a restored state continues bit for bit); that costs a few per cent, shown, not asserted.
"""

from __future__ import annotations

import mujoco
import mujoco.rollout
import numpy as np

from benchmarks.conftest import Ratio, interleaved_best, interleaved_times, short, verdict
from rxr_bench.build import build_simulator
from rxr_bench.plugins import get_registry

BATCH, PERIODS, THREADS = 16, 10, 2
FLOOR, TARGET = 0.75, 0.9
"""The simulator issue asks for 0.9 of a bare rollout. Short mode (CI), three runs: best
0.96-1.01 (rounds 0.93-1.22); the floor is 0.78 of the lowest best."""


def measure(rounds: int, benchmark=None) -> tuple[Ratio, dict[str, float]]:
    """One control period of the backend's batched step against the bare rollout of the same
    physics (the floor's ratio), and ten periods against one continuous rollout (printed)."""
    sim = build_simulator(get_registry(), "mujoco", "U", options={"nthread": THREADS})
    pool = mujoco.rollout.Rollout(nthread=THREADS)
    try:
        states = np.repeat(sim.initial_state()[None], BATCH, axis=0)
        rng = np.random.default_rng(0)
        targets = sim.readout(states).setpoint[:, None] + rng.normal(0, 0.1, (BATCH, PERIODS, 15))
        targets = np.clip(targets, sim.hand.joint_ranges[:, 0], sim.hand.joint_ranges[:, 1])
        datas = [mujoco.MjData(sim.model) for _ in range(THREADS)]
        initial = np.ascontiguousarray(states[:, : sim.n_full])
        n = sim.hand.substeps
        one_period = np.repeat(targets[:, :1], n, axis=1)
        zeros = np.zeros((BATCH, sim.model.nv))
        ours, bare = interleaved_times(
            [lambda: sim.step(states, targets[:, :1]),
             lambda: pool.rollout(sim.model, datas, initial, one_period, initial_warmstart=zeros)],
            rounds,
        )  # fmt: skip
        steps = BATCH * n
        control = np.repeat(targets, n, axis=1)
        many, continuous = interleaved_best(
            lambda: sim.step(states, targets),
            lambda: pool.rollout(sim.model, datas, initial, control),
            rounds=max(3, rounds // 2),
        )
        if benchmark is not None:
            benchmark.pedantic(sim.step, args=(states, targets), rounds=3, iterations=1)
        return Ratio.of(ours, bare), {
            "ours_steps_per_s": steps / min(ours), "bare_steps_per_s": steps / min(bare),
            "multi_period_ratio": continuous / many,
        }  # fmt: skip
    finally:
        pool.close()
        sim.close()


def test_mujoco_batched_step_keeps_up_with_bare_rollout(benchmark) -> None:
    ratio, figures = measure(5 if short() else 15, benchmark)
    benchmark.extra_info.update(ratio=ratio.best, **figures)
    print(
        f"\nmujoco step, one period: {figures['ours_steps_per_s']:,.0f} physics steps/s, bare "
        f"rollout {figures['bare_steps_per_s']:,.0f}/s: "
        f"{verdict('one period', ratio, FLOOR, TARGET)}; {PERIODS} periods against one "
        f"continuous rollout: ratio {figures['multi_period_ratio']:.3f}"
    )
    assert ratio.best >= FLOOR

"""G-RRT growth against the bare physics it runs, and (full mode) the fast G-RRT against the
literal Alg. 1 on the same seed and simulator (K_max = 16)."""

from __future__ import annotations

import time

import mujoco
import mujoco.rollout
import numpy as np

from benchmarks.conftest import Ratio, interleaved_times, short, verdict
from rxr_bench.build import build_simulator
from rxr_bench.plugins import get_registry
from rxr_bench.tree.grrt import Grower, TreeParams

NODES = 4 if short() else 8
THREADS = 2
PHYSICS_FLOOR = 0.6
"""Growth against the bare physics it runs. Short mode (CI), three runs: best 0.81-0.98
(rounds 0.78-0.98); 0.75 of the lowest best."""
LITERAL_TARGET = 5.0
"""The G-RRT issue asks for 5x the literal Alg. 1; measured x6.7-7.3 quiet, x4.2 in short mode
with both cores busy. Printed in full mode, not asserted: both modes run the same
``sim.step`` and stability check, so a slowdown there would not move this ratio."""
PARAMS = TreeParams(space="gait", kmax=16, seed=11)


class BarePhysics:
    """The physics a growth ran, as bare ``mujoco.rollout`` calls of the same batch sizes and
    lengths from the grasp under its own setpoints: what growth would cost with nothing but
    physics (no expansion, no readout, no stability bookkeeping)."""

    def __init__(self, sim, calls: list[tuple[int, int]]) -> None:
        self.model, self.calls = sim.model, calls
        start = sim.initial_state()
        self.initial = np.ascontiguousarray(start[: sim.n_full])
        setpoint = sim.readout(start[None]).setpoint[0]
        self.control = setpoint + sim._offsets  # what the actuators receive at the grasp
        self.substeps = sim.hand.substeps
        self.pool = mujoco.rollout.Rollout(nthread=THREADS)
        self.datas = [mujoco.MjData(sim.model) for _ in range(THREADS)]

    def __call__(self) -> None:
        for batch, periods in self.calls:
            initial = np.repeat(self.initial[None], batch, axis=0)
            control = np.broadcast_to(self.control, (batch, periods * self.substeps,
                                                     len(self.control))).copy()  # fmt: skip
            self.pool.rollout(self.model, self.datas, initial, control)

    def close(self) -> None:
        self.pool.close()


def measure_against_physics(rounds: int, benchmark=None) -> tuple[Ratio, dict[str, float]]:
    sim = build_simulator(get_registry(), "mujoco", "cube", options={"nthread": THREADS})
    calls: list[tuple[int, int]] = []
    step = sim.step

    def counting_step(states, targets, *args, **kwargs):
        calls.append((int(targets.shape[0]), int(targets.shape[1])))
        return step(states, targets, *args, **kwargs)

    try:
        sim.step = counting_step  # record the calls of one growth (the real step)
        Grower(sim, PARAMS, "fast").grow(NODES + 1)
        del sim.step
        bare = BarePhysics(sim, list(calls))

        def grow() -> None:
            Grower(sim, PARAMS, "fast").grow(NODES + 1)

        ours, physics = interleaved_times([grow, bare], rounds)
        if benchmark is not None:
            benchmark.pedantic(grow, rounds=1, iterations=1)
        bare.close()
        steps = sum(b * p for b, p in calls) * sim.hand.substeps
        return Ratio.of(ours, physics), {
            "nodes_per_s": NODES / min(ours), "physics_steps": steps,
            "bare_physics_s": min(physics), "growth_s": min(ours),
        }  # fmt: skip
    finally:
        sim.close()


def _rate(sim, mode: str) -> tuple[float, object]:
    started = time.perf_counter()
    tree, _, _ = Grower(sim, PARAMS, mode).grow(NODES + 1)
    return NODES / (time.perf_counter() - started), tree


def test_grrt_growth_against_its_bare_physics(benchmark) -> None:
    ratio, figures = measure_against_physics(2 if short() else 3, benchmark)
    benchmark.extra_info.update(ratio=ratio.best, **figures)
    line = verdict("growth against its bare physics", ratio, PHYSICS_FLOOR)
    print(f"\nG-RRT at K_max=16, {figures['nodes_per_s']:.1f} nodes/s: {line}")
    if not short():
        sim = build_simulator(get_registry(), "mujoco", "cube", options={"nthread": THREADS})
        try:
            fast, fast_tree = _rate(sim, "fast")
            literal, literal_tree = _rate(sim, "literal")
            assert fast_tree.same_nodes(literal_tree)
        finally:
            sim.close()
        print(
            f"fast {fast:.1f} nodes/s, literal Alg. 1 {literal:.2f} nodes/s: "
            + verdict("fast against literal (not asserted)", fast / literal, 0, LITERAL_TARGET)
        )
    assert ratio.best >= PHYSICS_FLOOR

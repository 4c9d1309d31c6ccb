"""Fast G-RRT against the literal Alg. 1, on the same seed and simulator (K_max = 16)."""

from __future__ import annotations

import time

from benchmarks.conftest import short, verdict
from rxr_bench.build import build_simulator
from rxr_bench.plugins import get_registry
from rxr_bench.tree.grrt import Grower, TreeParams

NODES = 4 if short() else 8
LITERAL_FLOOR, LITERAL_TARGET = 3.0, 5.0
"""The G-RRT issue asks for 5x the literal Alg. 1; measured x6.7-7.3 quiet, x4.2 in short mode
with both cores busy."""


def _rate(sim, params: TreeParams, mode: str) -> tuple[float, object]:
    best = float("inf")
    tree = None
    for _ in range(1 if short() else 2):
        started = time.perf_counter()
        tree, _, _ = Grower(sim, params, mode).grow(NODES + 1)
        best = min(best, time.perf_counter() - started)
    return NODES / best, tree


def test_fast_grrt_against_literal_alg1(benchmark) -> None:
    sim = build_simulator(get_registry(), "mujoco", "cube", options={"nthread": 2})
    params = TreeParams(space="gait", kmax=16, seed=11)
    try:
        fast, fast_tree = _rate(sim, params, "fast")
        literal, literal_tree = _rate(sim, params, "literal")
        early, _ = _rate(sim, params, "literal_early_exit")
        assert fast_tree.same_nodes(literal_tree)
        benchmark.extra_info.update(
            fast_nodes_per_s=fast,
            literal_nodes_per_s=literal,
            literal_early_exit_nodes_per_s=early,
            speedup_over_literal=fast / literal,
            speedup_over_literal_early_exit=fast / early,
        )
        print(
            f"\nG-RRT at K_max=16: fast {fast:.1f} nodes/s, literal {literal:.2f} nodes/s "
            f"({verdict('fast against literal', fast / literal, LITERAL_FLOOR, LITERAL_TARGET)}), "
            "literal with early drop exit "
            f"{early:.2f} nodes/s (x{fast / early:.1f})"
        )
        benchmark.pedantic(lambda: Grower(sim, params, "fast").grow(3), rounds=1, iterations=1)
        assert fast / literal >= LITERAL_FLOOR
    finally:
        sim.close()

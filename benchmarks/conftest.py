"""Speed benchmarks. Each measures its baseline in the same run, interleaved with the code
under test, and asserts a floor on the ratio, never an absolute time: this machine and CI
runners are shared and noisy.

``RXR_BENCH_SHORT=1`` runs every benchmark in its short mode (fewer rounds and steps), as CI
does; floors are the same. A floor guards against regressions and sits below the ratio
measured here, with room for noise; where an issue asks for more (a *target*), the benchmark
prints the target and whether it is met, without failing on it.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable


def short() -> bool:
    """Short mode (CI): ``RXR_BENCH_SHORT=1``."""
    return os.environ.get("RXR_BENCH_SHORT", "") not in ("", "0")


def interleaved_best(
    subject: Callable[[], object], baseline: Callable[[], object], rounds: int = 9
) -> tuple[float, float]:
    """Best wall time of each over ``rounds`` alternating runs (after one warm-up each)."""
    best_subject, best_baseline = interleaved_bests([subject, baseline], rounds)
    return best_subject, best_baseline


def interleaved_bests(functions: list[Callable[[], object]], rounds: int = 9) -> list[float]:
    """Best wall time of each function over ``rounds`` rounds that run each in turn (after
    one warm-up each), so a load on the machine falls on all of them alike."""
    for function in functions:
        function()
    best = [float("inf")] * len(functions)
    for _ in range(rounds):
        for i, function in enumerate(functions):
            started = time.perf_counter()
            function()
            best[i] = min(best[i], time.perf_counter() - started)
    return best


def verdict(name: str, ratio: float, floor: float, target: float | None = None) -> str:
    """One printed line per ratio: its floor, and its target where an issue sets one."""
    line = f"{name}: ratio {ratio:.3f} (floor {floor}"
    if target is not None:
        line += f"; target {target}: {'met' if ratio >= target else 'NOT met'}"
    return line + ")"

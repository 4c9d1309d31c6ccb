"""Speed benchmarks. Each measures its baseline in the same run, interleaved with the code
under test, and asserts a floor on the ratio, never an absolute time: this machine and CI
runners are shared and noisy."""

from __future__ import annotations

import time
from collections.abc import Callable


def interleaved_best(
    subject: Callable[[], object], baseline: Callable[[], object], rounds: int = 9
) -> tuple[float, float]:
    """Best wall time of each over ``rounds`` alternating runs (after one warm-up each)."""
    subject()
    baseline()
    best_subject = best_baseline = float("inf")
    for _ in range(rounds):
        started = time.perf_counter()
        subject()
        best_subject = min(best_subject, time.perf_counter() - started)
        started = time.perf_counter()
        baseline()
        best_baseline = min(best_baseline, time.perf_counter() - started)
    return best_subject, best_baseline

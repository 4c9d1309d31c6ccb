"""Speed benchmarks. Each measures its baseline in the same run, interleaved with the code
under test, and asserts a floor on the ratio, never an absolute time: this machine and CI
runners are shared and noisy.

``RXR_BENCH_SHORT=1`` runs every benchmark in its short mode (fewer rounds and steps), as CI
does; floors are the same. A floor guards against regressions: it sits within about 25 % of
the ratio CI measures in short mode (each benchmark prints the rounds' spread beside it, and
its floor's comment gives the spread it was set from), and a guard test in
tests/test_benchmark_guards.py shows that slowing the measured hot path on purpose fails it.
Every baseline is independent of the path it measures (a bare engine call, plain torch,
another library), so a slowdown in that path cannot hide in the baseline. Where an issue asks
for more (a *target*), the benchmark prints the target and whether it is met, without failing
on it. What pytest-benchmark times and stores in its JSON is the code under test itself.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass


def short() -> bool:
    """Short mode (CI): ``RXR_BENCH_SHORT=1``."""
    return os.environ.get("RXR_BENCH_SHORT", "") not in ("", "0")


def interleaved_times(functions: list[Callable[[], object]], rounds: int) -> list[list[float]]:
    """Wall times of each function in each of ``rounds`` rounds that run each in turn (after
    one warm-up each), so a load on the machine falls on all of them alike."""
    for function in functions:
        function()
    times: list[list[float]] = [[] for _ in functions]
    for _ in range(rounds):
        for i, function in enumerate(functions):
            started = time.perf_counter()
            function()
            times[i].append(time.perf_counter() - started)
    return times


def interleaved_best(
    subject: Callable[[], object], baseline: Callable[[], object], rounds: int = 9
) -> tuple[float, float]:
    """Best wall time of each over ``rounds`` alternating runs (after one warm-up each)."""
    subject_times, baseline_times = interleaved_times([subject, baseline], rounds)
    return min(subject_times), min(baseline_times)


@dataclass(frozen=True)
class Ratio:
    """A speed ratio (higher: the code under test is faster): best of rounds, and the spread
    of the round-by-round ratios, which the floors are set against."""

    best: float
    low: float
    high: float

    @classmethod
    def of(cls, subject: list[float], baseline: list[float]) -> Ratio:
        """From wall times per round: baseline time over subject time."""
        rounds = [b / s for s, b in zip(subject, baseline, strict=True)]
        return cls(min(baseline) / min(subject), min(rounds), max(rounds))

    @classmethod
    def of_rates(cls, subject: list[float], baseline: list[float]) -> Ratio:
        """From rates per round (steps/s): subject rate over baseline rate."""
        rounds = [s / b for s, b in zip(subject, baseline, strict=True)]
        return cls(max(subject) / max(baseline), min(rounds), max(rounds))

    def __float__(self) -> float:
        return self.best

    def spread(self) -> str:
        return f"rounds {self.low:.3f}-{self.high:.3f}"


def verdict(name: str, ratio: float | Ratio, floor: float, target: float | None = None) -> str:
    """One printed line per ratio: its value, the rounds' spread, its floor, and its target
    where an issue sets one."""
    value = float(ratio)
    line = f"{name}: ratio {value:.3f}"
    if isinstance(ratio, Ratio):
        line += f" ({ratio.spread()})"
    line += f" (floor {floor}"
    if target is not None:
        line += f"; target {target}: {'met' if value >= target else 'NOT met'}"
    return line + ")"

"""Does IPT speed convergence? Steps each run's training return takes to reach a reference level.

The reference is the baseline runs' final training return: the mean, over the baseline run
directories, of each one's last WINDOW iterations of ``curve.csv`` (the stochastic policy's
mean episode return on its own training resets). For every run (baseline and candidate) it
prints its own first and final return (first and last WINDOW iterations) and the first step
at which its return, averaged over WINDOW iterations, reaches the reference ("never" when it
does not).

python docs/measurements/convergence.py --baseline RUN... --candidate RUN...
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

WINDOW = 10
"""Iterations averaged (10 x 2,048 steps at the small budget: about 20k steps)."""


def curve(directory: Path) -> tuple[np.ndarray, np.ndarray]:
    with open(directory / "curve.csv", newline="") as handle:
        rows = [r for r in csv.DictReader(handle) if r["mean_return"] not in ("", "nan")]
    steps = np.array([float(r["steps"]) for r in rows])
    returns = np.array([float(r["mean_return"]) for r in rows])
    return steps, returns


def smoothed(returns: np.ndarray) -> np.ndarray:
    """Trailing mean over WINDOW iterations (defined from the WINDOW-th on)."""
    sums = np.cumsum(np.insert(returns, 0, 0.0))
    return (sums[WINDOW:] - sums[:-WINDOW]) / WINDOW


def steps_to_reach(directory: Path, level: float) -> float | None:
    steps, returns = curve(directory)
    means = smoothed(returns)
    reached = np.flatnonzero(means >= level)
    return float(steps[WINDOW - 1 + reached[0]]) if len(reached) else None


def final(directory: Path) -> float:
    return float(curve(directory)[1][-WINDOW:].mean())


def first(directory: Path) -> float:
    return float(curve(directory)[1][:WINDOW].mean())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", nargs="+", type=Path, required=True)
    parser.add_argument("--candidate", nargs="+", type=Path, required=True)
    args = parser.parse_args()
    level = float(np.mean([final(d) for d in args.baseline]))
    print(f"reference: the baseline's final training return {level:.2f} "
          f"(mean of {len(args.baseline)} runs' last {WINDOW} iterations)")  # fmt: skip
    for group, runs in (("baseline", args.baseline), ("candidate", args.candidate)):
        for directory in runs:
            reach = steps_to_reach(directory, level)
            text = "never" if reach is None else f"{reach:,.0f}"
            print(
                f"{group:9s} {directory.name:28s} first {first(directory):7.2f}  "
                f"final {final(directory):7.2f}  reaches at {text}"
            )


if __name__ == "__main__":
    main()

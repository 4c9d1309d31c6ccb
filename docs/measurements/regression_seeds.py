"""The learning regression test's run (tests/test_learning_regression.py) for other seeds and
PPO settings: the figures its docstring quotes.

For each seed: 40,960 PPO steps from the fixed grasp (``fi``), then the trained actor, the
untrained one and ``hold`` from the ten placed start grasps for 10 s (deterministic). Prints
the trained actor's median rotation, how many trials turn more than 0.3 rad, its drops, the
largest rotation of the untrained actor and of ``hold``, and how much the last fifth of
training episodes returned above the first fifth.

python docs/measurements/regression_seeds.py SEED [SEED ...] [--ppo KEY=VALUE ...]
    (run from the repository root; the test itself uses seed 0 and pose_penalty=0)
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

from rxr_bench.training.ppo_config import ppo_config, ppo_overrides

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the repository, for tests/
from tests.test_learning_regression import short_run


def one_seed(seed: int, overrides: dict) -> str:
    run = short_run(seed, ppo_config(overrides), Path(tempfile.mkdtemp()) / "checkpoint.pt")
    fifth = max(1, len(run.returns) // 5)
    rise = np.mean(run.returns[-fifth:]) - np.mean(run.returns[:fifth])
    return (f"seed {seed}: median {np.median(run.trained):.2f} rad, "
            f"{(run.trained > 0.3).sum()} of 10 above 0.3 rad, {int(run.dropped.sum())} "
            f"dropped; untrained at most {abs(run.untrained).max():.3f}, hold at most "
            f"{abs(run.held).max():.3f}; return rise {rise:.1f}")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("seeds", type=int, nargs="+")
    parser.add_argument("--ppo", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    overrides = ppo_overrides(args.ppo)
    for seed in args.seeds:
        print(one_seed(seed, overrides), flush=True)


if __name__ == "__main__":
    main()

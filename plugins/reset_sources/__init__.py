"""Built-in reset sources: the R×R tree and the paper's baselines."""

from __future__ import annotations

from collections.abc import Callable

from rxr_bench import hookimpl
from rxr_bench.specs import ResetSourceSpec


@hookimpl
def register_reset_sources(register: Callable[[ResetSourceSpec], None]) -> None:
    register(
        ResetSourceSpec(
            name="rxr_tree",
            description="States on the best paths of a G-RRT tree (paper Alg. 1 and 2)",
            factory=None,
        )
    )
    register(
        ResetSourceSpec(
            name="sgs",
            description="Stable grasp sampler: random joints and object orientations, settled",
            factory=None,
        )
    )
    register(
        ResetSourceSpec(
            name="er",
            description="Explored restarts: uniform over states the policy itself visited",
            factory=None,
        )
    )
    register(
        ResetSourceSpec(
            name="fi",
            description="Fixed initialisation: one fixed initial grasp",
            factory=None,
        )
    )
    register(
        ResetSourceSpec(
            name="gc",
            description="Fixed initial grasp with gravity annealed from 0 to -9.81 m/s^2",
            factory=None,
        )
    )

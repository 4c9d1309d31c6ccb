"""Built-in reset sources: the R×R tree and the paper's baselines.

Each factory is called as ``factory(sim, task, seed=..., **options)`` and returns a
:class:`rxr_bench.resets.ResetSource`. Option defaults are the paper's scale; budgets
override them.

Version 2 of ``rxr_tree`` and ``sgs``: every state they hand out holds the object for a
whole episode under constant setpoints (``episode_hold``, :mod:`rxr_bench.tree.holds`);
version 1 handed out states that passed the paper's 2-s check, half of which fell within
10 s on the U.
"""

from __future__ import annotations

from collections.abc import Callable

from rxr_bench import hookimpl
from rxr_bench.specs import Option, ResetSourceSpec

_EPISODE_HOLD = Option(
    "episode_hold",
    bool,
    True,
    "hand out only states that hold a whole episode (false: the paper's 2-s check alone)",
)
_TREE_OPTIONS = (
    Option("nodes", int, 100_000, "tree size (paper: 10^5)"),
    Option("reset_nodes", int, 20_000, "nodes taken from the best paths (paper: 2x10^4)"),
    Option("kmax", int, 16, "random actions tried per expansion (K_max)"),
    Option("batch", int, 1, "expansions drawn together, stepped and held in one call (GPU)"),
    Option("alpha", float, 0.15, "action noise standard deviation (rad)"),
    Option("tree_seed", int, 0, "seed of the tree's growth"),
    Option("speed_limit", float, 0.0, "stricter check: object speed limit after the hold (m/s)"),
    Option("min_tips", int, 2, "fingertips touching the object at every node"),
    _EPISODE_HOLD,
    Option("trees", int, 1, "trees grown, seeds tree_seed, tree_seed + 1, ...; they share nodes"),
    Option("grasp_share", float, 0.0, "share of resets drawn from an sgs pool instead (0..1)"),
    Option("pool", int, 256, "sgs grasps in that pool (with grasp_share > 0)"),
    Option(
        "few_tips_share",
        float,
        0.0,
        "share of the tree's resets drawn from its states touching with 3 fingertips or fewer",
    ),
)


@hookimpl
def register_reset_sources(register: Callable[[ResetSourceSpec], None]) -> None:
    register(
        ResetSourceSpec(
            name="rxr_tree",
            description="States on the best paths of a G-RRT tree (paper Alg. 1 and 2)",
            factory="rxr_bench_plugins.reset_sources.tree_source:TreeResets",
            options=_TREE_OPTIONS,
            version="2",
        )
    )
    register(
        ResetSourceSpec(
            name="sgs",
            description="Stable grasp sampler: random joints and object orientations, settled",
            factory="rxr_bench_plugins.reset_sources.sgs:StableGraspSampler",
            options=(
                Option("pool", int, 256, "stable grasps to collect"),
                _EPISODE_HOLD,
                Option("roll_noise", float, 0.2, "each finger's closing roll within +-this (rad)"),
            ),
            version="2",
        )
    )
    register(
        ResetSourceSpec(
            name="er",
            description="Explored restarts: uniform over states the policy itself visited",
            factory="rxr_bench_plugins.reset_sources.explored:ExploredRestarts",
            options=(Option("capacity", int, 100_000, "visited states kept (reservoir)"),),
        )
    )
    register(
        ResetSourceSpec(
            name="fi",
            description="Fixed initialisation: one fixed initial grasp",
            factory="rxr_bench_plugins.reset_sources.fixed:FixedInit",
        )
    )
    register(
        ResetSourceSpec(
            name="gc",
            description="Fixed initial grasp with gravity annealed from 0 to -9.81 m/s^2",
            factory="rxr_bench_plugins.reset_sources.fixed:GravityCurriculum",
            options=(
                Option("anneal_steps", int, 50_000_000, "steps to full gravity (paper: 50M)"),
            ),
        )
    )

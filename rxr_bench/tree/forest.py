"""Several trees of consecutive seeds sharing a node budget, with their task paths: the
training trees behind ``rxr_tree``'s resets and IPT's demonstrations (budget ``tree_count``)."""

from __future__ import annotations

from dataclasses import dataclass, replace

from rxr_bench.simulator import Simulator
from rxr_bench.tree.cache import TreeResult, grow_or_load
from rxr_bench.tree.grrt import TreeParams
from rxr_bench.tree.paths import PathSet, extract
from rxr_bench.tree.store import TreeStore


@dataclass(frozen=True)
class GrownTree:
    params: TreeParams
    result: TreeResult
    paths: PathSet
    """The task's paths, about ``reset_nodes / count`` distinct nodes."""


def grow_forest(
    sim: Simulator,
    params: TreeParams,
    task: str,
    nodes: int,
    reset_nodes: int,
    count: int = 1,
    store: TreeStore | None = None,
    progress: bool = False,
) -> list[GrownTree]:
    """``count`` trees of seeds ``params.seed``, ``params.seed + 1``, ..., each of
    ``nodes // count`` nodes with the task's paths through ``reset_nodes // count`` of them
    (one tree: exactly ``params``, ``nodes`` and ``reset_nodes``)."""
    if count < 1:
        raise ValueError(f"a forest needs at least 1 tree, got {count}")
    grown = []
    for index in range(count):
        tree_params = replace(params, seed=params.seed + index)
        result = grow_or_load(sim, tree_params, max(1, nodes // count), store, progress)
        paths = extract(result.tree, task, max(1, reset_nodes // count), seed=tree_params.seed)
        grown.append(GrownTree(tree_params, result, paths))
    return grown

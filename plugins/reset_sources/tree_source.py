"""``rxr_tree``: resets drawn uniformly from the best paths of a G-RRT tree (paper Alg. 2).

The tree grows under the paper's 2-s check; of the nodes on the selected paths, those that do
not hold the object for a whole episode under constant setpoints are left out
(``episode_hold``, the default; :mod:`rxr_bench.tree.holds`)."""

from __future__ import annotations

import numpy as np

from rxr_bench.envs import load_task
from rxr_bench.resets import ResetSource, episode_check
from rxr_bench.simulator import Simulator
from rxr_bench.tree.cache import TreeResult, grow_or_load
from rxr_bench.tree.grrt import TreeParams
from rxr_bench.tree.holds import node_holds
from rxr_bench.tree.paths import PathSet, extract
from rxr_bench.tree.space import space_for_task
from rxr_bench.tree.store import TreeStore


class TreeResets(ResetSource):
    name = "rxr_tree"

    def __init__(
        self,
        sim: Simulator,
        task: str,
        seed: int = 0,
        nodes: int = 100_000,
        reset_nodes: int = 20_000,
        kmax: int = 16,
        alpha: float = 0.15,
        tree_seed: int = 0,
        speed_limit: float = 0.0,
        min_tips: int = 2,
        episode_hold: bool = True,
        trees: int = 1,
        progress: bool = False,
        store: TreeStore | None = None,
    ) -> None:
        super().__init__(sim, task, seed)
        if trees < 1:
            raise ValueError(f"rxr_tree needs at least 1 tree, got {trees}")
        self.trees: list[tuple[TreeParams, TreeResult, PathSet, np.ndarray]] = []
        """(parameters, tree, selected paths, nodes kept) of each tree grown."""
        for index in range(trees):
            params = TreeParams(
                space=space_for_task(task),
                kmax=kmax,
                alpha=alpha,
                seed=tree_seed + index,
                speed_limit=speed_limit if speed_limit > 0 else None,
                min_tips=min_tips,
            )
            result = grow_or_load(sim, params, max(1, nodes // trees), store, progress)
            paths = extract(result.tree, task, max(1, reset_nodes // trees), seed=params.seed)
            kept = paths.nodes
            if episode_hold:
                check = episode_check(load_task(task), sim)
                holds = node_holds(sim, result.tree, result.key, kept, check, store, progress)
                kept = kept[holds]
            self.trees.append((params, result, paths, kept))
        self.params, self.result, self.paths, self.nodes = self.trees[0]
        self.path_nodes = sum(len(paths.nodes) for _, _, paths, _ in self.trees)
        """Distinct nodes on the selected paths, before the episode check."""
        self.reset_states = np.concatenate(
            [result.tree.states[kept] for _, result, _, kept in self.trees]
        )
        if not len(self.reset_states):
            raise RuntimeError(
                f"no state on the selected paths of the {sim.geometry.name} tree holds "
                "the object for a whole episode"
            )

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return self.reset_states[rng.integers(0, len(self.reset_states), size=n)]

    def states(self) -> np.ndarray:
        return self.reset_states

"""``rxr_tree``: resets drawn uniformly from the best paths of a G-RRT tree (paper Alg. 2)."""

from __future__ import annotations

import numpy as np

from rxr_bench.resets import ResetSource
from rxr_bench.simulator import Simulator
from rxr_bench.tree.cache import TreeResult, grow_or_load
from rxr_bench.tree.grrt import TreeParams
from rxr_bench.tree.paths import PathSet, extract
from rxr_bench.tree.space import space_for_task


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
        progress: bool = False,
    ) -> None:
        super().__init__(sim, task, seed)
        self.params = TreeParams(
            space=space_for_task(task),
            kmax=kmax,
            alpha=alpha,
            seed=tree_seed,
            speed_limit=speed_limit if speed_limit > 0 else None,
            min_tips=min_tips,
        )
        self.result: TreeResult = grow_or_load(sim, self.params, nodes, progress=progress)
        self.paths: PathSet = extract(self.result.tree, task, reset_nodes, seed=tree_seed)
        self.reset_states = self.result.tree.states[self.paths.nodes]

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return self.reset_states[rng.integers(0, len(self.reset_states), size=n)]

    def states(self) -> np.ndarray:
        return self.reset_states

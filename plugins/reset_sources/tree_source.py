"""``rxr_tree``: resets drawn uniformly from the best paths of a G-RRT tree (paper Alg. 2).

The tree grows under the paper's 2-s check; of the nodes on the selected paths, those that do
not hold the object for a whole episode under constant setpoints are left out
(``episode_hold``, the default; :mod:`rxr_bench.tree.holds`).

With ``grasp_share`` above 0, that share of the resets is drawn instead from a pool of
``pool`` settled grasps of the stable grasp sampler (:mod:`.sgs`), the rest from the tree's
paths, each reset independently: a mixture of R×R's states and sgs's, off by default. With
``few_tips_share`` above 0, that share of the resets drawn from the tree comes from its
states that touch the object with at most ``FEW_TIPS`` fingertips (the grasps a pinch starts
from: 0.21 of the main job's reset states, 0.38 of the cube's evaluation states), the rest
uniformly from all of them, as without it (on AJ4's configuration 0.5 held one pinch more
and lost the gait: docs/learning.md, row AN1)."""

from __future__ import annotations

import numpy as np

from rxr_bench.envs import load_task
from rxr_bench.errors import UsageError
from rxr_bench.resets import ResetSource, episode_check
from rxr_bench.simulator import Simulator
from rxr_bench.tree.forest import GrownTree, grow_forest
from rxr_bench.tree.grrt import TreeParams
from rxr_bench.tree.holds import node_holds
from rxr_bench.tree.space import space_for_task
from rxr_bench.tree.store import TreeStore
from rxr_bench_plugins.reset_sources.sgs import StableGraspSampler

FEW_TIPS = 3
"""Most fingertips on the object of a state ``few_tips_share`` draws from."""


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
        batch: int = 1,
        alpha: float = 0.15,
        tree_seed: int = 0,
        speed_limit: float = 0.0,
        min_tips: int = 2,
        episode_hold: bool = True,
        trees: int = 1,
        grasp_share: float = 0.0,
        pool: int = 256,
        few_tips_share: float = 0.0,
        progress: bool = False,
        store: TreeStore | None = None,
    ) -> None:
        super().__init__(sim, task, seed)
        if not 0.0 <= grasp_share <= 1.0:
            raise UsageError(f"rxr_tree grasp_share must be within 0..1, got {grasp_share}")
        if not 0.0 <= few_tips_share <= 1.0:
            raise UsageError(f"rxr_tree few_tips_share must be within 0..1, got {few_tips_share}")
        params = TreeParams(
            space=space_for_task(task),
            kmax=kmax,
            batch=batch,
            alpha=alpha,
            seed=tree_seed,
            speed_limit=speed_limit if speed_limit > 0 else None,
            min_tips=min_tips,
        )
        self.trees: list[GrownTree] = grow_forest(
            sim, params, task, nodes, reset_nodes, trees, store, progress
        )
        """Each tree grown (``trees`` of them, seeds tree_seed, tree_seed + 1, ...)."""
        check = episode_check(load_task(task), sim) if episode_hold else None
        self.kept: list[np.ndarray] = []
        """Per tree, the path nodes the resets are drawn from."""
        for grown in self.trees:
            kept = grown.paths.nodes
            if check is not None:
                holds = node_holds(
                    sim, grown.result.tree, grown.result.key, kept, check, store, progress
                )
                kept = kept[holds]
            self.kept.append(kept)
        first = self.trees[0]  # the one tree of the default, as before several were allowed
        self.params, self.result, self.paths, self.nodes = (
            first.params, first.result, first.paths, self.kept[0]
        )  # fmt: skip
        self.path_nodes = sum(len(grown.paths.nodes) for grown in self.trees)
        """Distinct nodes on the selected paths, before the episode check."""
        self.reset_states = np.concatenate(
            [g.result.tree.states[kept] for g, kept in zip(self.trees, self.kept, strict=True)]
        )
        if not len(self.reset_states):
            raise RuntimeError(
                f"no state on the selected paths of the {sim.geometry.name} tree holds "
                "the object for a whole episode"
            )

        self.few_tips_share = float(few_tips_share)
        self.few_tips = self.reset_states[:0]
        """The reset states touching the object with at most FEW_TIPS fingertips (found only
        with ``few_tips_share`` above 0)."""
        if self.few_tips_share > 0.0:
            tips = sim.readout(self.reset_states).tip_contact.sum(axis=-1)
            self.few_tips = self.reset_states[tips <= FEW_TIPS]
            if not len(self.few_tips):
                raise RuntimeError(
                    f"few_tips_share: no reset state of the {sim.geometry.name} tree touches "
                    f"the object with {FEW_TIPS} fingertips or fewer"
                )

        self.grasp_share = float(grasp_share)
        self.grasps: StableGraspSampler | None = None
        """The sgs pool a ``grasp_share`` of the resets comes from (None when 0)."""
        if self.grasp_share > 0.0:
            self.grasps = StableGraspSampler(sim, task, seed=seed, pool=pool, progress=progress)

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        states = self.reset_states[rng.integers(0, len(self.reset_states), size=n)]
        if self.few_tips_share > 0.0:
            few = rng.random(n) < self.few_tips_share
            states[few] = self.few_tips[rng.integers(0, len(self.few_tips), size=int(few.sum()))]
        if self.grasps is None:
            return states
        from_pool = rng.random(n) < self.grasp_share
        pool = self.grasps.pool
        states[from_pool] = pool[rng.integers(0, len(pool), size=int(from_pool.sum()))]
        return states

    def states(self) -> np.ndarray:
        if self.grasps is None:
            return self.reset_states
        return np.concatenate([self.reset_states, self.grasps.pool])

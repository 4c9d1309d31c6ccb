"""Evaluation reset sets: the fixed states every method is evaluated from.

The paper validates on "reset states from paths extracted from the largest tree". For a task,
object, simulator and budget the suite grows one evaluation tree (``budget.eval_tree_nodes``
nodes, growth seed ``EVAL_TREE_SEED``), extracts the task's paths from it (the most-rotated
paths for gait, paths to the root for g2r, every node for reorient), and draws
``budget.eval_episodes`` of the path nodes (the root excluded) with ``EVAL_SET_SEED``,
together with the goals of goal tasks. Only path nodes that hold the object for a whole
episode under constant setpoints (:func:`rxr_bench.resets.episode_check`) are drawn, so an
evaluation measures the policy, not start states that fall by themselves. Training trees
are grown with other seeds (the ``rxr_tree`` source uses ``tree_seed`` 0), so evaluation
states are never a method's own training resets.

Version 2: states that hold a whole episode (version 1 drew from every path node; 53 % of
the cube's and 69 % of the U's 32 states dropped within 10 s with the setpoints held).

An evaluation set is identified by its version, the evaluation tree's content key and the
SHA-256 of its states and goals; runs evaluated on different sets never share a cell.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from rxr_bench.budgets import Budget
from rxr_bench.resets import episode_check
from rxr_bench.simulator import Simulator
from rxr_bench.task import Task
from rxr_bench.tree.cache import grow_or_load
from rxr_bench.tree.grrt import TreeParams
from rxr_bench.tree.holds import node_holds
from rxr_bench.tree.paths import extract
from rxr_bench.tree.space import space_for_task
from rxr_bench.tree.store import TreeStore

EVAL_SET_VERSION = "2"
EVAL_TREE_SEED = 1_000_003
"""Growth seed of evaluation trees; training trees use small seeds (0 by default)."""
EVAL_SET_SEED = 20_240_601
"""Seed that draws the evaluation states from the paths, and the goals."""
EVAL_PATH_SHARE = 0.2
"""Share of the evaluation tree's nodes the extracted paths hold (the paper's reset share,
2x10^4 of 10^5)."""


@dataclass(frozen=True)
class EvalSet:
    task: str
    object: str
    simulator: str
    states: np.ndarray
    goals: np.ndarray
    tree_key: str
    tree_nodes: int
    candidates: int = 0
    """Path nodes that held a whole episode (what the states were drawn from)."""
    path_nodes: int = 0
    """Path nodes before the episode check."""
    hold_check: str = ""
    version: str = EVAL_SET_VERSION

    def __len__(self) -> int:
        return len(self.states)

    @property
    def digest(self) -> str:
        sha = hashlib.sha256()
        sha.update(np.ascontiguousarray(self.states, dtype=np.float64).tobytes())
        sha.update(np.ascontiguousarray(self.goals, dtype=np.float64).tobytes())
        return sha.hexdigest()[:16]

    def describe(self) -> dict[str, object]:
        """What identifies the set, as recorded with every evaluation."""
        return {
            "version": self.version,
            "task": self.task,
            "object": self.object,
            "simulator": self.simulator,
            "episodes": len(self),
            "tree_key": self.tree_key,
            "tree_nodes": self.tree_nodes,
            "tree_seed": EVAL_TREE_SEED,
            "hold_check": self.hold_check,
            "candidates": self.candidates,
            "path_nodes": self.path_nodes,
            "digest": self.digest,
        }


def build_eval_set(
    sim: Simulator,
    task: Task,
    object_name: str,
    budget: Budget,
    store: TreeStore | None = None,
    progress: bool = False,
) -> EvalSet:
    """The evaluation set for ``task`` on ``sim``'s object under ``budget`` (grown once,
    then loaded from the tree cache)."""
    params = TreeParams(space=space_for_task(task.name), kmax=budget.kmax, seed=EVAL_TREE_SEED)
    result = grow_or_load(sim, params, budget.eval_tree_nodes, store, progress=progress)
    tree = result.tree
    paths = extract(tree, task.name, max(1, round(EVAL_PATH_SHARE * len(tree))), EVAL_SET_SEED)
    path_nodes = paths.nodes[paths.nodes != 0] if len(paths.nodes) > 1 else paths.nodes
    check = episode_check(task, sim)
    holds = node_holds(sim, tree, result.key, path_nodes, check, store, progress)
    candidates = path_nodes[holds]
    if len(candidates) == 0:
        raise RuntimeError(
            f"no evaluation-tree state of {object_name} holds the object for {check.seconds:g} s"
        )
    rng = np.random.default_rng(EVAL_SET_SEED)
    count = budget.eval_episodes
    chosen = rng.choice(candidates, size=count, replace=count > len(candidates))
    root_quat = sim.object_pose(sim.initial_state())[1]
    goals = task.goal_for(root_quat, rng, count)
    return EvalSet(
        task=task.name,
        object=object_name,
        simulator=sim.name,
        states=tree.states[np.sort(chosen)].copy(),
        goals=np.asarray(goals, dtype=float),
        tree_key=result.key,
        tree_nodes=len(tree),
        candidates=len(candidates),
        path_nodes=len(path_nodes),
        hold_check=check.tag,
    )

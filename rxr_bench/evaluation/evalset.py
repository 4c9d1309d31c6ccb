"""Evaluation reset sets: the fixed states every method is evaluated from.

The paper validates on "reset states from paths extracted from the largest tree". For a task,
object, simulator and budget the suite grows ``budget.eval_tree_count`` evaluation trees
(growth seeds ``EVAL_TREE_SEED``, ``EVAL_TREE_SEED + 1``, ..., sharing
``budget.eval_tree_nodes`` nodes), extracts the task's paths from each (the most-rotated
paths for gait, paths to the root for g2r, every node for reorient), and draws
``budget.eval_episodes`` of the path nodes (the root excluded) with ``EVAL_SET_SEED``, an
equal share from each tree, together with the goals of goal tasks. Only path nodes that hold
the object for a whole episode under constant setpoints
(:func:`rxr_bench.resets.episode_check`) are drawn, so an evaluation measures the policy, not
start states that fall by themselves. Training trees
are grown with other seeds (the ``rxr_tree`` source uses ``tree_seed`` 0), so evaluation
states are never a method's own training resets.

Version 3: several evaluation trees (``small``: eight of 500 nodes, four states each) instead
of one of 1,000. One tree explores one family of finger configurations, and its 32 states lie
on a few paths, so a single tree's set measured mostly which family it happened to grow:
sets built the version-2 way from five tree seeds (1,000 nodes, 32 states each) gave the
same policy (rxr_ipt, cube, small budget, seed 0) drop rates of 0.53, 0.16, 0.25 and 0.97
and returns from -32.5 to -0.6, and ``hold`` returns from -2.4 to +9.9 (docs/learning.md).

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
from rxr_bench.resets import StabilityCheck, episode_check
from rxr_bench.simulator import Simulator
from rxr_bench.task import Task
from rxr_bench.tree.forest import grow_forest
from rxr_bench.tree.grrt import TreeParams
from rxr_bench.tree.holds import node_holds
from rxr_bench.tree.space import space_for_task
from rxr_bench.tree.store import TreeStore

EVAL_SET_VERSION = "3"
EVAL_TREE_SEED = 1_000_003
"""Growth seed of the first evaluation tree (the others follow it); training trees use small
seeds (0 by default)."""
EVAL_SET_SEED = 20_240_601
"""Seed that draws the evaluation states from the paths, and the goals."""
VALIDATION_TREE_SEED = 2_000_003
"""Growth seed of validation trees (:mod:`rxr_bench.training.validation`): neither a training tree's
nor the evaluation tree's, so choosing a checkpoint on them never looks at evaluation states."""
VALIDATION_SET_SEED = 20_240_602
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
    """The trees' cache keys, joined with ``+``."""
    tree_nodes: int
    """Nodes of all the trees together."""
    tree_seed: int = EVAL_TREE_SEED
    """Seed of the first tree; the others follow it."""
    tree_count: int = 1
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
            "tree_seed": self.tree_seed,
            "tree_count": self.tree_count,
            "hold_check": self.hold_check,
            "candidates": self.candidates,
            "path_nodes": self.path_nodes,
            "digest": self.digest,
        }


@dataclass(frozen=True)
class StateSetKind:
    """Which fixed set of start states: its trees' first seed, its drawing seed, and the
    budget field that sizes it."""

    tree_seed: int
    draw_seed: int
    size_field: str


EVALUATION = StateSetKind(EVAL_TREE_SEED, EVAL_SET_SEED, "eval_episodes")
VALIDATION = StateSetKind(VALIDATION_TREE_SEED, VALIDATION_SET_SEED, "validation_states")
"""The states training validates on (:mod:`rxr_bench.training.validation`): drawn as the evaluation
set is, from as many trees of the same size with seeds of their own."""


def build_eval_set(
    sim: Simulator,
    task: Task,
    object_name: str,
    budget: Budget,
    store: TreeStore | None = None,
    progress: bool = False,
    kind: StateSetKind = EVALUATION,
    also: StabilityCheck | None = None,
) -> EvalSet:
    """The evaluation set (or another ``kind`` of fixed set) for ``task`` on ``sim``'s object
    under ``budget`` (grown once, then loaded from the tree cache); ``also``: a check its
    states must pass besides the episode check (:func:`build_state_set`)."""
    return build_state_set(
        sim, task, object_name, budget, kind.tree_seed, kind.draw_seed,
        getattr(budget, kind.size_field), store, progress, also,
    )  # fmt: skip


def build_state_set(
    sim: Simulator,
    task: Task,
    object_name: str,
    budget: Budget,
    tree_seed: int,
    draw_seed: int,
    count: int,
    store: TreeStore | None = None,
    progress: bool = False,
    also: StabilityCheck | None = None,
) -> EvalSet:
    """``count`` path states that hold a whole episode (and pass ``also``, when given: e.g.
    a hold under setpoint jitter), drawn with ``draw_seed`` in equal shares from
    ``budget.eval_tree_count`` trees of seeds ``tree_seed``, ``tree_seed + 1``, ... sharing
    ``budget.eval_tree_nodes`` nodes (with the goals)."""
    params = TreeParams(
        space=space_for_task(task.name), kmax=budget.kmax, seed=tree_seed, batch=budget.tree_batch
    )
    trees = budget.eval_tree_count
    path_share = max(trees, round(EVAL_PATH_SHARE * budget.eval_tree_nodes))
    forest = grow_forest(
        sim, params, task.name, budget.eval_tree_nodes, path_share, trees, store, progress
    )
    check = episode_check(task, sim)
    rng = np.random.default_rng(draw_seed)
    pools = []
    for grown in forest:
        nodes = grown.paths.nodes
        path_nodes = nodes[nodes != 0] if len(nodes) > 1 else nodes
        holds = node_holds(sim, grown.result.tree, grown.result.key, path_nodes, check, store,
                           progress)  # fmt: skip
        if also is not None and holds.any():
            holds[holds] = node_holds(
                sim, grown.result.tree, grown.result.key, path_nodes[holds], also, store, progress
            )
        pools.append((grown, path_nodes, path_nodes[holds]))
    filled = [pool for pool in pools if len(pool[2])]
    if not filled:
        raise RuntimeError(
            f"no evaluation-tree state of {object_name} holds the object for {check.seconds:g} s"
        )
    states = []
    for index, (grown, _, candidates) in enumerate(filled):  # equal shares, the rest first
        share = count // len(filled) + (index < count % len(filled))
        chosen = rng.choice(candidates, size=share, replace=share > len(candidates))
        states.append(grown.result.tree.states[np.sort(chosen)])
    root_quat = sim.object_pose(sim.initial_state())[1]
    goals = task.goal_for(root_quat, rng, count)
    return EvalSet(
        task=task.name,
        object=object_name,
        simulator=sim.name,
        states=np.concatenate(states),
        goals=np.asarray(goals, dtype=float),
        tree_key="+".join(grown.result.key for grown in forest),
        tree_nodes=sum(len(grown.result.tree) for grown in forest),
        tree_seed=tree_seed,
        tree_count=trees,
        candidates=sum(len(pool[2]) for pool in pools),
        path_nodes=sum(len(pool[1]) for pool in pools),
        hold_check=check.tag + (f"+{also.tag}" if also is not None else ""),
    )

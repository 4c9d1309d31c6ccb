"""G-RRT, the paper's Algorithm 1, in a literal and a fast form that grow identical trees.

One expansion: sample a state in the tree's region (:mod:`rxr_bench.tree.space`), take the
nearest node, try ``kmax`` actions ``a ~ N(0, alpha^2 I)`` from it, and add, with the nearest
node as parent, the candidate closest to the sample among those that pass the stability check.

Reading of the paper's ``N(0, alpha I)``: alpha is the standard deviation (rad) of the change
of every joint's setpoint. With alpha = 0.15 read as a variance the changes would have a
standard deviation of 0.39 rad, more than a fifth of a joint's range per step, which no
quasi-static grasp survives; 0.15 rad as a standard deviation is a small, plausible step.

An action is held for one control period (F), then the candidate must pass:
- the paper's two conditions on every state: the object touches the hand only with
  fingertips, and with at least ``min_tips`` of them (default two), so a stable grasp is
  possible; and it is not tilted past the tree's constraint;
- the stability check (:class:`rxr_bench.resets.StabilityCheck`): held 2 s at its target,
  the object never falls below the drop height.

The fast form evaluates all ``kmax`` candidates in one batched step, checks the cheap
conditions first, then holds the valid ones lazily in order of distance to the sample, a few
at a time (one per simulator thread), stopping at the first stable one (the node Alg. 1 picks:
the closest stable candidate), and stops a hold early once the object has dropped. The
literal form evaluates and holds every candidate one at a time for the full 2 s, then compares
distances (``literal_early_exit``: the same with the early drop exit). All draw the same
random numbers in the same order, so with the same seed they grow the same tree, node for
node (a test checks this).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from rxr_bench.resets import StabilityCheck
from rxr_bench.simulator import Simulator
from rxr_bench.task import twist_about_z
from rxr_bench.tree.space import SPACES, Sample, TreeSpace

GRRT_VERSION = "2"


@dataclass(frozen=True)
class TreeParams:
    """Everything that fixes what a tree computes (with the simulator, object and hand)."""

    space: str = "gait"
    kmax: int = 16
    alpha: float = 0.15
    seed: int = 0
    hold_seconds: float = 2.0
    speed_limit: float | None = None
    """Stricter check: also require the object slower than this (m/s) at the end of the hold."""
    min_tips: int = 2
    """Fingertips that must touch the object at a node: the paper's second condition, that
    the contacts allow a stable grasp. Two is the fewest for a precision grasp; the paper's
    earlier work required three (the fewest without torsional friction) and found the
    constraint to change the trees little, so it is an option. With one, a tree accepted
    objects balanced on a single fingertip that merely had not fallen yet."""
    batch: int = 1
    """Expansions drawn together against the same tree (``Grower.expand_many``): their
    ``batch * kmax`` candidates step in one call and are held in one check, the width a
    GPU backend needs (the paper's 16 x 1024 samples: ``batch=16, kmax=1024``). 1 is Alg.
    1 as written, one expansion at a time; another batch grows another tree."""

    def as_dict(self) -> dict[str, Any]:
        values = asdict(self)
        if self.batch == 1:  # the identity (cache key) of every tree grown before batches
            del values["batch"]
        return values


@dataclass
class Tree:
    """Nodes in the order they were added; node 0 is the root."""

    states: np.ndarray
    parent: np.ndarray
    action: np.ndarray
    """The setpoint change (rad) that led from the parent to the node (zeros at the root)."""
    q: np.ndarray
    target: np.ndarray
    quat: np.ndarray
    rotation_z: np.ndarray
    descriptors: np.ndarray
    tips: np.ndarray
    """Fingertips touching the object at the node."""
    attempts: np.ndarray
    """Expansions attempted when each node was added (0 for the root)."""
    elapsed: np.ndarray
    """Growth seconds when each node was added (not part of what the tree computes)."""

    def __len__(self) -> int:
        return len(self.parent)

    ARRAYS = (
        "states",
        "parent",
        "action",
        "q",
        "target",
        "quat",
        "rotation_z",
        "descriptors",
        "tips",
        "attempts",
        "elapsed",
    )

    def truncated(self, n: int) -> Tree:
        return Tree(**{name: getattr(self, name)[:n].copy() for name in self.ARRAYS})

    def path_to(self, node: int) -> list[int]:
        """Node indices from the root to ``node``."""
        path = [node]
        while self.parent[path[-1]] >= 0:
            path.append(int(self.parent[path[-1]]))
        return path[::-1]

    def same_nodes(self, other: Tree) -> bool:
        """Node-for-node equality of everything the tree computes (timings excluded)."""
        return len(self) == len(other) and all(
            np.array_equal(getattr(self, n), getattr(other, n), equal_nan=True)
            for n in self.ARRAYS
            if n != "elapsed"
        )


@dataclass
class GrowthStats:
    attempts: int = 0
    nodes: int = 1
    seconds: float = 0.0
    max_rotation_z: float = 0.0
    history: list[tuple[int, int, float, float]] = field(default_factory=list)

    @property
    def nodes_per_second(self) -> float:
        return (self.nodes - 1) / self.seconds if self.seconds > 0 else 0.0


class Grower:
    """Grows a tree; ``mode`` is ``fast``, ``literal`` or ``literal_early_exit``."""

    MODES = ("fast", "literal", "literal_early_exit")

    def __init__(self, sim: Simulator, params: TreeParams, mode: str = "fast") -> None:
        if mode not in self.MODES:
            raise ValueError(f"unknown G-RRT mode {mode!r}; valid: {', '.join(self.MODES)}")
        if params.batch < 1 or (params.batch > 1 and mode != "fast"):
            raise ValueError(
                f"batch {params.batch}: batches of expansions (at least 1) need the fast mode"
            )
        self.sim, self.params, self.mode = sim, params, mode
        root_quat = sim.object_pose(sim.initial_state())[1]
        self.space: TreeSpace = SPACES[params.space](sim.hand.joint_ranges, root_quat)
        self.check = StabilityCheck(params.hold_seconds, params.speed_limit)
        self.lazy_batch = sim.parallel_width

    def root_tree(self) -> Tree:
        root = self.sim.initial_state()[None]
        r = self.sim.readout(root)
        zero = np.zeros(1)
        return Tree(
            states=root.copy(),
            parent=np.array([-1]),
            action=np.zeros((1, self.sim.hand.n_joints)),
            q=r.q.copy(),
            target=r.target.copy(),
            quat=r.object_quat.copy(),
            rotation_z=zero.copy(),
            descriptors=self.space.describe(r.object_quat, zero),
            tips=r.tip_contact.sum(axis=-1),
            attempts=np.zeros(1, dtype=int),
            elapsed=zero.copy(),
        )

    # -- one expansion -------------------------------------------------------------------
    def _draw(self, rng: np.random.Generator) -> tuple[Sample, np.ndarray]:
        sample = self.space.sample(rng)
        actions = rng.normal(
            0.0, self.params.alpha, size=(self.params.kmax, self.sim.hand.n_joints)
        )
        return sample, actions

    def _candidates(
        self, tree: Tree, nodes: np.ndarray, actions: np.ndarray
    ) -> dict[str, np.ndarray]:
        """Apply ``actions`` (K, 15), each from its node of ``nodes`` (K,), for one control
        period (batched, or one by one)."""
        sim = self.sim
        ranges = sim.hand.joint_ranges
        targets = np.clip(tree.target[nodes] + actions, ranges[:, 0], ranges[:, 1])
        starts = tree.states[nodes]
        if self.mode == "fast":
            result = sim.step(starts, targets[:, None])
            states, diverged = result.states[:, 0], result.diverged
        else:
            outs = [
                sim.step(starts[k : k + 1], targets[k : k + 1, None]) for k in range(len(actions))
            ]
            states = np.concatenate([o.states[:, 0] for o in outs])
            diverged = np.concatenate([o.diverged for o in outs])
        readout = sim.readout(states)
        quat = np.where(diverged[:, None], tree.quat[nodes], readout.object_quat)
        rotation = tree.rotation_z[nodes] + twist_about_z(tree.quat[nodes], quat)
        descriptors = self.space.describe(quat, rotation)
        tips = readout.tip_contact.sum(axis=-1)
        height = np.nan_to_num(readout.object_pos[:, 2], nan=-np.inf)
        valid = (
            ~diverged
            & (readout.non_tip_contact == 0)
            & (tips >= self.params.min_tips)
            & (height >= sim.grasp.drop_height)
            & self.space.valid(descriptors)
        )
        return {
            "states": states,
            "valid": valid,
            "q": readout.q,
            "target": readout.target,
            "quat": quat,
            "rotation_z": rotation,
            "descriptors": descriptors,
            "tips": tips,
        }

    def _choose(self, sample: Sample, cand: dict[str, np.ndarray]) -> int | None:
        distance = self.space.distance(sample, cand["q"], cand["descriptors"])
        if self.mode == "fast":
            order = [k for k in np.argsort(distance, kind="stable") if cand["valid"][k]]
            for start in range(0, len(order), self.lazy_batch):
                chunk = order[start : start + self.lazy_batch]
                stable = self.check.run(self.sim, cand["states"][chunk], early_exit=True)
                for k, ok in zip(chunk, stable, strict=True):
                    if ok:
                        return int(k)
            return None
        # Literal Alg. 1: Stable(x_a) (the hold and the conditions) for every candidate, one
        # at a time, then the distance comparison.
        best, best_distance = None, np.inf
        early = self.mode == "literal_early_exit"
        for k in range(len(distance)):
            held = self.check.run(self.sim, cand["states"][k : k + 1], early_exit=early)[0]
            if held and cand["valid"][k] and distance[k] < best_distance:
                best, best_distance = k, distance[k]
        return best

    def _nearest(self, tree: Tree, sample: Sample) -> int:
        return int(np.argmin(self.space.distance(sample, tree.q, tree.descriptors)))

    def _node(
        self, tree: Tree, node: int, cand: dict[str, np.ndarray], actions: np.ndarray, chosen: int
    ) -> dict[str, Any]:
        new = {name: values[chosen] for name, values in cand.items() if name != "valid"}
        new["parent"] = node
        new["action"] = (
            np.clip(tree.target[node] + actions[chosen], *self.sim.hand.joint_ranges.T)
            - tree.target[node]
        )
        return new

    def expand(self, tree: Tree, rng: np.random.Generator) -> dict[str, Any] | None:
        """One attempt of Alg. 1's main loop; the new node's fields, or None."""
        sample, actions = self._draw(rng)
        node = self._nearest(tree, sample)
        cand = self._candidates(tree, np.full(len(actions), node), actions)
        chosen = self._choose(sample, cand)
        return None if chosen is None else self._node(tree, node, cand, actions, chosen)

    def expand_many(
        self, tree: Tree, rng: np.random.Generator, count: int
    ) -> list[dict[str, Any] | None]:
        """``count`` attempts against the same ``tree``, as ``count`` calls of :meth:`expand`
        on it would make them (the same draws, in order, and the same choices: the closest
        stable candidate), with every candidate stepped in one call and every valid one
        held in one check."""
        draws = [self._draw(rng) for _ in range(count)]
        kmax = self.params.kmax
        parents = [self._nearest(tree, sample) for sample, _ in draws]
        actions = np.concatenate([a for _, a in draws])
        cand = self._candidates(tree, np.repeat(parents, kmax), actions)
        stable = np.zeros(len(actions), dtype=bool)
        valid = np.flatnonzero(cand["valid"])
        if len(valid):
            stable[valid] = self.check.run(self.sim, cand["states"][valid], early_exit=True)
        new: list[dict[str, Any] | None] = []
        for i, (sample, own) in enumerate(draws):
            part = {name: values[i * kmax : (i + 1) * kmax] for name, values in cand.items()}
            ok = stable[i * kmax : (i + 1) * kmax]
            distance = self.space.distance(sample, part["q"], part["descriptors"])
            order = [k for k in np.argsort(distance, kind="stable") if ok[k]]
            new.append(self._node(tree, parents[i], part, own, int(order[0])) if order else None)
        return new

    # -- growth ----------------------------------------------------------------------------
    def grow(
        self,
        nodes: int,
        tree: Tree | None = None,
        rng: np.random.Generator | None = None,
        on_progress: Callable[[Tree, GrowthStats], None] | None = None,
        max_attempts: int | None = None,
    ) -> tuple[Tree, np.random.Generator, GrowthStats]:
        """Grow until ``nodes`` nodes (root included), resuming from ``tree`` and ``rng``.

        ``on_progress`` is called after every attempt (every batch of ``params.batch``
        attempts) with the tree so far (views, valid until the next call) and the
        statistics; growth stops after ``max_attempts`` attempts in all (default 50 per
        requested node). Batches are never cut short: the tree may end with up to
        ``batch - 1`` nodes more than asked, so that a resumed growth continues it exactly
        (the cache hands callers the first ``nodes``)."""
        batch = self.params.batch
        buffer = _Buffer(tree if tree is not None else self.root_tree(), nodes + batch - 1)
        rng = rng if rng is not None else np.random.default_rng(self.params.seed)
        view = buffer.view()
        stats = GrowthStats(
            attempts=int(view.attempts[-1]),
            nodes=len(view),
            seconds=float(view.elapsed[-1]),
            max_rotation_z=float(view.rotation_z.max()),
        )
        limit = max_attempts if max_attempts is not None else 50 * nodes
        started = time.perf_counter() - stats.seconds
        while buffer.count < nodes and stats.attempts < limit:
            if batch == 1:
                stats.attempts += 1
                made = [self.expand(buffer.view(), rng)]
            else:
                made = self.expand_many(buffer.view(), rng, batch)
                stats.attempts += batch
            stats.seconds = time.perf_counter() - started
            for offset, new in enumerate(made, start=1 - len(made)):
                if new is None:
                    continue
                new["attempts"] = stats.attempts + offset
                new["elapsed"] = stats.seconds
                buffer.append(new)
                stats.nodes = buffer.count
                stats.max_rotation_z = max(stats.max_rotation_z, float(new["rotation_z"]))
                stats.history.append(
                    (stats.attempts, stats.nodes, stats.seconds, stats.max_rotation_z)
                )
            if on_progress is not None:
                on_progress(buffer.view(), stats)
        return buffer.view().truncated(buffer.count), rng, stats


class _Buffer:
    """Tree arrays with room to grow; ``view()`` is the tree so far, without copying."""

    def __init__(self, tree: Tree, capacity: int) -> None:
        self.count = len(tree)
        capacity = max(capacity, self.count)
        self.arrays = {}
        for name in Tree.ARRAYS:
            values = getattr(tree, name)
            array = np.zeros((capacity, *values.shape[1:]), dtype=values.dtype)
            array[: self.count] = values
            self.arrays[name] = array

    def append(self, node: dict[str, Any]) -> None:
        for name, array in self.arrays.items():
            array[self.count] = node[name]
        self.count += 1

    def view(self) -> Tree:
        return Tree(**{name: array[: self.count] for name, array in self.arrays.items()})

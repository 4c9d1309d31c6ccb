"""Selecting tree paths per task (paper Alg. 2, lines 2-15): the reset set and the IPT data.

Alg. 2 repeatedly picks the remaining node closest to a goal, backtracks from it to the root,
and removes the path's nodes from further picking. Per task:

- ``gait``: the goal is "most rotation about +z": each pick is the remaining node with the
  largest accumulated rotation, until the paths hold the requested number of distinct nodes
  (paper: 2x10^4 of a 10^5-node tree);
- ``g2r``: picks are drawn at random among the nodes farther from the root orientation than
  the median, and each path runs from that node back to the root, the direction the policy
  must go;
- ``reorient``: every node is a reset state; paths for imitation run from the root to nodes
  drawn at random.

Paths keep their node indices in task order, so consecutive pairs are the (state, next state)
pairs imitation pre-training labels with ``a = beta (q_{k+1} - q_k)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rxr_bench.rotations import quat_angle
from rxr_bench.tree.grrt import Tree


@dataclass
class PathSet:
    paths: list[np.ndarray]
    """Node indices of each path, in the order the task traverses them."""
    nodes: np.ndarray
    """The distinct nodes of all paths: the reset set."""


def _collect(tree: Tree, picks: list[int], want: int, reverse: bool) -> PathSet:
    remaining = np.ones(len(tree), dtype=bool)
    remaining[0] = False
    chosen: set[int] = set()
    paths = []
    for node in picks:
        if len(chosen) >= want:
            break
        if not remaining[node]:
            continue
        path = tree.path_to(node)
        remaining[path] = False
        chosen.update(path)
        paths.append(np.array(path[::-1] if reverse else path))
    return PathSet(paths=paths, nodes=np.array(sorted(chosen), dtype=int))


def extract(tree: Tree, task: str, nodes: int, seed: int = 0) -> PathSet:
    """The paths and reset nodes for ``task``, about ``nodes`` distinct nodes."""
    want = min(nodes, len(tree))
    if len(tree) == 1:
        return PathSet(paths=[np.array([0])], nodes=np.array([0]))
    rng = np.random.default_rng(seed)
    if task == "gait":
        picks = list(np.argsort(-tree.rotation_z, kind="stable"))
        return _collect(tree, picks, want, reverse=False)
    if task == "g2r":
        displacement = quat_angle(tree.quat, tree.quat[0])
        far = np.flatnonzero(displacement >= np.median(displacement[1:]))
        far = far[far != 0]
        return _collect(tree, list(rng.permutation(far)), want, reverse=True)
    everything = np.arange(len(tree))
    picks = list(rng.permutation(everything[1:]))
    paths = _collect(tree, picks, len(tree), reverse=False).paths
    return PathSet(paths=paths, nodes=everything[:want] if want < len(tree) else everything)

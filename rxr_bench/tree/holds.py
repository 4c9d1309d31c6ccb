"""Which tree nodes hold the object for a whole episode, checked once and cached beside the tree.

Trees grow under the paper's 2-s check (:class:`~rxr_bench.resets.StabilityCheck`); a state
that passes it can still be slipping, and measured on 1,500-node gait trees only 91 % (cube)
and 54 % (U) of the nodes held 10 s under constant setpoints. Every state a tree hands out
(``rxr_tree`` resets, evaluation sets) must hold a whole episode, so the selected nodes are
checked again with the episode check (:func:`~rxr_bench.resets.episode_check`) and the ones
that fall are left out. A check of the selected nodes afterwards costs about a second per 12
nodes for a 20-s episode on 2 cores (3.4 min for the small budget's 2,400), where the same
check inside growth would hold every candidate of every expansion that long (several times
the growth time); the paper's 2-s check stays the growth criterion, so trees (and ablations
of the check) are unchanged.

The results are stored as ``<key>.holds-<check tag>.npz`` (arrays ``checked`` and ``holds``
over the tree's nodes, never pickle) and extended when more nodes are asked about.
"""

from __future__ import annotations

import hashlib
import io
import sys
import zipfile
from pathlib import Path

import numpy as np

from rxr_bench.atomic import write_bytes
from rxr_bench.progress import Progress
from rxr_bench.resets import StabilityCheck
from rxr_bench.simulator import Simulator
from rxr_bench.tree.grrt import Tree
from rxr_bench.tree.store import TreeStore

CHUNK = 64
"""States held per batched check call (one progress update each)."""


def holds_path(store: TreeStore, key: str, check: StabilityCheck) -> Path:
    return store.root / f"{key}.holds-{check.tag}.npz"


def _load(path: Path, size: int, tree: Tree) -> tuple[np.ndarray, np.ndarray]:
    """The stored results, over at least ``size`` nodes (more when a larger tree of the same
    key was checked before: the first n nodes of a larger tree are the n-node tree)."""
    checked, holds = np.zeros(size, dtype=bool), np.zeros(size, dtype=bool)
    if not path.exists():
        return checked, holds
    try:
        with np.load(path, allow_pickle=False) as data:
            old_checked, old_holds = data["checked"], data["holds"]
            digest = str(data["root_sha"])
        if old_checked.shape != old_holds.shape or old_checked.ndim != 1:
            raise ValueError("arrays of different shapes")
        if digest != _states_digest(tree.states[:1]):
            raise ValueError("made for another tree")
        n = len(old_checked)
        if n > size:
            checked, holds = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
        checked[:n], holds[:n] = old_checked, old_holds & old_checked
    except (OSError, ValueError, KeyError, zipfile.BadZipFile) as exc:
        print(
            f"rxr-bench: warning: hold cache {path} is unusable ({exc}); rechecking",
            file=sys.stderr,
        )
        checked, holds = np.zeros(size, dtype=bool), np.zeros(size, dtype=bool)
    return checked, holds


def _states_digest(states: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(states, dtype=np.float64).tobytes()).hexdigest()


def node_holds(
    sim: Simulator,
    tree: Tree,
    key: str,
    nodes: np.ndarray,
    check: StabilityCheck,
    store: TreeStore | None = None,
    progress: bool = False,
) -> np.ndarray:
    """(len(nodes),) bool: which of ``nodes`` pass ``check`` (from the cache, or checked now
    and cached; the cache is saved after every chunk, so an interrupt loses at most one)."""
    store = store or TreeStore()
    nodes = np.asarray(nodes, dtype=int)
    path = holds_path(store, key, check)
    with store.lock(key):
        checked, holds = _load(path, len(tree), tree)
        todo = np.unique(nodes[~checked[nodes]])
        bar = Progress(len(todo), "hold check", "state", enabled=progress and len(todo) > 0)
        try:
            for start in range(0, len(todo), CHUNK):
                chunk = todo[start : start + CHUNK]
                holds[chunk] = check.run(sim, tree.states[chunk])
                checked[chunk] = True
                _save(path, checked, holds, tree)
                bar.update_to(
                    start + len(chunk), held=f"{holds[todo[: start + len(chunk)]].mean():.2f}"
                )
        finally:
            bar.close()
    return holds[nodes]


def _save(path: Path, checked: np.ndarray, holds: np.ndarray, tree: Tree) -> None:
    last = int(np.flatnonzero(checked).max()) + 1 if checked.any() else 0
    buffer = io.BytesIO()
    np.savez_compressed(
        buffer,
        checked=checked[:last],
        holds=holds[:last],
        root_sha=np.array(_states_digest(tree.states[:1])),
    )
    write_bytes(path, buffer.getvalue())

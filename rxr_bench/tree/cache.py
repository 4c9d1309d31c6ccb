"""Growing or loading trees through the store, with progress and checkpoints."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rxr_bench.progress import Progress
from rxr_bench.resets import StabilityCheck
from rxr_bench.simulator import Simulator
from rxr_bench.tree.grrt import Grower, GrowthStats, Tree, TreeParams
from rxr_bench.tree.store import TreeStore, tree_identity, tree_key

CHECKPOINT_SECONDS = 30.0
"""A growing tree is saved this often, and on interrupt, so no finished work is lost."""


@dataclass
class TreeResult:
    tree: Tree
    key: str
    path: Path
    loaded_nodes: int
    """Nodes that came from the cache (0: grown from scratch)."""
    complete: bool
    """False when growth hit its attempt limit before reaching the requested size."""
    stats: dict[str, Any] = field(default_factory=dict)


def statistics(tree: Tree) -> dict[str, Any]:
    """Growth statistics of a tree (the paper's "tree expansion performance")."""
    seconds = float(tree.elapsed[-1])
    attempts = int(tree.attempts[-1])
    running_max = np.maximum.accumulate(tree.rotation_z)
    return {
        "nodes": len(tree),
        "expansions_attempted": attempts,
        "nodes_added": len(tree) - 1,
        "seconds": seconds,
        "nodes_per_second": (len(tree) - 1) / seconds if seconds > 0 else 0.0,
        "max_rotation_z": float(running_max[-1]),
        "min_rotation_z": float(tree.rotation_z.min()),
        "history": {
            "expansions": tree.attempts.tolist(),
            "max_rotation_z": running_max.tolist(),
        },
    }


def grow_or_load(
    sim: Simulator,
    params: TreeParams,
    nodes: int,
    store: TreeStore | None = None,
    progress: bool = False,
    max_attempts: int | None = None,
    on_progress: Callable[[Tree, GrowthStats], None] | None = None,
) -> TreeResult:
    """The tree of ``params`` with at least ``nodes`` nodes, from the cache or grown (and
    cached). Holds the tree's lock throughout, so concurrent callers grow it once.
    ``on_progress`` is called as growth goes (a KeyboardInterrupt it raises, like one from
    the keyboard, saves the nodes grown so far before propagating)."""
    store = store or TreeStore()
    key = tree_key(tree_identity(sim, params))
    with store.lock(key):
        return _grow_or_load(sim, params, nodes, store, progress, max_attempts, on_progress)


def _grow_or_load(
    sim: Simulator,
    params: TreeParams,
    nodes: int,
    store: TreeStore,
    progress: bool,
    max_attempts: int | None,
    observer: Callable[[Tree, GrowthStats], None] | None = None,
) -> TreeResult:
    identity = tree_identity(sim, params)
    key = tree_key(identity)
    npz, _ = store.paths(key)
    stored = store.load(key)
    if stored is not None and len(stored[0]) >= nodes:
        tree = stored[0].truncated(nodes)
        return TreeResult(tree, key, npz, nodes, True, statistics(tree))
    start_tree, rng = (stored[0], stored[1]) if stored is not None else (None, None)
    loaded = len(start_tree) if start_tree is not None else 0
    grower = Grower(sim, params)
    bar = _progress_bar(nodes, loaded, progress)
    last_save = [time.monotonic()]
    latest: dict[str, Any] = {}

    def on_progress(tree: Tree, stats: GrowthStats) -> None:
        # The generator's state with the tree it belongs to: an interrupt mid-attempt must
        # not save a generator that is ahead of the saved nodes.
        latest["tree"], latest["rng"] = tree, grower_rng[0].bit_generator.state
        bar.update_to(stats.nodes, attempts=stats.attempts, max_rot=f"{stats.max_rotation_z:.2f}")
        if time.monotonic() - last_save[0] > CHECKPOINT_SECONDS:
            store.save(key, identity, tree.truncated(len(tree)), grower_rng[0])
            last_save[0] = time.monotonic()
        if observer is not None:
            observer(tree, stats)

    grower_rng = [rng if rng is not None else np.random.default_rng(params.seed)]
    try:
        tree, rng, _ = grower.grow(nodes, start_tree, grower_rng[0], on_progress, max_attempts)
    except KeyboardInterrupt:
        if "tree" in latest:
            saved = np.random.default_rng()
            saved.bit_generator.state = latest["rng"]
            store.save(key, identity, latest["tree"].truncated(len(latest["tree"])), saved)
        raise
    finally:
        bar.close()
    path = store.save(key, identity, tree, rng)  # a batched growth's whole last batch
    tree = tree.truncated(min(nodes, len(tree)))
    return TreeResult(tree, key, path, loaded, len(tree) >= nodes, statistics(tree))


def _progress_bar(total: int, initial: int, enabled: bool) -> Progress:
    return Progress(total, "G-RRT", "node", initial=initial, enabled=enabled)


def hold_shares(
    sim: Simulator,
    tree: Tree,
    seconds: tuple[float, ...] = (2.0, 4.0, 6.0),
    sample: int = 200,
    seed: int = 0,
    speed_limit: float | None = None,
) -> dict[str, float]:
    """Share of (a sample of) tree states that still hold the object after each duration."""
    rng = np.random.default_rng(seed)
    count = min(sample, len(tree))
    index = rng.choice(len(tree), size=count, replace=False)
    shares = {}
    for duration in seconds:
        check = StabilityCheck(duration, speed_limit)
        shares[f"{duration:g}s"] = float(check.run(sim, tree.states[index]).mean())
    return shares

"""Content-addressed tree cache: ``.npz`` arrays plus JSON metadata, never pickle.

The key is the SHA-256 of everything that fixes what a tree computes: suite, hand, grasp,
space and G-RRT versions, the object's geometry and version, the simulator (with its
engine's versions and device, :meth:`Simulator.describe`) and its physics parameters, and
the G-RRT parameters, seed included, but not the number of nodes: growth is deterministic
and appends nodes, so the first n nodes of a larger tree are the n-node tree. A request for
more nodes than are stored resumes growth from the stored tree and its saved random-generator
state, and gives the same tree as growing from scratch.

Files are written atomically (temporary file, then rename). The JSON holds the SHA-256 of the
``.npz``; a truncated or altered file fails that check, is reported, and is regrown.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import sys
import zipfile
from collections.abc import Iterator
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from rxr_bench import SUITE_VERSION
from rxr_bench.atomic import write_bytes
from rxr_bench.grasp import GRASP_VERSION
from rxr_bench.simulator import Simulator
from rxr_bench.tree.grrt import GRRT_VERSION, Tree, TreeParams
from rxr_bench.tree.space import SPACE_VERSION

CACHE_ENV = "RXR_BENCH_CACHE"


def cache_root() -> Path:
    """``$RXR_BENCH_CACHE``, or ``~/.cache/rxr-bench``."""
    configured = os.environ.get(CACHE_ENV)
    return Path(configured) if configured else Path.home() / ".cache" / "rxr-bench"


def tree_identity(sim: Simulator, params: TreeParams) -> dict[str, Any]:
    geometry = sim.geometry
    return {
        "suite_version": SUITE_VERSION,
        "hand_version": sim.hand.version,
        "grasp_version": GRASP_VERSION,
        "space_version": SPACE_VERSION,
        "grrt_version": GRRT_VERSION,
        "object": {"name": geometry.name, "version": geometry.version, "geometry": repr(geometry)},
        "simulator": sim.name,
        "engine": sim.describe(),  # its release (and device): another release, another tree
        "physics": {k: v for k, v in asdict(sim.params).items()},
        "params": params.as_dict(),
    }


def tree_key(identity: dict[str, Any]) -> str:
    text = json.dumps(identity, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


class TreeStore:
    """Trees under ``<root>/trees/<key>.npz`` and ``<key>.json``."""

    def __init__(self, root: Path | None = None) -> None:
        self.root = (root or cache_root()) / "trees"

    @contextlib.contextmanager
    def lock(self, key: str) -> Iterator[None]:
        """Hold the tree's growth lock: concurrent runs (processes of one sweep, or tasks on
        one machine) that need the same tree wait for one growth, then load it. The holder
        writes its PID into the lock file, and a run that has to wait says for whom, once,
        on stderr (a wait can last as long as the other run's growth)."""
        self.root.mkdir(parents=True, exist_ok=True)
        path = self.root / f"{key}.lock"
        with path.open("a+") as handle:
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                print(
                    f"rxr-bench: waiting for tree {key}: {lock_holder(path)} is growing or "
                    "checking it (this run goes on when it is done)",
                    file=sys.stderr,
                    flush=True,
                )
                fcntl.flock(handle, fcntl.LOCK_EX)
            handle.truncate(0)
            handle.write(f"{os.getpid()}\n")
            handle.flush()
            try:
                yield
            finally:
                handle.truncate(0)
                handle.flush()
                fcntl.flock(handle, fcntl.LOCK_UN)

    def paths(self, key: str) -> tuple[Path, Path]:
        return self.root / f"{key}.npz", self.root / f"{key}.json"

    def save(
        self,
        key: str,
        identity: dict[str, Any],
        tree: Tree,
        rng: np.random.Generator,
        extra: dict[str, Any] | None = None,
    ) -> Path:
        import io

        buffer = io.BytesIO()
        np.savez_compressed(buffer, **{name: getattr(tree, name) for name in Tree.ARRAYS})
        data = buffer.getvalue()
        npz, meta = self.paths(key)
        write_bytes(npz, data)
        record = {
            "key": key,
            "identity": identity,
            "nodes": len(tree),
            "sha256": hashlib.sha256(data).hexdigest(),
            "rng_state": rng.bit_generator.state,
            **(extra or {}),
        }
        write_bytes(meta, json.dumps(record, indent=2, default=str).encode())
        return npz

    def load(self, key: str) -> tuple[Tree, np.random.Generator, dict[str, Any]] | None:
        """The stored tree, or None when absent or malformed in any way (reported): a cut or
        altered file, broken or wrong-shaped JSON, another key's record, arrays of the wrong
        shape or length, a generator state that does not restore."""
        npz, meta = self.paths(key)
        if not npz.exists() or not meta.exists():
            return None
        try:
            record = json.loads(meta.read_text())
            _check_record(record, key)
            data = npz.read_bytes()
            if hashlib.sha256(data).hexdigest() != record["sha256"]:
                raise ValueError("checksum mismatch")
            with np.load(npz, allow_pickle=False) as arrays:
                tree = Tree(**{name: arrays[name] for name in Tree.ARRAYS})
            _check_arrays(tree, record["nodes"])
            rng = np.random.default_rng()
            rng.bit_generator.state = record["rng_state"]
        except (OSError, ValueError, KeyError, TypeError, zipfile.BadZipFile) as exc:
            print(
                f"rxr-bench: warning: tree cache {npz} is corrupt ({exc}); regrowing it",
                file=sys.stderr,
            )
            return None
        return tree, rng, record


def _check_record(record: Any, key: str) -> None:
    if not isinstance(record, dict):
        raise ValueError(f"metadata is a JSON {type(record).__name__}, not an object")
    if record.get("key") != key:
        raise ValueError(f"metadata names key {record.get('key')!r}, not {key!r}")
    nodes = record.get("nodes")
    if not isinstance(nodes, int) or isinstance(nodes, bool) or nodes < 1:
        raise ValueError(f"metadata node count {nodes!r} is not a positive integer")
    if not isinstance(record.get("sha256"), str):
        raise ValueError("metadata has no checksum")
    if not isinstance(record.get("rng_state"), dict):
        raise ValueError("metadata has no generator state")


def _check_arrays(tree: Tree, nodes: int) -> None:
    for name in Tree.ARRAYS:
        array = getattr(tree, name)
        if array.ndim == 0 or len(array) != nodes:
            raise ValueError(f"array {name!r} has shape {array.shape}, not {nodes} rows")
    if tree.states.ndim != 2:
        raise ValueError(f"states have shape {tree.states.shape}, not (nodes, state size)")
    parent = tree.parent
    if not np.issubdtype(parent.dtype, np.integer) or np.any(parent[1:] >= np.arange(1, nodes)):
        raise ValueError("parent links do not point to earlier nodes")


def lock_holder(path: Path) -> str:
    """Who holds a tree lock, from the PID its holder wrote: "PID 123", or "another
    process" when the file does not say (a holder that has not written it yet)."""
    try:
        text = path.read_text().strip()
    except OSError:
        text = ""
    return f"PID {text}" if text.isdigit() else "another process"

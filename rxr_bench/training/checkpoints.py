"""A run's checkpoint: reading it (``weights_only``; a damaged file is a one-line error) and
the numpy <-> tensor conversion that lets environment state load under ``weights_only``.

A checkpoint cut short (a full disk, a copy interrupted) or written by something else must
not end a ``--resume`` or an ``evaluate`` in a PyTorch traceback: :func:`read_checkpoint`
names the file, what is wrong with it and what to do.
"""

from __future__ import annotations

import pickle
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

from rxr_bench.errors import RxrBenchError

REQUIRED_KEYS = ("net", "optimizer", "steps", "wall_time", "curve")
"""What every checkpoint holds; a resume also needs ``RESUME_KEYS``."""
RESUME_KEYS = ("torch_rng", "env", "tracker")


class CheckpointError(RxrBenchError):
    """A checkpoint that cannot be read or lacks what the run needs."""


def _start_over(path: Path) -> str:
    return (
        f"run `rxr-bench run` with the run's options and a new --out (or delete {path.parent}) "
        "to start over"
    )


def read_checkpoint(path: Path, resume: bool = False) -> dict[str, Any]:
    """The checkpoint at ``path``, loaded with ``weights_only=True``. ``resume``: it must
    also hold what an exact resume needs (random streams, the environment's episodes)."""
    if not path.exists():
        raise CheckpointError(f"{path} does not exist: {_start_over(path)}")
    try:
        state = torch.load(path, weights_only=True, map_location="cpu")  # any device's
    except (RuntimeError, EOFError, OSError, ValueError, zipfile.BadZipFile,
            pickle.UnpicklingError) as exc:  # fmt: skip
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise CheckpointError(
            f"{path} is damaged: cut short or not a checkpoint ({reason[:120]}); "
            f"{_start_over(path)}"
        ) from None
    wanted = REQUIRED_KEYS + (RESUME_KEYS if resume else ())
    missing = [key for key in wanted if not isinstance(state, dict) or key not in state]
    if missing:
        raise CheckpointError(
            f"{path} is not a complete rxr-bench checkpoint (missing {', '.join(missing)}); "
            f"{_start_over(path)}"
        )
    return state


def to_tensors(value: Any) -> Any:
    """``value`` with its numpy arrays as tensors (the same dtype and bits), so a checkpoint
    loads with ``weights_only=True``; :func:`to_arrays` undoes it."""
    if isinstance(value, np.ndarray):
        return {"__array__": torch.from_numpy(np.ascontiguousarray(value))}
    if isinstance(value, dict):
        return {k: to_tensors(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_tensors(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def to_arrays(value: Any) -> Any:
    if isinstance(value, dict):
        if set(value) == {"__array__"}:
            return value["__array__"].numpy()
        return {k: to_arrays(v) for k, v in value.items()}
    if isinstance(value, list):
        return [to_arrays(v) for v in value]
    return value

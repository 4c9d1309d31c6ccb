"""Reset-source statistics without training: stability and orientation coverage."""

from __future__ import annotations

from typing import Any

import numpy as np

from rxr_bench.resets import ResetSource, StabilityCheck, episode_check
from rxr_bench.simulator import Simulator
from rxr_bench.task import MIN_TIPS_FOR_GRASP, Task
from rxr_bench.tree.space import swing_twist_z

YAW_BINS = 36
"""10° bins of the object's yaw (relative to the root grasp, wrapped)."""
TILT_BINS = 6
"""30° bins of the object's tilt away from the root's z axis."""
ORIENTATION_YAW_BINS = 12


def coverage(sim: Simulator, states: np.ndarray) -> dict[str, float]:
    """How much of the orientation space a set of states covers.

    ``yaw_coverage``: share of 10° yaw bins occupied; ``orientation_coverage``: share of the
    72 cells (12 yaw bins x 6 tilt bins of 30°) occupied."""
    root = sim.object_pose(sim.initial_state())[1]
    quat = sim.object_pose(states)[1]
    twist, swing = swing_twist_z(quat, root)
    tilt = np.linalg.norm(swing, axis=-1)
    yaw_bin = np.floor((twist + np.pi) / (2 * np.pi) * YAW_BINS).astype(int) % YAW_BINS
    coarse = np.floor((twist + np.pi) / (2 * np.pi) * ORIENTATION_YAW_BINS).astype(int)
    tilt_bin = np.minimum((tilt / np.pi * TILT_BINS).astype(int), TILT_BINS - 1)
    cells = set(zip(coarse % ORIENTATION_YAW_BINS, tilt_bin, strict=True))
    return {
        "yaw_coverage": len(set(yaw_bin.tolist())) / YAW_BINS,
        "orientation_coverage": len(cells) / (ORIENTATION_YAW_BINS * TILT_BINS),
        "max_tilt": float(tilt.max()),
    }


def stability(sim: Simulator, states: np.ndarray, task: Task) -> dict[str, float]:
    """Shares of states that touch only with fingertips (at least three), that hold for 2 s
    (the paper's check), and that hold a whole episode of ``task`` under constant setpoints
    by its drop rule (what every handed-out start state must do), simulated afresh here."""
    readout = sim.readout(states)
    grasped = (readout.non_tip_contact == 0) & (
        readout.tip_contact.sum(axis=-1) >= MIN_TIPS_FOR_GRASP
    )
    held = StabilityCheck().run(sim, states)
    episode = episode_check(task, sim)
    return {
        "fingertip_only": float(grasped.mean()),
        "holds_2s": float(held.mean()),
        "stable": float((grasped & held).mean()),
        "holds_episode": float(episode.run(sim, states).mean()),
        "episode_seconds": episode.seconds,
    }


def distinct(states: np.ndarray) -> int:
    """Distinct state vectors (bit for bit)."""
    return len({row.tobytes() for row in np.ascontiguousarray(states)})


def source_statistics(
    sim: Simulator, source: ResetSource, task: Task, sample: int = 100, seed: int = 0
) -> dict[str, Any]:
    states = source.states()
    rng = np.random.default_rng(seed)
    if len(states) > sample:
        states = states[rng.choice(len(states), size=sample, replace=False)]
    extra = {}
    if hasattr(source, "path_nodes"):
        extra["path_nodes"] = source.path_nodes
    return {
        "reset_states": len(source.states()),
        "distinct_states": distinct(source.states()),
        **extra,
        "sampled": len(states),
        **stability(sim, states, task),
        **coverage(sim, source.states()),
    }

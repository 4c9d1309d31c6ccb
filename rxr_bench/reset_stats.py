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


NOISE_SIGMAS = (0.05,)
"""Default action noise of the robustness figure: 0.05 of the action space per step, a
setpoint random walk of ~0.1 rad over a 20-s gait episode."""


def noise_holds(
    sim: Simulator, states: np.ndarray, task: Task, sigma: float, seed: int = 0
) -> float:
    """Share of ``states`` that keep the object for a whole episode of ``task`` under
    zero-mean Gaussian actions of standard deviation ``sigma`` (clipped to the action space)
    every step: how much motion a state's grasp survives. An action is a setpoint change, so
    the setpoints random-walk; ``hold`` is sigma 0."""
    from rxr_bench.envs import EpisodeBatch

    rng = np.random.default_rng(seed)
    batch = EpisodeBatch(task, sim, len(states))
    batch.reset(np.arange(len(states)), np.random.default_rng(seed), states=states)
    kept = np.ones(len(states), dtype=bool)
    for _ in range(task.episode_steps):
        noise = sigma * rng.standard_normal((len(states), batch.n_joints))
        _, info = batch.step(np.clip(noise, -1.0, 1.0))
        kept &= ~info["dropped"]
    return float(kept.mean())


def distinct(states: np.ndarray) -> int:
    """Distinct state vectors (bit for bit)."""
    return len({row.tobytes() for row in np.ascontiguousarray(states)})


def state_statistics(
    sim: Simulator,
    all_states: np.ndarray,
    task: Task,
    sample: int = 100,
    seed: int = 0,
    sigmas: tuple[float, ...] = NOISE_SIGMAS,
) -> dict[str, Any]:
    """Stability, robustness to action noise (``holds_under_noise``: sigma -> share) and
    coverage of a set of start states (stability and robustness on a sample)."""
    rng = np.random.default_rng(seed)
    states = all_states
    if len(states) > sample:
        states = states[rng.choice(len(states), size=sample, replace=False)]
    return {
        "reset_states": len(all_states),
        "distinct_states": distinct(all_states),
        "sampled": len(states),
        **stability(sim, states, task),
        "holds_under_noise": {
            f"{sigma:g}": noise_holds(sim, states, task, sigma, seed) for sigma in sigmas
        },
        **coverage(sim, all_states),
    }


def source_statistics(
    sim: Simulator,
    source: ResetSource,
    task: Task,
    sample: int = 100,
    seed: int = 0,
    sigmas: tuple[float, ...] = NOISE_SIGMAS,
) -> dict[str, Any]:
    extra = {"path_nodes": source.path_nodes} if hasattr(source, "path_nodes") else {}
    return {**state_statistics(sim, source.states(), task, sample, seed, sigmas), **extra}

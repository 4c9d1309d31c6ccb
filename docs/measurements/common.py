"""Shared helpers of the measurement scripts behind docs/learning.md."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from rxr_bench.budgets import get_budget, reset_source_sizes
from rxr_bench.build import build_simulator
from rxr_bench.envs import load_task
from rxr_bench.hand import HAND, HandSpec
from rxr_bench.plugins import get_registry
from rxr_bench.runner import Run
from rxr_bench.training.ppo import deterministic

Policy = Callable[[np.ndarray], np.ndarray]


def parts(obj: str = "cube", hand: HandSpec = HAND):
    """The gait task and a one-thread MuJoCo simulator of ``obj`` (on ``hand``)."""
    torch.set_num_threads(1)
    sim = build_simulator(get_registry(), "mujoco", obj, options={"nthread": 1, "hand": hand})
    return load_task("gait"), sim


def training_source(sim, **changes):
    """The main job's rxr_tree reset source (small budget, seed 0) on ``sim``: its training
    resets, from the shared cache; ``changes`` replace source options (e.g. ``alpha``)."""
    spec = get_registry().get("reset_source", "rxr_tree")
    sizes = reset_source_sizes(get_budget("small"))
    options = {k: v for k, v in sizes.items() if k in spec.defaults()}
    return spec.load_factory()(sim, "gait", seed=0, **{**options, **changes})


def ipt_parts():
    """The main job's gait task, a one-thread MuJoCo cube and its ``rxr_tree`` training
    resets (budget ``small``, seed 0), built as a run builds them for IPT."""
    from rxr_bench.envs import build_parts
    from rxr_bench_plugins.reset_sources.tree_source import TreeResets

    task, sim = build_parts("gait", "cube", "mujoco", "down", {"nthread": 1}, None)
    sizes = reset_source_sizes(get_budget("small"))
    declared = ("nodes", "reset_nodes", "kmax", "batch", "alpha")
    return task, sim, TreeResets(sim, "gait", seed=0, **{k: sizes[k] for k in declared})


def hold(observations: np.ndarray) -> np.ndarray:
    return np.zeros((len(observations), 15), dtype=np.float32)


def checkpoint_policy(directory: Path, task, sim) -> tuple[Policy, int]:
    """The deterministic policy of the last weights in a run directory's checkpoint."""
    state = torch.load(directory / "checkpoint.pt", weights_only=True)
    net = Run(directory, progress=False, log=False).load_net(task, sim, state)
    return deterministic(net), int(state["steps"])


def summary(row: dict[str, float]) -> str:
    return f"{row['mean_return']:7.2f} / {row['drop_rate']:.2f} / {row['mean_rotation_z']:5.2f}"


def jitter_check(jitter: float, seconds: float = 10.0, trials: int = 2):
    """The hold under redrawn setpoints (``jitter`` rad std every control period, ``trials``
    draws of ``seconds`` each, the task's drop rule) that the jitter experiments ask of
    start states (docs/learning.md, "Grasps that survive setpoint noise")."""
    from rxr_bench.resets import StabilityCheck

    return StabilityCheck(seconds, episode_rule=True, jitter=jitter, trials=trials)


def keep_robust(source, sim, check) -> int:
    """Narrow an ``rxr_tree`` source's resets to the states that also pass ``check`` (checked
    per tree node and cached beside the tree); returns how many it held before."""
    from rxr_bench.tree.holds import node_holds

    before = len(source.reset_states)
    source.kept = [
        nodes[node_holds(sim, grown.result.tree, grown.result.key, nodes, check, progress=True)]
        for grown, nodes in zip(source.trees, source.kept, strict=True)
    ]  # the source's per-tree kept nodes, narrowed as TreeResets narrows them
    source.reset_states = np.concatenate(
        [
            grown.result.tree.states[kept]
            for grown, kept in zip(source.trees, source.kept, strict=True)
        ]
    )
    return before


def held_grasps(task, sim, states: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each state held under constant setpoints for a whole episode: per state, whether at
    least three fingertips touched the object at every step (and it never dropped), whether
    nothing else (palm, links) touched it at any step, and its non-fingertip contacts summed
    over the episode."""
    from rxr_bench.envs import EpisodeBatch

    n = len(states)
    batch = EpisodeBatch(task, sim, n, "down")
    batch.reset(np.arange(n), np.random.default_rng(0), states=states)
    three_tips = np.ones(n, dtype=bool)
    tips_only = np.ones(n, dtype=bool)
    contacts = np.zeros(n)
    for _ in range(task.episode_steps):
        _, info = batch.step(np.zeros((n, batch.n_joints)))
        three_tips &= ~info["dropped"] & (info["tips_in_contact"] >= 3)
        tips_only &= info["non_tip_contacts"] == 0
        contacts += info["non_tip_contacts"]
    return three_tips, tips_only, contacts


def absolute_setpoints(task, hand: HandSpec = HAND) -> np.ndarray:
    """Indices of the absolute setpoint inputs in ``task``'s policy observation (the gait
    task's ``setpoints`` block, ``Task.setpoint_inputs``)."""
    if not task.observes_setpoints:
        raise SystemExit(f"task '{task.name}' does not observe the absolute setpoints")
    return task.setpoint_inputs(hand.n_joints, hand.n_fingers)[-1]


def pinches(three_tips: np.ndarray, tips_only: np.ndarray) -> np.ndarray:
    """Of :func:`held_grasps`'s answers, the pinches: states the fingertips alone hold, with
    fewer than three of them on the object at some step."""
    return ~three_tips & tips_only


def stored_episodes(run: str | Path) -> dict[str, np.ndarray]:
    """A run's stored per-episode results of the returns protocol (``evaluation.json``)."""
    import json
    import sys

    stored = Path(run) / "evaluation.json"
    if not stored.is_file():
        sys.exit(f"{run}: no evaluation.json (not an evaluated run directory)")
    returns = json.loads(stored.read_text())["protocols"]["returns"]
    return {k: np.asarray(v) for k, v in returns["per_episode"].items() if isinstance(v, list)}

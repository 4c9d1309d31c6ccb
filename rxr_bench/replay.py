"""What ``rxr-bench replay`` reports of a recording, and re-simulating a recorded episode."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from rxr_bench.envs import build_parts
from rxr_bench.errors import UsageError
from rxr_bench.recording import Recording

RESIMULATION_TOLERANCE = 1e-9


def summary(recording: Recording) -> dict[str, Any]:
    metadata = dict(recording.metadata)
    return {
        "complete": recording.complete,
        "metadata": {k: v for k, v in metadata.items() if k != "config"},
        "topics": recording.topic_counts(),
        "episodes": recording.episodes(),
        "metrics": recording.metrics(),
    }


def resimulate(recording: Recording, episode: int) -> dict[str, Any]:
    """Run ``episode`` again from its recorded initial state, goal and actions on the
    recorded simulator, and compare the object's trajectory with the recorded one."""
    meta = recording.metadata
    missing = [k for k in ("task", "object", "simulator") if k not in meta]
    if missing:
        raise UsageError(f"the recording has no {missing[0]!r} metadata: not an episode recording")
    starts = [
        m
        for t, _, m in recording.messages
        if t == "/episode" and m["event"] == "start" and m["episode"] == episode
    ]
    if not starts:
        count = len(recording.episodes())
        raise UsageError(f"no episode {episode} in the recording; it holds episodes 0-{count - 1}")
    start = starts[0]
    joints = sorted(recording.episode_messages(episode, "/joints"), key=lambda m: m["step"])
    poses = sorted(recording.episode_messages(episode, "/object"), key=lambda m: m["step"])
    actions = [m["action"] for m in joints if m["action"] is not None]
    options = {"nthread": 1} if meta["simulator"] == "mujoco" else None
    task, sim = build_parts(meta["task"], meta["object"], meta["simulator"], "down", options, None)
    try:
        from rxr_bench.envs import EpisodeBatch

        batch = EpisodeBatch(task, sim, 1)
        batch.reset(
            np.arange(1),
            np.random.default_rng(0),
            states=np.array([start["initial_state"]]),
            goals=np.array([start["goal"]]),
        )
        positions = [batch.readout.object_pos[0].copy()]
        quats = [batch.readout.object_quat[0].copy()]
        for action in actions:
            batch.step(np.array([action]))
            positions.append(batch.readout.object_pos[0].copy())
            quats.append(batch.readout.object_quat[0].copy())
    finally:
        sim.close()
    recorded_pos = np.array([m["position"] for m in poses])
    recorded_quat = np.array([m["quaternion_wxyz"] for m in poses])
    if len(recorded_pos) != len(positions):
        raise UsageError(
            f"episode {episode} has {len(recorded_pos)} recorded poses but {len(actions)} "
            "actions: the recording is incomplete"
        )
    position_error = float(np.abs(np.array(positions) - recorded_pos).max())
    quat_error = float(np.abs(np.array(quats) - recorded_quat).max())
    return {
        "episode": episode,
        "simulator": meta["simulator"],
        "steps": len(actions),
        "max_position_error": position_error,
        "max_quaternion_error": quat_error,
        "tolerance": RESIMULATION_TOLERANCE,
        "reproduces": max(position_error, quat_error) <= RESIMULATION_TOLERANCE,
        "metadata_eval_set": json.loads(meta["eval_set"]) if "eval_set" in meta else None,
    }

"""Recording episodes and trees to MCAP, for Foxglove, and reading them back.

Topics (JSON messages; the Foxglove ones use Foxglove's well-known schema names, so its 3D
panel draws them):

- ``/tf`` — ``foxglove.FrameTransform``, one per body per step: the palm (the world origin),
  every finger link (``f<i>_proximal``, ``f<i>_distal``, ``f<i>_tip``, from the hand's
  analytic kinematics) and the object (from the simulator);
- ``/joints`` — joint positions, setpoints, targets and the action of the step;
- ``/touch`` — fingertip contact flags and forces, non-fingertip contact count;
- ``/object`` — the object's exact pose (w, x, y, z quaternion) and accumulated z rotation;
- ``/episode`` — episode boundaries: the exact initial state and goal at ``start`` (what
  ``replay --resimulate`` needs), the outcome at ``end``;
- ``/metrics`` — every protocol's metrics, once the episodes are recorded;
- ``/tree`` — ``foxglove.SceneUpdate``: tree nodes as spheres at their object orientation
  (rotation vector, scaled) and edges as lines, redrawn as the tree grows.

Each episode is written once it ends, after the previous one in time, so the file plays
episodes one after another. The writer compresses chunks (zstd) and writes them to the file
as they fill, so a file cut off mid-write still yields every complete chunk (recordings are
the one output not written atomically: an interrupted job keeps what it recorded). The run's
configuration is stored as MCAP metadata ``rxr-bench``.
"""

from __future__ import annotations

import json
import struct
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

from rxr_bench import __version__
from rxr_bench.errors import UsageError
from rxr_bench.hand import HAND, link_frames
from rxr_bench.rotations import matrix_to_quat

RECORDING_VERSION = "1"
CHUNK_SIZE = 256 * 1024
EPISODE_GAP_NS = 1_000_000_000
"""One second between recorded episodes on the timeline."""
TREE_SCALE = 0.03
"""Metres per radian when drawing a tree node at its object rotation vector."""

_XYZ = {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}}
_TIME = {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}}
_QUATERNION = {"type": "object", "properties": {k: {"type": "number"} for k in "xyzw"}}
_COLOR = {"type": "object", "properties": {k: {"type": "number"} for k in "rgba"}}
_POSE = {"type": "object", "properties": {"position": _XYZ, "orientation": _QUATERNION}}
SCHEMAS: dict[str, dict[str, Any]] = {
    "foxglove.FrameTransform": {
        "title": "foxglove.FrameTransform",
        "description": "A transform between two reference frames in 3D space",
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "parent_frame_id": {"type": "string"},
            "child_frame_id": {"type": "string"},
            "translation": _XYZ,
            "rotation": _QUATERNION,
        },
    },
    "foxglove.SceneUpdate": {
        "title": "foxglove.SceneUpdate",
        "description": "An update to the entities displayed in a 3D scene",
        "type": "object",
        "properties": {
            "deletions": {"type": "array", "items": {"type": "object"}},
            "entities": {
                "type": "array",
                "items": {
                    "type": "object",
                    "properties": {
                        "timestamp": _TIME,
                        "frame_id": {"type": "string"},
                        "id": {"type": "string"},
                        "frame_locked": {"type": "boolean"},
                        "spheres": {
                            "type": "array",
                            "items": {
                                "type": "object",
                                "properties": {"pose": _POSE, "size": _XYZ, "color": _COLOR},
                            },
                        },
                        "lines": {
                            "type": "array",
                            "items": {
                                "type": "object",
                                "properties": {
                                    "type": {"type": "integer"},
                                    "pose": _POSE,
                                    "thickness": {"type": "number"},
                                    "scale_invariant": {"type": "boolean"},
                                    "points": {"type": "array", "items": _XYZ},
                                    "color": _COLOR,
                                },
                            },
                        },
                    },
                },
            },
        },
    },
    "rxr_bench.Joints": {"type": "object", "title": "rxr_bench.Joints"},
    "rxr_bench.Touch": {"type": "object", "title": "rxr_bench.Touch"},
    "rxr_bench.ObjectPose": {"type": "object", "title": "rxr_bench.ObjectPose"},
    "rxr_bench.Episode": {"type": "object", "title": "rxr_bench.Episode"},
    "rxr_bench.Metrics": {"type": "object", "title": "rxr_bench.Metrics"},
}
TOPICS = {
    "/tf": "foxglove.FrameTransform",
    "/joints": "rxr_bench.Joints",
    "/touch": "rxr_bench.Touch",
    "/object": "rxr_bench.ObjectPose",
    "/episode": "rxr_bench.Episode",
    "/tree": "foxglove.SceneUpdate",
    "/metrics": "rxr_bench.Metrics",
}


def _stamp(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _vec(v) -> dict[str, float]:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def _quat_wxyz(q) -> dict[str, float]:
    return {"x": float(q[1]), "y": float(q[2]), "z": float(q[3]), "w": float(q[0])}


def _transform(ns: int, child: str, position, quat_wxyz) -> dict[str, Any]:
    return {
        "timestamp": _stamp(ns),
        "parent_frame_id": "world",
        "child_frame_id": child,
        "translation": _vec(position),
        "rotation": _quat_wxyz(quat_wxyz),
    }


@dataclass
class _Episode:
    label: str
    initial_state: list[float]
    goal: list[float]
    messages: list[tuple[str, int, dict[str, Any]]] = field(default_factory=list)
    steps: int = 0
    open: bool = True


class Recorder:
    """Writes an MCAP file; use as a context manager (closing writes the summary)."""

    def __init__(self, path: Path, metadata: dict[str, Any] | None = None) -> None:
        from mcap.writer import CompressionType, Writer

        path = Path(path)
        if path.suffix != ".mcap":
            raise UsageError(f"recording file must end in .mcap, got {path}")
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._file: IO[bytes] = path.open("wb")
        self._writer = Writer(self._file, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library=f"rxr-bench {__version__}")
        record = {"recording_version": RECORDING_VERSION}
        for key, value in (metadata or {}).items():
            record[key] = value if isinstance(value, str) else json.dumps(value, default=str)
        self._writer.add_metadata("rxr-bench", record)
        schema_ids = {
            name: self._writer.register_schema(name, "jsonschema", json.dumps(schema).encode())
            for name, schema in SCHEMAS.items()
        }
        self._channels = {
            topic: self._writer.register_channel(topic, "json", schema_ids[schema])
            for topic, schema in TOPICS.items()
        }
        self._sequence = 0
        self._clock_ns = 0
        self._episodes = 0
        self._open: dict[int, _Episode] = {}
        self._closed = False

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _write(self, topic: str, ns: int, message: dict[str, Any]) -> None:
        self._sequence += 1
        self._writer.add_message(
            self._channels[topic],
            log_time=ns,
            publish_time=ns,
            data=json.dumps(message).encode(),
            sequence=self._sequence,
        )

    # -- episodes ---------------------------------------------------------------------------
    def begin(self, label: str, states: np.ndarray, goals: np.ndarray, readout) -> None:
        """Start one episode per row of ``states`` (a batch), from their exact states."""
        self._open = {
            i: _Episode(label, states[i].tolist(), goals[i].tolist()) for i in range(len(states))
        }
        for i in self._open:
            self._step_messages(i, 0, readout, None)

    def step(self, readout, actions: np.ndarray, active: np.ndarray, ended: np.ndarray) -> None:
        """After a batched step: record it for the copies in ``active``; ``ended`` marks
        copies whose episode ended at this step."""
        for i in np.flatnonzero(active):
            episode = self._open[int(i)]
            episode.steps += 1
            self._step_messages(int(i), episode.steps, readout, actions[i])
            if ended[i]:
                episode.open = False

    def end(self, outcomes: list[dict[str, Any]], dt: float) -> None:
        """Write the batch's episodes, one after another, with their outcomes."""
        for i, episode in sorted(self._open.items()):
            start = self._clock_ns
            index = self._episodes
            self._write(
                "/episode",
                start,
                {
                    "event": "start",
                    "episode": index,
                    "label": episode.label,
                    "initial_state": episode.initial_state,
                    "goal": episode.goal,
                    "dt": dt,
                },
            )
            for topic, offset, message in episode.messages:
                if topic == "/tf":  # Foxglove's schema: the stamp, no extra fields
                    message = {**message, "timestamp": _stamp(start + offset)}
                else:
                    message = {"episode": index, **message}
                self._write(topic, start + offset, message)
            end = start + round(episode.steps * dt * 1e9)
            self._write(
                "/episode",
                end,
                {
                    "event": "end",
                    "episode": index,
                    "label": episode.label,
                    "steps": episode.steps,
                    **outcomes[i],
                },
            )
            self._clock_ns = end + EPISODE_GAP_NS
            self._episodes += 1
        self._open = {}

    def _step_messages(self, i: int, step: int, readout, action) -> None:
        episode = self._open[i]
        offset = round(step * HAND.control_dt * 1e9)
        q = readout.q[i]
        messages = episode.messages
        messages.append(("/tf", offset, _transform(0, "palm", np.zeros(3), np.array([1, 0, 0, 0]))))
        for name, position, rotation in link_frames(q):
            messages.append(
                ("/tf", offset, _transform(0, name, position, matrix_to_quat(rotation)))
            )
        messages.append(
            ("/tf", offset, _transform(0, "object", readout.object_pos[i], readout.object_quat[i]))
        )
        messages.append(
            (
                "/joints",
                offset,
                {
                    "step": step,
                    "time": step * HAND.control_dt,
                    "q": q.tolist(),
                    "setpoint": readout.setpoint[i].tolist(),
                    "target": readout.target[i].tolist(),
                    "action": None if action is None else np.asarray(action, dtype=float).tolist(),
                },
            )
        )
        messages.append(
            (
                "/touch",
                offset,
                {
                    "step": step,
                    "tip_contact": readout.tip_contact[i].astype(bool).tolist(),
                    "tip_force": readout.tip_force[i].tolist(),
                    "non_tip_contact": int(readout.non_tip_contact[i]),
                },
            )
        )
        messages.append(
            (
                "/object",
                offset,
                {
                    "step": step,
                    "position": readout.object_pos[i].tolist(),
                    "quaternion_wxyz": readout.object_quat[i].tolist(),
                },
            )
        )

    # -- trees ------------------------------------------------------------------------------
    def record_tree(self, tree, frames: int = 20) -> None:
        """The tree in ``frames`` growth stages: nodes at their object rotation vector."""
        from rxr_bench.rotations import quat_conjugate, quat_multiply

        relative = quat_multiply(tree.quat, quat_conjugate(tree.quat[0])[None])
        relative = np.where(relative[:, :1] < 0, -relative, relative)
        angle = 2 * np.arctan2(np.linalg.norm(relative[:, 1:], axis=1), relative[:, 0])
        norm = np.linalg.norm(relative[:, 1:], axis=1)
        axis = np.divide(
            relative[:, 1:], norm[:, None], out=np.zeros((len(tree), 3)), where=norm[:, None] > 0
        )
        points = axis * angle[:, None] * TREE_SCALE + np.array([0.0, 0.0, -0.15])
        span = max(float(np.abs(tree.rotation_z).max()), 1e-9)
        stops = np.unique(np.linspace(1, len(tree), min(frames, len(tree))).round().astype(int))
        for k, count in enumerate(stops):
            ns = self._clock_ns + k * 500_000_000
            spheres = [
                {
                    "pose": {"position": _vec(points[n]), "orientation": _quat_wxyz([1, 0, 0, 0])},
                    "size": _vec([0.002] * 3),
                    "color": {
                        "r": float(0.5 + 0.5 * tree.rotation_z[n] / span),
                        "g": 0.3,
                        "b": float(0.5 - 0.5 * tree.rotation_z[n] / span),
                        "a": 1.0,
                    },
                }
                for n in range(count)
            ]
            edges = [_vec(points[p]) for n in range(1, count) for p in (tree.parent[n], n)]
            entity = {
                "timestamp": _stamp(ns),
                "frame_id": "world",
                "id": "tree",
                "frame_locked": False,
                "spheres": spheres,
                "lines": [
                    {
                        "type": 2,
                        "pose": {
                            "position": _vec([0, 0, 0]),
                            "orientation": _quat_wxyz([1, 0, 0, 0]),
                        },
                        "thickness": 0.0005,
                        "scale_invariant": False,
                        "points": edges,
                        "color": {"r": 0.6, "g": 0.6, "b": 0.6, "a": 0.6},
                    }
                ],
            }
            self._write("/tree", ns, {"deletions": [], "entities": [entity]})
        self._clock_ns += len(stops) * 500_000_000 + EPISODE_GAP_NS

    def metrics(self, results: dict[str, Any]) -> None:
        """The evaluation's metrics per protocol, after the episodes."""
        self._write("/metrics", self._clock_ns, results)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._writer.finish()
        self._file.close()


# -- reading ------------------------------------------------------------------------------
@dataclass
class Recording:
    metadata: dict[str, str]
    messages: list[tuple[str, int, dict[str, Any]]]
    """(topic, log time ns, decoded JSON), in file order."""
    complete: bool
    """False when the file was cut off: only its complete chunks were read."""

    def metrics(self) -> dict[str, Any]:
        found = [m for t, _, m in self.messages if t == "/metrics"]
        return found[-1] if found else {}

    def topic_counts(self) -> dict[str, int]:
        return dict(sorted(Counter(topic for topic, _, _ in self.messages).items()))

    def episodes(self) -> list[dict[str, Any]]:
        starts = {
            m["episode"]: m
            for t, _, m in self.messages
            if t == "/episode" and m["event"] == "start"
        }
        ends = {
            m["episode"]: m for t, _, m in self.messages if t == "/episode" and m["event"] == "end"
        }
        return [
            {
                "episode": k,
                "label": starts[k]["label"],
                "complete": k in ends,
                **{
                    key: v
                    for key, v in ends.get(k, {}).items()
                    if key not in ("event", "episode", "label")
                },
            }
            for k in sorted(starts)
        ]

    def episode_messages(self, episode: int, topic: str) -> list[dict[str, Any]]:
        return [m for t, _, m in self.messages if t == topic and m.get("episode") == episode]


def read_recording(path: Path) -> Recording:
    """Every message of an MCAP file; a file cut off mid-write yields its complete chunks."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Chunk, Message, Metadata
    from mcap.stream_reader import StreamReader, breakup_chunk
    from zstandard import ZstdError

    path = Path(path)
    if not path.is_file():
        raise UsageError(f"{path} does not exist")
    channels: dict[int, str] = {}
    messages: list[tuple[str, int, dict[str, Any]]] = []
    metadata: dict[str, str] = {}
    complete = True

    def take(record) -> None:
        if isinstance(record, Channel):
            channels[record.id] = record.topic
        elif isinstance(record, Message):
            messages.append((channels[record.channel_id], record.log_time, json.loads(record.data)))
        elif isinstance(record, Metadata) and record.name == "rxr-bench":
            metadata.update(record.metadata)

    with path.open("rb") as handle:
        try:
            for record in StreamReader(handle, emit_chunks=True).records:
                if isinstance(record, Chunk):
                    for inner in breakup_chunk(record):
                        take(inner)
                else:
                    take(record)
        except (McapError, EOFError, ValueError, KeyError, OSError, struct.error, ZstdError):
            complete = False  # cut off: what was read up to the last complete chunk stands
    if not metadata and not messages:
        raise UsageError(f"{path} is not an rxr-bench MCAP recording")
    return Recording(metadata, messages, complete)

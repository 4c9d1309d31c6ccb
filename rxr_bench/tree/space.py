"""State-space sampling regions and distances for G-RRT, one per kind of tree.

A tree node is described, for sampling and distances, by its joint positions ``q`` and its
object orientation. Two kinds of tree:

- ``gait`` (the finger-gaiting task): the orientation is the accumulated (unwrapped) rotation
  ``psi`` about the hand's z axis plus the tilt: the swing of the object away from the root about a
  horizontal axis, as a 2-vector (the x and y of the swing's rotation vector). Samples draw ``psi``
  uniformly from ``[-YAW_RANGE, YAW_RANGE]`` and tilts uniformly within ``MAX_TILT``; the
  distance never wraps, so the tree keeps being pulled around the circle (a sampler that draws
  absolute yaw in [-pi, pi] with a wrapping distance stops pulling once its branches meet, as a
  prototype did near 3.7 rad). Nodes tilted beyond ``MAX_TILT`` are rejected (paper: rotation
  about x and y restricted to 0.2 rad).
- ``orientation`` (g2r and reorient): orientations uniform over SO(3), distance the rotation
  angle; no constraint (paper: "trees generated without any constraints on object
  orientation").

Distance² = ``JOINT_WEIGHT * mean((q_s - q)²) + orientation distance²`` (rad²): the object's
orientation dominates, as it is what the tasks are about; the joint term breaks ties between
grasps of the same orientation.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from rxr_bench.rotations import quat_angle, quat_conjugate, quat_multiply, uniform_quaternions

SPACE_VERSION = "1"
JOINT_WEIGHT = 0.1
YAW_RANGE = 4.0 * math.pi
"""Two full turns either way: beyond what a 10^5-node tree reaches, so the pull never stops."""
MAX_TILT = 0.2
"""rad, paper: object rotation about x and y restricted to 0.2 rad for the gait tree."""


def swing_twist_z(quat: np.ndarray, root: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Relative rotation from ``root`` to ``quat`` (world frame) split into a twist angle about
    z (in (-pi, pi]) and a swing rotation vector (x, y)."""
    rel = quat_multiply(quat, quat_conjugate(root))
    rel = np.where(rel[..., :1] < 0, -rel, rel)
    twist = 2.0 * np.arctan2(rel[..., 3], rel[..., 0])
    half = twist / 2.0
    twist_q = np.stack(
        [np.cos(half), np.zeros_like(half), np.zeros_like(half), np.sin(half)], axis=-1
    )
    swing = quat_multiply(rel, quat_conjugate(twist_q))
    swing = np.where(swing[..., :1] < 0, -swing, swing)
    angle = 2.0 * np.arccos(np.clip(swing[..., 0], -1.0, 1.0))
    sin_half = np.sqrt(np.maximum(1.0 - swing[..., 0] ** 2, 0.0))
    scale = np.where(sin_half > 1e-12, angle / np.maximum(sin_half, 1e-12), 2.0)
    return twist, swing[..., 1:3] * scale[..., None]


@dataclass
class Sample:
    q: np.ndarray
    orientation: np.ndarray
    """gait: (psi, tilt_x, tilt_y); orientation: a unit quaternion."""


class TreeSpace(ABC):
    name: str

    def __init__(self, joint_ranges: np.ndarray, root_quat: np.ndarray) -> None:
        self.joint_ranges = np.asarray(joint_ranges, dtype=float)
        self.root_quat = np.asarray(root_quat, dtype=float)

    def sample_joints(self, rng: np.random.Generator) -> np.ndarray:
        return rng.uniform(self.joint_ranges[:, 0], self.joint_ranges[:, 1])

    @abstractmethod
    def sample(self, rng: np.random.Generator) -> Sample: ...

    @abstractmethod
    def describe(self, quat: np.ndarray, rotation_z: np.ndarray) -> np.ndarray:
        """Orientation descriptors of nodes (N, d) from their quaternions and rotations."""

    @abstractmethod
    def orientation_distance2(self, sample: np.ndarray, nodes: np.ndarray) -> np.ndarray: ...

    def valid(self, descriptors: np.ndarray) -> np.ndarray:
        """Which candidate nodes satisfy the tree's constraint."""
        return np.ones(len(descriptors), dtype=bool)

    def distance(self, sample: Sample, q: np.ndarray, descriptors: np.ndarray) -> np.ndarray:
        joints = JOINT_WEIGHT * np.mean((q - sample.q) ** 2, axis=-1)
        return np.sqrt(joints + self.orientation_distance2(sample.orientation, descriptors))


class GaitSpace(TreeSpace):
    name = "gait"

    def sample(self, rng: np.random.Generator) -> Sample:
        q = self.sample_joints(rng)
        psi = rng.uniform(-YAW_RANGE, YAW_RANGE)
        tilt = rng.uniform(-MAX_TILT, MAX_TILT, size=2)
        return Sample(q, np.array([psi, tilt[0], tilt[1]]))

    def describe(self, quat: np.ndarray, rotation_z: np.ndarray) -> np.ndarray:
        _, swing = swing_twist_z(quat, self.root_quat)
        return np.concatenate([np.asarray(rotation_z)[..., None], swing], axis=-1)

    def orientation_distance2(self, sample: np.ndarray, nodes: np.ndarray) -> np.ndarray:
        return np.sum((nodes - sample) ** 2, axis=-1)

    def valid(self, descriptors: np.ndarray) -> np.ndarray:
        return np.all(np.abs(descriptors[:, 1:3]) <= MAX_TILT, axis=-1)


class OrientationSpace(TreeSpace):
    name = "orientation"

    def sample(self, rng: np.random.Generator) -> Sample:
        q = self.sample_joints(rng)
        return Sample(q, uniform_quaternions(rng, 1)[0])

    def describe(self, quat: np.ndarray, rotation_z: np.ndarray) -> np.ndarray:
        return np.asarray(quat, dtype=float)

    def orientation_distance2(self, sample: np.ndarray, nodes: np.ndarray) -> np.ndarray:
        return quat_angle(nodes, sample) ** 2


SPACES: dict[str, type[TreeSpace]] = {"gait": GaitSpace, "orientation": OrientationSpace}
TASK_SPACES = {"gait": "gait", "g2r": "orientation", "reorient": "orientation"}
"""Which tree each task uses: g2r and reorient share the unconstrained orientation tree."""


def space_for_task(task: str) -> str:
    return TASK_SPACES.get(task, "orientation")

"""How far a hand's setpoints are from the episode's start, the pose penalty's measures.

Both work on NumPy arrays and torch tensors alike (the host and the resident batches),
``[..., n_joints]`` with the joints finger by finger (``f0_roll, f0_flex1, f0_flex2,
f1_roll, ...``, :class:`rxr_bench.hand.HandSpec`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, TypeVar

if TYPE_CHECKING:
    import numpy as np
    import torch

Array = TypeVar("Array", "np.ndarray", "torch.Tensor")


def pose_offset(target: Array, start: Array) -> Array:
    """Mean squared distance (rad^2) of every setpoint from its start (HORA's hand pose)."""
    return ((target - start) ** 2).mean(-1)


def common_pose_offset(target: Array, start: Array, n_fingers: int) -> Array:
    """Mean squared distance (rad^2) of the fingers' average setpoint offset from the start,
    joint by joint (roll, flex1, flex2): the part of the hand's motion all fingers make
    together. Turning the object in the grasp moves every finger the same way and shows
    here; a gait's re-grasp moves one finger while the others hold, and mostly does not
    (``PPOConfig.pose_common``)."""
    offset = target - start
    per_finger = offset.reshape(*offset.shape[:-1], n_fingers, offset.shape[-1] // n_fingers)
    return (per_finger.mean(-2) ** 2).mean(-1)

"""Readouts as torch tensors on a device, for simulators that keep their worlds there.

:class:`DeviceReadout` has :class:`rxr_bench.simulator.Readout`'s fields, as float64 (bool,
int64) tensors on the device of the worlds they describe (:class:`ResidentWorlds`), and the
quaternion helpers here are :mod:`rxr_bench.rotations`' and :mod:`rxr_bench.task`'s in
torch, so the resident environment (:mod:`rxr_bench.envs.resident`) computes what the host
environment computes without bringing the physics to the host.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import torch


@dataclass
class DeviceReadout:
    """:class:`rxr_bench.simulator.Readout` in tensors (first dim: the worlds)."""

    time: torch.Tensor
    q: torch.Tensor
    qd: torch.Tensor
    setpoint: torch.Tensor
    target: torch.Tensor
    tip_contact: torch.Tensor
    tip_force: torch.Tensor
    non_tip_contact: torch.Tensor
    object_pos: torch.Tensor
    object_quat: torch.Tensor
    object_linvel: torch.Tensor
    object_angvel: torch.Tensor


class ResidentWorlds(Protocol):
    """``n`` copies of a simulator's physics kept on a device between control periods, as
    :meth:`rxr_bench.simulator.Simulator.resident` returns them."""

    n: int
    device: torch.device

    def load(self, index: torch.Tensor, states: np.ndarray | torch.Tensor) -> None:
        """Put flat simulator states (k, S) into the worlds at ``index`` (k,)."""

    def states(self) -> torch.Tensor:
        """The worlds' flat simulator states (n, S), float64."""

    def step(self, targets: torch.Tensor) -> torch.Tensor:
        """One control period towards ``targets`` (n, J); returns the worlds whose physics
        went bad (n,) bool, put back to their state before the period."""

    def readout(self) -> DeviceReadout:
        """What the worlds read now."""


def _cross(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return torch.linalg.cross(a, b, dim=-1)


def quat_rotate(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rotate vectors ``v`` (..., 3) by unit quaternions ``q`` (..., 4) (w, x, y, z)."""
    w, u = q[..., :1], q[..., 1:]
    t = 2.0 * _cross(u, v)
    return v + w * t + _cross(u, t)


def twist_about_z(previous: torch.Tensor, current: torch.Tensor) -> torch.Tensor:
    """Rotation angle about world z from ``previous`` to ``current`` (..., 4), in (-pi, pi]
    (:func:`rxr_bench.task.twist_about_z`)."""
    aw, ax, ay, az = current.unbind(-1)
    bw, bx, by, bz = previous.unbind(-1)  # conjugated below
    w = aw * bw + ax * bx + ay * by + az * bz
    z = -aw * bz - ax * by + ay * bx + az * bw
    return 2.0 * torch.atan2(z, w)


def canonical_quat(q: torch.Tensor) -> torch.Tensor:
    """The sign of each quaternion with w >= 0."""
    return torch.where(q[..., :1] < 0, -q, q)

"""The joint position controllers' setpoint profile, shared by every backend.

An action is a new target setpoint per joint, held for one control period. Between the
action and the physics sit two effects of real servos (both off by default, both set by the
sim-to-real stand-in to the paper's values):

- actuation latency: for the first ``latency_steps`` physics steps of a period the joints
  still track the previous target;
- a joint velocity limit: the setpoint the PD loop tracks moves towards the target by at
  most ``velocity_limit * physics_dt`` per physics step.

The profile depends only on the previous setpoint and target and on the new targets, never
on the physics, so it is computed for a whole batch of action sequences before stepping.
"""

from __future__ import annotations

import numpy as np


def setpoint_profile(
    setpoint: np.ndarray,
    target: np.ndarray,
    targets: np.ndarray,
    substeps: int,
    physics_dt: float,
    velocity_limit: float = float("inf"),
    latency_steps: int = 0,
) -> np.ndarray:
    """Setpoints for every physics step.

    ``setpoint`` and ``target`` (B, J) are the controller's state before the first period;
    ``targets`` (B, T, J) the new target of each period. Returns (B, T, substeps, J).
    """
    batch, periods, joints = targets.shape
    if not 0 <= latency_steps <= substeps:
        raise ValueError(f"latency of {latency_steps} steps must be within 0..{substeps}")
    out = np.empty((batch, periods, substeps, joints))
    limited = np.isfinite(velocity_limit)
    ramp = velocity_limit * physics_dt * np.arange(1, substeps + 1)[None, :, None]
    current = np.asarray(setpoint, dtype=float)
    previous = np.asarray(target, dtype=float)
    for t in range(periods):
        new = targets[:, t]
        goals = [(previous, latency_steps), (new, substeps - latency_steps)]
        k0 = 0
        for goal, count in goals:
            if count == 0:
                continue
            if limited:
                delta = (goal - current)[:, None, :]
                step = np.clip(delta, -ramp[:, :count], ramp[:, :count])
                out[:, t, k0 : k0 + count] = current[:, None, :] + step
            else:
                out[:, t, k0 : k0 + count] = goal[:, None, :]
            current = out[:, t, k0 + count - 1]
            k0 += count
        previous = new
    return out

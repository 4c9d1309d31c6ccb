"""Arbitrary reorientation to a goal orientation given at reset (paper sec. 5.1).

Reward (paper eq. "reward_ar"): ``c * clip(Δ_t - Δ_{t-1}, -eps, eps) + c_success * 1[success]``
with Δ the angle between the object's and the goal orientation. Success is the paper's four
criteria at once; a successful episode ends there. Dropping ends it too, with the suite's
DROP_PENALTY (the paper does not say what it does on a drop).

The goal is drawn uniformly over all orientations at reset, or given by
``reset(options={"goal": quat})``.
"""

from __future__ import annotations

import numpy as np

from rxr_bench.rotations import uniform_quaternions
from rxr_bench.task import GoalTask

C = -10.0
"""Per rad of progress (c < 0 as in the paper): closing 1 rad earns 10."""
EPSILON = 0.05
"""rad per step (0.5 rad/s): progress beyond it is not rewarded, so knocking the object
towards the goal earns no more than turning it steadily."""
C_SUCCESS = 10.0
"""As much as closing 1 rad: success is worth reaching even from close by."""
ORIENTATION_THRESHOLD = 0.2
"""rad (11°): fine enough to call a pose reached, coarse enough for a fingertip grasp."""
JOINT_SPEED_THRESHOLD = 0.5
"""rad/s, the norm over all 15 joints: the hand has come to rest."""
OBJECT_SPEED_THRESHOLD = 0.05
"""m/s."""
OBJECT_ANGULAR_SPEED_THRESHOLD = 0.5
"""rad/s: the object is not still spinning through the goal."""
EPISODE_STEPS = 100
"""10 s at 10 Hz."""


class Reorient(GoalTask):
    name = "reorient"
    version = "1"
    episode_steps = EPISODE_STEPS
    includes_goal = True
    c = C
    epsilon = EPSILON
    c_success = C_SUCCESS
    orientation_threshold = ORIENTATION_THRESHOLD
    joint_speed_threshold = JOINT_SPEED_THRESHOLD
    object_speed_threshold = OBJECT_SPEED_THRESHOLD
    object_angular_speed_threshold = OBJECT_ANGULAR_SPEED_THRESHOLD

    def goal_for(self, root_quat: np.ndarray, rng: np.random.Generator, n: int) -> np.ndarray:
        return uniform_quaternions(rng, n)

"""The task interface: observations, reward, success and termination, over batches.

A task is pure functions of simulator readouts (:class:`~rxr_bench.simulator.Readout`) and of
per-episode bookkeeping (:class:`EpisodeVars`), so one implementation serves the single
Gymnasium environment and the batched one. Concrete tasks live in ``plugins/tasks/``, one
module each, with every constant the paper leaves open chosen and explained there.

Shared conventions:

- actions are setpoint changes, as the paper's IPT labels ``a = beta (q_{k+1} - q_k)`` are:
  ``target <- target + ACTION_SCALE * clip(a, -1, 1)``, clipped to the joint ranges;
- quaternions in observations are (w, x, y, z) with w >= 0 (one of the two equal signs);
- the object is dropped once its centre has moved ``DROP_MARGIN`` along gravity from the
  initial grasp's height; a dropped or diverged episode terminates;
- the accumulated rotation about the hand's z axis is the sum of per-step twist angles about z
  (swing-twist decomposition), so it is unwrapped: two full turns read 4 pi, never 0.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from rxr_bench.grasp import DROP_MARGIN
from rxr_bench.numeric import finite
from rxr_bench.rotations import quat_angle, quat_conjugate, quat_multiply
from rxr_bench.simulator import Readout

if TYPE_CHECKING:
    import torch

    from rxr_bench.envs.device_readout import DeviceReadout
    from rxr_bench.envs.resident import DeviceEpisodes

ACTION_SCALE = 0.15
"""Largest setpoint change per control step (rad), for an action of magnitude 1. Equal to the
G-RRT action noise alpha, so one standard deviation of a tree action is a unit policy action;
at 10 Hz it allows 1.5 rad/s, twice the real hand's 0.6 rad/s limit."""
DROP_PENALTY = -10.0
"""Reward on the step that drops the object (all tasks). Larger than what a burst of fast
rotation can earn before a drop, so dropping never pays (see the gait module)."""
MIN_TIPS_FOR_GRASP = 3
"""Three fingertip contacts are the fewest that hold without torsional friction (paper)."""
HELD_TIPS = 2
"""Fingertips that must touch for a step's rotation to count as turned in the hand (the
revolutions protocol and the simulated targets): two, the fewest for a precision grasp (the
tree's own condition on its nodes), so a gait's re-grasps with fingers lifted still count
and an object flung out of the fingers, spinning as it falls, does not."""


def canonical_quat(q: np.ndarray) -> np.ndarray:
    """The sign of each quaternion with w >= 0."""
    q = np.asarray(q, dtype=float)
    return np.where(q[..., :1] < 0, -q, q)


def twist_about_z(previous: np.ndarray, current: np.ndarray) -> np.ndarray:
    """Rotation angle about world z from ``previous`` to ``current`` (..., 4), in (-pi, pi]."""
    relative = quat_multiply(current, quat_conjugate(previous))
    return 2.0 * np.arctan2(relative[..., 3], relative[..., 0])


def fallen(height: np.ndarray, start_height: np.ndarray, up_sign: float = 1.0) -> np.ndarray:
    """The drop rule: the object's centre has moved ``DROP_MARGIN`` along gravity from where
    the episode started (palm up: ``up_sign`` -1), or its height is not finite."""
    fall = up_sign * (np.asarray(height) - start_height)
    return ~np.isfinite(fall) | (np.nan_to_num(fall, nan=-1.0) < -DROP_MARGIN)


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    return (np.asarray(angle) + math.pi) % (2 * math.pi) - math.pi


@dataclass
class EpisodeVars:
    """Per-copy bookkeeping for a batch of episodes (arrays with leading dim N)."""

    initial_pos: np.ndarray
    previous_quat: np.ndarray
    rotation_z: np.ndarray
    goal: np.ndarray
    previous_error: np.ndarray
    steps: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    speed_target: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Rotation speed (rad/s) the reward tracks; 0 = maximise (see the gait task)."""
    start_setpoint: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    """The joint setpoints the episode started from (N, joints): what a task whose
    observation is relative to the start (``Task.start_relative``) subtracts."""

    @classmethod
    def start(cls, readout: Readout, goal: np.ndarray, speed_target: float = 0.0) -> EpisodeVars:
        quat = readout.object_quat
        return cls(
            initial_pos=readout.object_pos.copy(),
            previous_quat=quat.copy(),
            rotation_z=np.zeros(len(quat)),
            goal=np.asarray(goal, dtype=float).copy(),
            previous_error=quat_angle(quat, goal),
            steps=np.zeros(len(quat), dtype=int),
            speed_target=np.full(len(quat), float(speed_target)),
            start_setpoint=readout.target.copy(),
        )

    def assign(self, index: np.ndarray, other: EpisodeVars) -> None:
        """Overwrite the episodes at ``index`` (bool mask or integer index) with ``other``."""
        for name in self.__dataclass_fields__:
            getattr(self, name)[index] = getattr(other, name)


@dataclass
class StepOutcome:
    reward: np.ndarray
    success: np.ndarray
    dropped: np.ndarray
    orientation_error: np.ndarray
    rotation_z: np.ndarray


@dataclass
class EpisodeScore:
    """What :meth:`Task.score_sequence` finds for each copy."""

    returns: np.ndarray
    dropped: np.ndarray
    rotation_z: np.ndarray
    """Accumulated rotation about z before the drop (or at the end)."""
    steps: np.ndarray
    """Steps scored (the drop step included)."""


class Task(ABC):
    """A task. Subclasses set the class attributes and implement the reward."""

    name: str = "task"
    version: str = "1"
    episode_steps: int = 100
    goal_conditioned: bool = False
    terminate_on_success: bool = False
    includes_orientation: bool = False
    """Policy observation includes the current object orientation."""
    includes_goal: bool = False
    """Policy observation includes the goal orientation."""
    start_relative: bool = False
    """The policy observation's joint angles and setpoints are offsets from the setpoints the
    episode started from (``[q - s0, q_setpoint - s0, contacts]``), so every episode
    begins from the same joint inputs whatever its grasp (see the gait task, version 4)."""
    observes_setpoints: bool = False
    """The policy observation ends its sensed part with the absolute joint setpoints,
    ``[..., contacts, q_setpoint]``: where each finger sits in its range, which a
    start-relative observation alone cannot tell (the gait task's ``setpoints`` option)."""
    target_speed: float = 0.0
    """Rotation speed (rad/s) the reward tracks instead of maximising (0 = maximise)."""
    transfer: bool = False
    """Train for transfer: the real hand's limits come on by a curriculum
    (:mod:`rxr_bench.envs.transfer`)."""

    def policy_size(self, n_joints: int, n_tips: int) -> int:
        sensed = (2 + self.observes_setpoints) * n_joints + n_tips
        return sensed + 4 * (self.includes_orientation + self.includes_goal)

    def critic_size(self, n_joints: int, n_tips: int) -> int:
        return self.policy_size(n_joints, n_tips) + 13 + 3 * n_tips

    def setpoint_inputs(self, n_joints: int, n_tips: int) -> list[np.ndarray]:
        """Where the policy observation holds the joint setpoints: one index array of
        ``n_joints`` per block, the setpoints (start-relative or not) and, for a task that
        ``observes_setpoints``, the absolute ones (``PPOConfig.setpoint_noise`` perturbs
        these)."""
        blocks = [n_joints + np.arange(n_joints)]
        if self.observes_setpoints:
            blocks.append(2 * n_joints + n_tips + np.arange(n_joints))
        return blocks

    def finger_rotation(self, n_joints: int, n_tips: int) -> tuple[np.ndarray, np.ndarray] | None:
        """The hand's rotational symmetry in this task's policy observation, or None.

        Turning the whole scene by one finger spacing (2 pi / n_tips) about the palm's z axis,
        gravity's axis, maps the hand onto itself with finger i's joints and fingertip in
        finger i + 1's place, and changes nothing the gait reward measures (rotation about
        z, speeds, drift, contact counts). Returned as index arrays of that relabelling:
        ``obs[..., o]`` is the observation of the turned scene and ``action[..., a]`` the
        turned action. None when the observation holds what the turn changes otherwise
        (an orientation or goal quaternion)."""
        if self.includes_orientation or self.includes_goal or n_joints % n_tips:
            return None
        per = n_joints // n_tips
        joints = np.roll(np.arange(n_joints).reshape(n_tips, per), 1, axis=0).ravel()
        tips = np.roll(np.arange(n_tips), 1)
        parts = [joints, n_joints + joints, 2 * n_joints + tips]
        if self.observes_setpoints:
            parts.append(2 * n_joints + n_tips + joints)
        observation = np.concatenate(parts)
        return observation, joints

    def policy_bounds(self, joint_ranges: np.ndarray, n_tips: int) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds of the policy observation: joints within +-pi (their
        limits are soft under contact), setpoints within the joint ranges, contacts 0/1,
        quaternion components within +-1; for a start-relative observation, the offsets
        these allow (joints within +-2 pi, setpoints within +-the joint range's width); the
        absolute setpoints (``observes_setpoints``) within the joint ranges."""
        n = len(joint_ranges)
        quats = 4 * (self.includes_orientation + self.includes_goal)
        joints_low, joints_high = np.full(n, -np.pi), np.full(n, np.pi)
        setpoints_low, setpoints_high = joint_ranges[:, 0], joint_ranges[:, 1]
        if self.start_relative:
            width = joint_ranges[:, 1] - joint_ranges[:, 0]
            joints_low, joints_high = 2 * joints_low, 2 * joints_high
            setpoints_low, setpoints_high = -width, width
        absolute = joint_ranges if self.observes_setpoints else np.zeros((0, 2))
        low = np.concatenate(
            [joints_low, setpoints_low, np.zeros(n_tips), absolute[:, 0], -np.ones(quats)]
        )
        high = np.concatenate(
            [joints_high, setpoints_high, np.ones(n_tips), absolute[:, 1], np.ones(quats)]
        )
        return low, high

    def sensed_observation(
        self,
        q: np.ndarray,
        setpoint: np.ndarray,
        touch: np.ndarray,
        start: np.ndarray | None = None,
    ) -> np.ndarray:
        """The part of every policy observation a hand senses itself: ``[q, q_setpoint,
        contacts]``, or for a start-relative task ``[q - start, q_setpoint - start,
        contacts]`` with ``start`` the setpoints the episode began from (what a hardware
        target feeds a policy), followed by the absolute setpoints for a task that
        ``observes_setpoints``."""
        absolute = [setpoint] if self.observes_setpoints else []
        if self.start_relative:
            if start is None:
                raise ValueError(
                    f"task '{self.name}' observes joints relative to the episode's start "
                    "setpoints; pass them as start"
                )
            q, setpoint = q - start, setpoint - start
        return np.concatenate([q, setpoint, touch.astype(float), *absolute], axis=-1)

    def policy_observation(
        self, readout: Readout, goal: np.ndarray, start: np.ndarray | None = None
    ) -> np.ndarray:
        """Paper sec. 5.1: ``[q, q_setpoint, contacts]`` (+ orientation) (+ goal), the joint
        parts relative to ``start`` (the episode's start setpoints) for a start-relative
        task."""
        sensed = self.sensed_observation(readout.q, readout.target, readout.tip_contact, start)
        parts = [sensed]
        if self.includes_orientation:
            parts.append(canonical_quat(readout.object_quat))
        if self.includes_goal:
            parts.append(canonical_quat(goal))
        return np.concatenate(parts, axis=-1)

    def critic_observation(
        self, readout: Readout, goal: np.ndarray, start: np.ndarray | None = None
    ) -> np.ndarray:
        """The policy observation plus object pose, object velocity and the net contact force
        of each fingertip (the paper's privileged critic inputs)."""
        forces = finite(readout.tip_force).reshape(len(readout.q), -1)
        return np.concatenate(
            [
                self.policy_observation(readout, goal, start),
                readout.object_pos,
                canonical_quat(readout.object_quat),
                readout.object_linvel,
                readout.object_angvel,
                forces,
            ],
            axis=-1,
        )

    def goal_for(self, root_quat: np.ndarray, rng: np.random.Generator, n: int) -> np.ndarray:
        """Goal orientations for ``n`` new episodes (default: the root orientation)."""
        return np.repeat(np.asarray(root_quat, dtype=float)[None], n, axis=0)

    def evaluate(
        self,
        readout: Readout,
        episodes: EpisodeVars,
        gravity_sign: float,
        diverged: np.ndarray,
        dt: float,
    ) -> StepOutcome:
        """Advance the bookkeeping by one step and score it."""
        quat = np.where(diverged[:, None], episodes.previous_quat, readout.object_quat)
        turn = twist_about_z(episodes.previous_quat, quat)
        episodes.rotation_z = episodes.rotation_z + turn
        episodes.previous_quat = quat
        dropped = diverged | fallen(
            readout.object_pos[:, 2], episodes.initial_pos[:, 2], gravity_sign
        )
        error = quat_angle(quat, episodes.goal)
        reward, success = self.reward(readout, episodes, turn, error, dt)
        reward = np.where(dropped, self.drop_reward(episodes), reward)
        success = success & ~dropped
        episodes.previous_error = error
        episodes.steps = episodes.steps + 1
        return StepOutcome(reward, success, dropped, error, episodes.rotation_z.copy())

    def score_sequence(
        self,
        readouts: Sequence[Readout],
        dt: float,
        goal: np.ndarray | None = None,
        gravity_sign: float = 1.0,
    ) -> EpisodeScore:
        """Score recorded (or synthetic) readouts as one episode per copy: ``readouts[0]`` is
        the start, each later readout one control step. A copy's episode ends at its drop (the
        drop step scored, nothing after) or after ``episode_steps`` steps, as in training.
        The reward is a function of readouts, so rollouts can be rescored under another
        version of a task, and behaviours can be ranked without a simulator."""
        first = readouts[0]
        goal = first.object_quat if goal is None else np.asarray(goal, dtype=float)
        episodes = EpisodeVars.start(first, goal, self.target_speed)
        n = len(first.q)
        returns, rotation = np.zeros(n), np.zeros(n)
        done, dropped = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
        steps = np.zeros(n, dtype=int)
        for readout in readouts[1 : self.episode_steps + 1]:
            outcome = self.evaluate(readout, episodes, gravity_sign, np.zeros(n, bool), dt)
            active = ~done
            returns[active] += outcome.reward[active]
            steps[active] += 1
            keep = active & ~outcome.dropped
            rotation[keep] = outcome.rotation_z[keep]
            dropped |= active & outcome.dropped
            done |= outcome.dropped | (self.terminate_on_success & outcome.success)
        return EpisodeScore(returns=returns, dropped=dropped, rotation_z=rotation, steps=steps)

    def drop_reward(self, episodes: EpisodeVars) -> np.ndarray:
        """Reward on the step that drops the object (``episodes.steps`` counts the steps
        before this one). Default: ``DROP_PENALTY``."""
        return np.full(len(episodes.steps), DROP_PENALTY)

    @abstractmethod
    def reward(
        self,
        readout: Readout,
        episodes: EpisodeVars,
        turn: np.ndarray,
        error: np.ndarray,
        dt: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(reward, success) for one step; ``episodes.previous_error`` is still Δ_{t-1}."""

    device_reward_support: bool = False
    """The task scores steps in torch on a device (:meth:`device_reward`), so the resident
    environment (:mod:`rxr_bench.envs.resident`) can train it without the host."""

    def device_reward(
        self, readout: DeviceReadout, episodes: DeviceEpisodes, turn: torch.Tensor, dt: float
    ) -> torch.Tensor:
        """:meth:`reward` in torch on the device of ``readout`` (the step's reward; a task
        with ``device_reward_support`` implements it and :meth:`device_drop_reward`)."""
        raise NotImplementedError(f"task {self.name} has no device reward")

    def device_drop_reward(self, episodes: DeviceEpisodes) -> torch.Tensor:
        """:meth:`drop_reward` in torch."""
        raise NotImplementedError(f"task {self.name} has no device reward")


class GoalTask(Task):
    """g2r and reorient: ``c * clip(Δ_t - Δ_{t-1}, -eps, eps) + c_success * 1[success]``."""

    goal_conditioned = True
    terminate_on_success = True
    includes_orientation = True
    # Set by the concrete task module, with the reason for each value.
    c: float
    epsilon: float
    c_success: float
    orientation_threshold: float
    joint_speed_threshold: float
    object_speed_threshold: float
    object_angular_speed_threshold: float

    def success(self, readout: Readout, error: np.ndarray) -> np.ndarray:
        """All four criteria of the paper (sec. 5.1)."""
        return (
            (error < self.orientation_threshold)
            & (np.linalg.norm(readout.qd, axis=-1) < self.joint_speed_threshold)
            & (np.linalg.norm(readout.object_linvel, axis=-1) < self.object_speed_threshold)
            & (np.linalg.norm(readout.object_angvel, axis=-1) < self.object_angular_speed_threshold)
        )

    def reward(
        self,
        readout: Readout,
        episodes: EpisodeVars,
        turn: np.ndarray,
        error: np.ndarray,
        dt: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        progress = np.clip(error - episodes.previous_error, -self.epsilon, self.epsilon)
        success = self.success(readout, error)
        return self.c * progress + self.c_success * success, success

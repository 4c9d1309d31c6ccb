"""``sgs``: the stable grasp sampler baseline (paper sec. 5.2; HORA's and LEAP hand's grasp
caches are the same idea).

Each candidate: a random object orientation (gait: any yaw, tilt within 0.2 rad; other tasks:
uniform over SO(3)) at the grasp position; fingers open, then closed with gravity off onto
random fingertip targets around the object (random roll within ``roll_noise``, random depth
within ``DEPTH_NOISE``, aimed ``SQUEEZE`` inside the surface as the documented grasp is), then
gravity on; kept if it touches only with fingertips, with at least three of them, passes
the 2 s stability check and (``episode_hold``, the default; version 2) holds the object for a
whole episode under constant setpoints by the task's drop rule. A pool of ``pool`` stable
grasps is built once; resets are uniform over it.
"""

from __future__ import annotations

import math

import numpy as np

from rxr_bench.envs import load_task
from rxr_bench.errors import UsageError
from rxr_bench.grasp import (
    CLOSE_TIME,
    GRASP_DEPTH,
    OPEN_CLEARANCE,
    SETTLE_TIME,
    SQUEEZE,
    ray_entries,
)
from rxr_bench.hand import finger_ik
from rxr_bench.progress import Progress
from rxr_bench.resets import ResetSource, StabilityCheck, episode_check
from rxr_bench.rotations import quat_from_axis_angle, quat_multiply, uniform_quaternions
from rxr_bench.simulator import Simulator
from rxr_bench.task import MIN_TIPS_FOR_GRASP
from rxr_bench.tree.space import MAX_TILT

ROLL_NOISE = 0.2
"""rad: each finger's closing roll is drawn within +-this (the ``roll_noise`` option's default)."""
DEPTH_NOISE = 0.005
BATCH = 32
MIN_AIM_RADIUS = 0.02
"""Closing targets aim no nearer the palm axis than this (m), within every finger's reach."""


class StableGraspSampler(ResetSource):
    name = "sgs"

    def __init__(
        self,
        sim: Simulator,
        task: str,
        seed: int = 0,
        pool: int = 256,
        max_rounds: int = 64,
        episode_hold: bool = True,
        roll_noise: float = ROLL_NOISE,
        progress: bool = False,
    ) -> None:
        super().__init__(sim, task, seed)
        if not 0.0 <= roll_noise <= math.pi:
            raise UsageError(f"sgs roll_noise must be within 0..pi rad, got {roll_noise}")
        self.roll_noise = float(roll_noise)
        self.checks = [StabilityCheck()]
        if episode_hold:
            self.checks.append(episode_check(load_task(task), sim))
        rng = np.random.default_rng(seed)
        found: list[np.ndarray] = []
        self.candidates = 0
        with Progress(pool, "sgs grasps", "grasp", enabled=progress) as bar:
            for _ in range(max_rounds):
                if sum(len(f) for f in found) >= pool:
                    break
                found.append(self._round(rng))
                bar.update_to(min(pool, sum(len(f) for f in found)), tried=self.candidates)
        states = np.concatenate(found) if found else np.empty((0, sim.state_size))
        if len(states) == 0:
            raise RuntimeError(f"sgs found no stable grasp of {sim.geometry.name}")
        self.pool = states[:pool]
        self.acceptance = len(states) / max(self.candidates, 1)

    def _orientations(self, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
        if self.task == "gait":
            yaw = rng.uniform(-math.pi, math.pi, n)
            tilt_axis = rng.normal(size=(n, 3)) * np.array([1.0, 1.0, 0.0])
            tilt = quat_from_axis_angle(tilt_axis + 1e-12, rng.uniform(0, MAX_TILT, n))
            z = quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), yaw)
            return quat_multiply(tilt, z), yaw
        quats = uniform_quaternions(rng, n)
        yaw = 2 * np.arctan2(quats[:, 3], quats[:, 0])
        return quats, yaw

    def _round(self, rng: np.random.Generator) -> np.ndarray:
        sim, hand = self.sim, self.sim.hand
        quats, yaws = self._orientations(rng, BATCH)
        centre = np.array([0.0, 0.0, -GRASP_DEPTH])
        starts, closing = [], []
        for quat, yaw in zip(quats, yaws, strict=True):
            q_open, q_close = np.zeros(hand.n_joints), np.zeros(hand.n_joints)
            for i, entry in enumerate(ray_entries(sim.geometry, float(yaw), np.zeros(3), hand)):
                surface = entry + hand.tip_radius
                depth = GRASP_DEPTH + rng.uniform(-DEPTH_NOISE, DEPTH_NOISE)
                q_open[3 * i + 1 : 3 * i + 3] = finger_ik(surface + 2 * OPEN_CLEARANCE, depth, hand)
                q_close[3 * i] = rng.uniform(-self.roll_noise, self.roll_noise)
                q_close[3 * i + 1 : 3 * i + 3] = finger_ik(
                    max(surface - SQUEEZE, MIN_AIM_RADIUS), depth, hand
                )
            starts.append(sim.make_state(q_open, centre, quat, setpoint=q_open))
            closing.append(q_close)
        self.candidates += BATCH
        states, targets = np.stack(starts), np.stack(closing)[:, None]
        gravity = sim.params.gravity
        try:
            sim.set_gravity(0.0)
            periods = round(CLOSE_TIME / hand.control_dt)
            states = sim.step(states, np.repeat(targets, periods, axis=1)).states[:, -1]
        finally:
            sim.set_gravity(gravity)
        periods = round(SETTLE_TIME / hand.control_dt)
        result = sim.step(np.nan_to_num(states), np.repeat(targets, periods, axis=1))
        states = result.states[:, -1]
        readout = sim.readout(states)
        keep = (
            ~result.diverged
            & (readout.non_tip_contact == 0)
            & (readout.tip_contact.sum(axis=-1) >= MIN_TIPS_FOR_GRASP)
        )
        for check in self.checks:
            keep[keep] = check.run(sim, states[keep])
        return states[keep]

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return self.pool[rng.integers(0, len(self.pool), size=n)]

    def states(self) -> np.ndarray:
        return self.pool

"""``sim2real`` (and ``sim``): a simulated stand-in for the real hand, on either simulator.

It runs the policy closed loop exactly as the real hand does (:mod:`rxr_bench.hardware`),
with the real hand's limits from the paper (sec. 6.2), each an option whose default is the
paper's value:

- ``latency`` 0.05 s: a new setpoint reaches the joints 0.05 s after it is sent;
- ``velocity_limit`` 0.6 rad/s: joint setpoints slew no faster (the servos' profile limit);
- ``torque_limit`` 0.5 N·m per joint;
- ``touch_threshold`` 1 N: a fingertip reports touch only above it (the optical sensors);
- ``joint_offset`` 0.1 rad: each trial draws every joint's origin error from U(-0.1, 0.1),
  so the encoders and the kinematics disagree as on an uncalibrated hand;
- ``friction_range`` 0.4: each trial scales every friction coefficient by U(0.6, 1.4);
- ``perturbation_force`` 1 N, ``perturbation_prob`` 0.1: in each control period, with that
  probability, a force of that magnitude in a uniformly random direction pushes the object's
  centre of mass for the period.

The values and our readings of what the paper leaves open live in
:class:`rxr_bench.envs.transfer.SimToRealLimits`, which training for transfer shares.

The ``sim`` target is the same loop with every limit off: the plain-simulation column that
the sim-to-real gap is measured against. Trials are consecutive, each homing to the object's
documented start grasp placed with trial ``i``'s error, as the ``revolutions`` protocol's
trial ``i`` is (the simulator settles it under the trial's friction and offsets);
the random draws of trial ``i`` come from ``seed`` and ``i`` alone, so a rerun repeats it.
Revolutions come from the simulated object: the accumulated twist about +z, over the steps
that end with at least two fingertips on it (as the ``revolutions`` protocol counts), before
the object falls ``DROP_MARGIN`` below its start (the task's drop rule).
"""

from __future__ import annotations

import math
from dataclasses import asdict, replace

import numpy as np

from rxr_bench.build import build_simulator
from rxr_bench.envs.transfer import NO_LIMITS, SimToRealLimits
from rxr_bench.hardware import (
    HandReading,
    HardwareTarget,
    TargetContext,
    TrialMonitor,
    TrialResult,
)
from rxr_bench.plugins import get_registry
from rxr_bench.simulator import Simulator
from rxr_bench.task import HELD_TIPS, fallen, twist_about_z


class SimulatedMonitor(TrialMonitor):
    """Revolutions and drops from the simulated object."""

    def __init__(self, target: SimulatedHand) -> None:
        self.target = target

    def begin(self, trial: int) -> None:
        pos, quat = self.target.object_pose()
        self.start_z, self.quat, self.rotation, self.fell = pos[2], quat, 0.0, False

    def update(self, reading: HandReading) -> bool:
        pos, quat = self.target.object_pose()
        if self.target.diverged or fallen(pos[2], self.start_z):
            self.fell = True
            return True
        if int(np.count_nonzero(self.target.tip_contact)) >= HELD_TIPS:
            self.rotation += float(twist_about_z(self.quat, quat))
        self.quat = quat
        return False

    def finish(self, trial: int, steps: int, seconds: float) -> TrialResult:
        return TrialResult(
            revolutions=int(max(self.rotation, 0.0) // (2 * math.pi)),
            rotation=self.rotation,
            seconds=seconds,
            dropped=self.fell,
            steps=steps,
        )


class SimulatedHand(HardwareTarget):
    """The stand-in: a simulator behind the hardware-target lifecycle."""

    def __init__(self, context: TargetContext, name: str, limits: SimToRealLimits) -> None:
        super().__init__(context.hand)
        limits.validate()
        self.name = name
        self.context = context
        self.limits = limits
        self.sim: Simulator | None = None
        self.state: np.ndarray | None = None
        self.diverged = False
        self.tip_contact = np.zeros(context.hand.n_fingers, dtype=bool)
        """Which fingertips touch the object at the latest reading (the simulator's
        contacts, whatever the touch sensors' threshold), for the monitor's count."""

    def describe(self) -> dict[str, object]:
        return {
            "name": self.name,
            "simulator": self.context.simulator,
            "object": self.context.object,
            **asdict(self.limits),
        }

    def connect(self) -> None:
        get_registry().get("simulator", self.context.simulator)  # a clear error if unknown

    def home(self, trial: int) -> HandReading:
        self._close_sim()
        self.rng = np.random.default_rng([self.limits.seed, trial])
        params = self.limits.physics(self.rng, self.hand.n_joints)
        options = {"nthread": 1} if self.context.simulator == "mujoco" else None
        # Homing is a slow positional move on the real hand, done before the trial's clock
        # starts: the grasp settles without the servo limits, which apply from the first step.
        homing = replace(params, velocity_limit=math.inf, latency=0.0)
        self.sim = build_simulator(
            get_registry(), self.context.simulator, self.context.object, homing, options
        )
        self.state = self.sim.placed_grasp(trial)[None]
        self.sim.set_servo_limits(params.velocity_limit, params.latency)
        self.diverged = False
        self.steps = 0
        return self._reading()

    def advance(self, setpoint: np.ndarray) -> HandReading:
        assert self.sim is not None and self.state is not None, "home() first"
        forces = self.limits.draw_pushes(self.rng, 1)
        result = self.sim.step(self.state, np.asarray(setpoint)[None, None], forces=forces)
        self.steps += 1
        if result.diverged[0]:
            self.diverged = True
        else:
            self.state = result.states[:, 0]
        return self._reading()

    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        assert self.sim is not None and self.state is not None
        pos, quat = self.sim.object_pose(self.state)
        return pos[0].copy(), quat[0].copy()

    def _reading(self) -> HandReading:
        assert self.sim is not None and self.state is not None
        readout = self.sim.readout(self.state)
        self.tip_contact = readout.tip_contact[0].copy()
        return HandReading(
            time=self.steps * self.hand.control_dt,
            q=readout.q[0].copy(),
            setpoint=readout.target[0].copy(),
            touch=readout.touch(self.limits.touch_threshold)[0],
        )

    def monitor(self) -> TrialMonitor:
        return SimulatedMonitor(self)

    def _close_sim(self) -> None:
        if self.sim is not None:
            self.sim.close()
            self.sim = None

    def stop(self) -> None:
        self._close_sim()


def sim2real(context: TargetContext, **options: object) -> SimulatedHand:
    """The ``sim2real`` target: the paper's limits unless options say otherwise."""
    return SimulatedHand(context, "sim2real", SimToRealLimits(**options))  # type: ignore[arg-type]


def plain_sim(context: TargetContext) -> SimulatedHand:
    """The ``sim`` target: the same closed loop with every limit off."""
    return SimulatedHand(context, "sim", NO_LIMITS)

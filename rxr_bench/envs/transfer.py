"""The real hand's limits, for the sim-to-real stand-in and for training for transfer.

:class:`SimToRealLimits` holds the paper's values (sec. 6.2); the ``sim2real`` hardware target
applies them all at once, trial by trial. Training for transfer (the gait task's ``transfer``
option) introduces them one after another, as the paper does ("all these changes are
introduced successively via a curriculum"), in the paper's order, over the run's training
steps: stage ``k`` of the seven in :data:`STAGES` switches on once ``k / 8`` of the training
steps are done, so the last one has the final eighth of training to itself.

In the batched environment (:class:`TransferCurriculum`, applied by
:class:`rxr_bench.envs.EpisodeBatch`), global limits change the simulator (servo limits,
latency, torque limit, friction), and per-copy ones act where a real hand's would, between
the policy and the physics: each episode draws its joint origin errors (encoders read, and
setpoints land, ``offset`` away from the truth), touch is thresholded, and each copy is pushed
with the configured probability per step. Friction is redrawn for the whole batch every
``episode_steps`` batch steps (one engine model serves all copies).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from rxr_bench.errors import UsageError
from rxr_bench.simulator import PhysicsParams, Readout, Simulator

STAGES = (
    "servo_limits",  # velocity and torque limits
    "latency",
    "tracking",  # the reward tracks the target rotation speed instead of maximising it
    "touch",  # touch ignored below the threshold
    "joint_offsets",
    "friction",
    "perturbations",
)


@dataclass(frozen=True)
class SimToRealLimits:
    """The real hand's limits (0 turns a limit or a randomisation off)."""

    latency: float = 0.05
    """Actuation latency (s)."""
    velocity_limit: float = 0.6
    """Joint velocity limit (rad/s)."""
    torque_limit: float = 0.5
    """Joint torque limit (N·m)."""
    touch_threshold: float = 1.0
    """Fingertip touch is ignored below this force (N)."""
    joint_offset: float = 0.1
    """Joint origin errors are drawn from U(-joint_offset, joint_offset) (rad)."""
    friction_range: float = 0.4
    """Friction is scaled by U(1 - r, 1 + r). The paper writes "friction coefficient (1-40)"
    without a unit; we read it as up to 40 %."""
    perturbation_force: float = 1.0
    """A random push of this magnitude (N) on the object's centre of mass..."""
    perturbation_prob: float = 0.1
    """...in a control period with this probability (the paper: "perturbation forces (1 N)";
    occasional pushes are our reading)."""
    seed: int = 0

    def validate(self) -> None:
        for name, value in asdict(self).items():
            if name != "seed" and not (math.isfinite(value) and value >= 0):
                raise UsageError(f"sim-to-real option {name} must be >= 0, got {value}")
        if self.friction_range >= 1:
            raise UsageError(f"friction_range must be below 1, got {self.friction_range}")
        if self.perturbation_prob > 1:
            raise UsageError(f"perturbation_prob must be within 0..1, got {self.perturbation_prob}")

    def draw_offsets(self, rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
        return rng.uniform(-self.joint_offset, self.joint_offset, shape)

    def draw_friction(self, rng: np.random.Generator) -> float:
        return float(rng.uniform(1 - self.friction_range, 1 + self.friction_range))

    def draw_pushes(self, rng: np.random.Generator, n: int) -> np.ndarray | None:
        """(n, 1, 3) pushes for one control period, or None when no copy is pushed."""
        if not self.perturbation_force:
            return None
        pushed = rng.random(n) < self.perturbation_prob
        if not pushed.any():
            return None
        direction = rng.normal(size=(n, 3))
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        return (self.perturbation_force * direction * pushed[:, None])[:, None, :]

    def physics(self, rng: np.random.Generator, n_joints: int) -> PhysicsParams:
        """One trial's physics for the stand-in: the fixed limits and this trial's draws."""
        offsets = self.draw_offsets(rng, (n_joints,))
        friction = self.draw_friction(rng)
        return PhysicsParams(
            friction_scale=friction,
            joint_offsets=tuple(float(o) for o in offsets) if self.joint_offset else (),
            torque_limit=self.torque_limit or None,
            velocity_limit=self.velocity_limit or math.inf,
            latency=self.latency,
        )


NO_LIMITS = SimToRealLimits(
    latency=0.0,
    velocity_limit=0.0,
    torque_limit=0.0,
    touch_threshold=0.0,
    joint_offset=0.0,
    friction_range=0.0,
    perturbation_force=0.0,
    perturbation_prob=0.0,
)


def active_stages(progress: float | None) -> tuple[str, ...]:
    """Stages on at ``progress`` (fraction of the training steps); none outside training."""
    if progress is None:
        return ()
    count = min(len(STAGES), max(0, math.floor(progress * (len(STAGES) + 1) + 1e-9)))
    return STAGES[:count]


class TransferCurriculum:
    """The transfer curriculum of one batch of episodes (see the module docstring)."""

    def __init__(
        self,
        sim: Simulator,
        n: int,
        episode_steps: int,
        limits: SimToRealLimits | None = None,
        seed: int = 0,
    ) -> None:
        self.sim, self.n, self.episode_steps = sim, n, episode_steps
        self.limits = limits or SimToRealLimits()
        self.limits.validate()
        self.rng = np.random.default_rng([seed, 8])
        self.offsets = np.zeros((n, sim.hand.n_joints))
        self.stages: tuple[str, ...] = ()
        self.training = False
        """Whether a training progress is set (outside training no stage is on, and the
        task is as configured)."""
        self.steps = 0
        self.friction = 1.0

    def state_dict(self) -> dict[str, Any]:
        """The curriculum's draws so far (its stages follow from the training progress)."""
        return {
            "rng": self.rng.bit_generator.state,
            "offsets": self.offsets.copy(),
            "steps": self.steps,
            "friction": self.friction,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.rng.bit_generator.state = state["rng"]
        self.offsets = np.array(state["offsets"], dtype=float)
        self.steps = int(state["steps"])
        self.friction = float(state["friction"])
        self._apply_model()

    def set_progress(self, progress: float | None) -> None:
        self.training = progress is not None
        stages = active_stages(progress)
        if stages == self.stages:
            return
        self.stages = stages
        limits = self.limits
        servo = "servo_limits" in stages
        self.sim.set_servo_limits(
            limits.velocity_limit if servo and limits.velocity_limit else math.inf,
            limits.latency if "latency" in stages else 0.0,
        )
        if "friction" not in stages:
            self.friction = 1.0
        self._apply_model()
        if "joint_offsets" not in stages:
            self.offsets[:] = 0.0

    def _apply_model(self) -> None:
        torque = self.limits.torque_limit if "servo_limits" in self.stages else 0.0
        self.sim.set_model_limits(torque or None, self.friction)

    def speed_target(self, target_speed: float) -> float:
        """The speed new episodes' rewards track: the task's, but in training only once the
        tracking stage is on (0 = maximise before it)."""
        return target_speed if not self.training or "tracking" in self.stages else 0.0

    def on_reset(self, index: np.ndarray, rng: np.random.Generator) -> None:
        if "joint_offsets" in self.stages:
            self.offsets[index] = self.limits.draw_offsets(rng, (len(index), self.offsets.shape[1]))

    def command(self, targets: np.ndarray) -> np.ndarray:
        """Setpoints as sent (N, 15) -> where they land on a hand with origin errors."""
        return targets + self.offsets

    def sense(self, readout: Readout, index: np.ndarray | slice = slice(None)) -> Readout:
        """What the policy senses of ``readout`` (rows ``index`` of the batch)."""
        offsets = self.offsets[index]
        touch = readout.tip_contact
        if "touch" in self.stages:
            touch = readout.touch(self.limits.touch_threshold)
        return replace(
            readout,
            q=readout.q - offsets,
            setpoint=readout.setpoint - offsets,
            target=readout.target - offsets,
            tip_contact=touch,
        )

    def advance(self) -> np.ndarray | None:
        """Start a control step: redraw friction when an episode length has passed, and
        return this step's pushes (None when no copy is pushed)."""
        self.steps += 1
        if "friction" in self.stages and self.steps % self.episode_steps == 1:
            self.friction = self.limits.draw_friction(self.rng)
            self._apply_model()
        if "perturbations" not in self.stages:
            return None
        return self.limits.draw_pushes(self.rng, self.n)

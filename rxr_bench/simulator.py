"""The simulator interface every physics backend implements (a functional, batched API).

A simulator holds one compiled model of the hand and one object. Its state is a flat float
vector (``state_size`` long, layout private to the backend) that restores the physics
exactly: positions, velocities, the controllers' setpoint and target, and the time. The core
of the API is functional, in the style of Brax: :meth:`Simulator.step` maps B states and B
action sequences to the resulting states, with no hidden state in between, which is what tree
growth and vectorised training both use. :meth:`Simulator.readout` turns states into what
observations and rewards need.

A state that diverges (NaN, or the engine giving up on it) is reported in
:attr:`StepResult.diverged` and its rows are NaN, never returned as if they were valid.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np

from rxr_bench.errors import UsageError
from rxr_bench.geometry import ObjectGeometry
from rxr_bench.grasp import CLOSE_TIME, SETTLE_TIME, GraspDesign, design_grasp, placed
from rxr_bench.hand import HAND, HandSpec
from rxr_bench.numeric import finite

if TYPE_CHECKING:
    from rxr_bench.envs.device_readout import ResidentWorlds

STANDARD_GRAVITY = -9.81
"""z component of gravity, palm down (m/s²)."""
MAX_SPEED = 50.0
"""Any joint or object speed above this (rad/s or m/s) counts as divergence."""


@dataclass(frozen=True)
class PhysicsParams:
    """What a simulator lets a user (gravity curriculum) or the sim-to-real stand-in vary."""

    gravity: float = STANDARD_GRAVITY
    """z component of gravity (m/s²); the gravity curriculum anneals it from 0."""
    friction_scale: float = 1.0
    """Multiplies every sliding friction coefficient (friction randomisation)."""
    joint_offsets: tuple[float, ...] = ()
    """Per-joint origin error (rad) added to every commanded setpoint; empty = none."""
    torque_limit: float | None = None
    """Per-joint torque limit (N·m); None = the hand's own."""
    velocity_limit: float = math.inf
    """Joint setpoint slew limit (rad/s)."""
    latency: float = 0.0
    """Actuation latency (s), at most one control period."""

    def validate(self, hand: HandSpec) -> None:
        if self.joint_offsets and len(self.joint_offsets) != hand.n_joints:
            raise UsageError(
                f"joint_offsets has {len(self.joint_offsets)} values; expected {hand.n_joints}"
            )
        if not self.friction_scale > 0:
            raise UsageError(f"friction_scale must be positive, got {self.friction_scale}")
        if self.torque_limit is not None and not self.torque_limit > 0:
            raise UsageError(f"torque_limit must be positive, got {self.torque_limit}")
        if not self.velocity_limit > 0:
            raise UsageError(f"velocity_limit must be positive, got {self.velocity_limit}")
        if not 0.0 <= self.latency <= hand.control_dt:
            raise UsageError(
                f"latency must be within 0..{hand.control_dt} s (one control period), "
                f"got {self.latency}"
            )

    def offsets(self, hand: HandSpec) -> np.ndarray:
        if not self.joint_offsets:
            return np.zeros(hand.n_joints)
        return np.asarray(self.joint_offsets, dtype=float)

    def latency_steps(self, hand: HandSpec) -> int:
        return round(self.latency / hand.physics_dt)


@dataclass
class Readout:
    """What observations, rewards and checks need, for a batch of states (leading dims)."""

    time: np.ndarray
    q: np.ndarray
    """Joint positions (..., 15), as the joint encoders report them (offsets included)."""
    qd: np.ndarray
    setpoint: np.ndarray
    """The setpoint the controllers track (..., 15), as commanded (offsets excluded)."""
    target: np.ndarray
    """The last commanded target (..., 15)."""
    tip_contact: np.ndarray
    """(..., 5) bool: fingertip touches the object with more than the touch threshold."""
    tip_force: np.ndarray
    """(..., 5, 3) net contact force each fingertip exerts on the object, world frame (N)."""
    non_tip_contact: np.ndarray
    """(..., ) int: contacts between the object and the palm or finger links."""
    object_pos: np.ndarray
    object_quat: np.ndarray
    """(..., 4) w, x, y, z."""
    object_linvel: np.ndarray
    object_angvel: np.ndarray
    """(..., 3) world frame (rad/s)."""

    def touch(self, threshold: float) -> np.ndarray:
        """(..., 5) bool: fingertip force above ``threshold`` (N), as a touch sensor with that
        threshold would report it."""
        return np.linalg.norm(finite(self.tip_force), axis=-1) > threshold

    def __getitem__(self, index: object) -> Readout:
        return Readout(**{name: getattr(self, name)[index] for name in self.__dataclass_fields__})


@dataclass
class StepResult:
    states: np.ndarray
    """(B, T, state_size): the state after each control period; NaN rows where diverged."""
    diverged: np.ndarray
    """(B,) bool: the rollout diverged at some period."""
    substep_object_z: np.ndarray | None = field(default=None)
    """(B, T * substeps) object height after every physics step, when requested."""
    substep_q: np.ndarray | None = field(default=None)
    """(B, T * substeps, 15) joint positions (as the encoders read them) after every physics
    step, when requested."""


def engine_label(engine: dict[str, Any] | None) -> str:
    """An engine as :meth:`Simulator.describe` records it, in words (``mujoco 4.0.0``). An
    engine release is other physics: two numbers share a leaderboard row only when their
    labels agree. Evaluations made before engines were recorded read ``engine unrecorded``."""
    if not engine:
        return "engine unrecorded"
    return ", ".join(f"{key} {value}" for key, value in sorted(engine.items()) if key != "name")


class Simulator(ABC):
    """A physics backend for one hand and one object. Subclasses implement the engine part."""

    name: str = "simulator"

    def __init__(
        self,
        geometry: ObjectGeometry,
        hand: HandSpec = HAND,
        params: PhysicsParams | None = None,
    ) -> None:
        self.geometry = geometry
        self.hand = hand
        self.params = params or PhysicsParams()
        self.params.validate(hand)

    # -- engine-specific ---------------------------------------------------------------
    @property
    @abstractmethod
    def state_size(self) -> int: ...

    @abstractmethod
    def make_state(
        self,
        q: np.ndarray,
        object_pos: np.ndarray,
        object_quat: np.ndarray,
        *,
        qd: np.ndarray | None = None,
        object_linvel: np.ndarray | None = None,
        object_angvel: np.ndarray | None = None,
        setpoint: np.ndarray | None = None,
        target: np.ndarray | None = None,
        time: float = 0.0,
    ) -> np.ndarray:
        """A state from physical quantities (``q`` and setpoints as the encoders see them)."""

    @abstractmethod
    def _step(
        self,
        states: np.ndarray,
        targets: np.ndarray,
        record_substeps: bool,
        forces: np.ndarray | None,
    ) -> StepResult:
        """``forces`` (B, T, 3) or None: a world-frame force (N) on the object's centre of
        mass, held through each period (perturbations of the sim-to-real stand-in)."""

    @abstractmethod
    def _readout(self, states: np.ndarray) -> Readout: ...

    @abstractmethod
    def _apply_gravity(self) -> None: ...

    @abstractmethod
    def object_pose(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Object position (..., 3) and quaternion (..., 4) straight from state vectors of any
        leading shape, without computing contacts (cheap; NaN rows stay NaN)."""

    @abstractmethod
    def controller_targets(self, states: np.ndarray) -> np.ndarray:
        """The last commanded targets (..., 15) straight from state vectors (cheap)."""

    @abstractmethod
    def fingertips(self, q: np.ndarray) -> np.ndarray:
        """Fingertip sphere centres (5, 3) in the world for joint positions ``q`` (15,), by
        the engine's own forward kinematics."""

    @abstractmethod
    def object_inertia(self) -> tuple[float, np.ndarray]:
        """The engine's object mass (kg) and 3x3 inertia about its COM in the object frame."""

    def describe(self) -> dict[str, Any]:
        """What fixes this engine's numerics besides the model: its name, the versions of
        the libraries that step it, a GPU backend's device. A run records it
        (``simulator.json``), tree-cache keys include it and a leaderboard row never mixes
        two of them: another engine release is another benchmark's physics."""
        return {"name": self.name}

    @property
    def parallel_width(self) -> int:
        """How many states one step advances for about the cost of one (the CPU engine's
        threads, a GPU's thousands of worlds): the G-RRT holds that many candidates at once."""
        return max(1, int(getattr(self, "nthread", 1)))

    def resident(self, n: int) -> ResidentWorlds:
        """``n`` worlds kept on this engine's device between control periods, for the
        resident environment (:mod:`rxr_bench.envs.resident`); engines that step states from
        the host only (the default) say so."""
        raise UsageError(
            f"simulator {self.name} keeps no worlds on a device (it steps host states); "
            "the resident environment needs mujoco_warp"
        )

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release engine resources (threads, clients, processes)."""

    def warning_counts(self) -> dict[str, int]:
        """Engine warnings raised since construction, by name (empty if the engine has none)."""
        return {}

    # -- shared --------------------------------------------------------------------------
    def step(
        self,
        states: np.ndarray,
        targets: np.ndarray,
        *,
        record_substeps: bool = False,
        forces: np.ndarray | None = None,
    ) -> StepResult:
        """Advance B states through T control periods: ``states`` (B, S), ``targets``
        (B, T, 15) joint setpoint targets (rad), clipped to the joint ranges; ``forces``
        (B, T, 3), when given, pushes the object (N, world frame) through each period."""
        states = self.check_states(states)
        targets = np.asarray(targets, dtype=float)
        n = self.hand.n_joints
        if targets.ndim != 3 or targets.shape[0] != states.shape[0] or targets.shape[2] != n:
            raise UsageError(
                f"targets must have shape (B={states.shape[0]}, T, {n}); got {targets.shape}"
            )
        if not np.all(np.isfinite(targets)):
            raise UsageError("targets contain NaN or infinite values")
        if forces is not None:
            forces = np.asarray(forces, dtype=float)
            expected = (*targets.shape[:2], 3)
            if forces.shape != expected or not np.all(np.isfinite(forces)):
                raise UsageError(
                    f"forces must be finite with shape {expected} (B, T, 3); got {forces.shape}"
                )
        targets = self.hand.clip_to_ranges(targets)
        return self._step(states, targets, record_substeps, forces)

    def readout(self, states: np.ndarray) -> Readout:
        """Readout of B states (B, S); rows of NaN states are NaN."""
        return self._readout(self.check_states(states))

    def check_states(self, states: np.ndarray) -> np.ndarray:
        states = np.asarray(states, dtype=float)
        if states.ndim == 1:
            states = states[None]
        if states.ndim != 2 or states.shape[1] != self.state_size:
            raise UsageError(
                f"{self.name} state vectors must have shape (B, {self.state_size}) or "
                f"({self.state_size},); got {states.shape}"
            )
        return states

    def set_gravity(self, gravity: float) -> None:
        """Set the z component of gravity for every later step (the gravity curriculum)."""
        self.params = replace(self.params, gravity=float(gravity))
        self._apply_gravity()

    def set_servo_limits(self, velocity_limit: float = math.inf, latency: float = 0.0) -> None:
        """Set the controllers' velocity limit and latency for every later step (both act
        in the setpoint profile, not in the compiled model, so they can change any time)."""
        params = replace(self.params, velocity_limit=float(velocity_limit), latency=float(latency))
        params.validate(self.hand)
        self.params = params

    def set_model_limits(self, torque_limit: float | None, friction_scale: float) -> None:
        """Set the joint torque limit (None = the hand's own) and the friction scale for every
        later step (the transfer curriculum); backends that compile them into their model
        implement :meth:`_apply_model_limits`."""
        params = replace(self.params, torque_limit=torque_limit, friction_scale=friction_scale)
        params.validate(self.hand)
        self.params = params
        self._apply_model_limits()

    def _apply_model_limits(self) -> None:
        raise UsageError(
            f"simulator {self.name} cannot change its torque limit or friction after it is "
            "built (the transfer curriculum needs that)"
        )

    @cached_property
    def grasp(self) -> GraspDesign:
        return design_grasp(self.geometry, self.hand)

    @cached_property
    def _initial_state(self) -> np.ndarray:
        final = self.settle_grasp(self.grasp)
        final.setflags(write=False)
        return final

    def settle_grasp(self, design: GraspDesign) -> np.ndarray:
        """The state a grasp design ends in: fingers open around the placed object, closed
        with gravity off, then held with gravity on (:mod:`rxr_bench.grasp`)."""
        state = self.make_state(
            design.q_open,
            np.asarray(design.object_pos),
            np.asarray(design.object_quat),
            setpoint=design.q_open,
            target=design.q_open,
        )
        gravity = self.params.gravity
        periods_close = round(CLOSE_TIME / self.hand.control_dt)
        periods_settle = round(SETTLE_TIME / self.hand.control_dt)
        try:
            self.set_gravity(0.0)
            closing = np.repeat(design.q_close[None, None], periods_close, axis=1)
            state = self.step(state[None], closing).states[0, -1]
            self.set_gravity(gravity)
            holding = np.repeat(design.q_close[None, None], periods_settle, axis=1)
            result = self.step(state[None], holding)
        finally:
            self.set_gravity(gravity)
        if result.diverged[0]:
            raise RuntimeError(f"{self.name}: the {self.geometry.name} grasp diverged")
        return result.states[0, -1].copy()

    def placed_grasp(self, trial: int) -> np.ndarray:
        """The start grasp of trial ``trial`` of a real-hand style protocol: the documented
        grasp closed on an object placed with that trial's seeded error
        (:func:`rxr_bench.grasp.placed`)."""
        return self.settle_grasp(placed(self.grasp, trial))

    def initial_state(self) -> np.ndarray:
        """The object's documented initial grasp (see :mod:`rxr_bench.grasp`), settled in
        this backend under its own physics parameters; a read-only copy."""
        return self._initial_state

    def dropped(self, readout: Readout) -> np.ndarray:
        """True where the object's centre is below the grasp's drop height."""
        return readout.object_pos[..., 2] < self.grasp.drop_height

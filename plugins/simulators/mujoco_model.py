"""What both MuJoCo engines share: the generated model, the state layout and the readout.

The CPU engine (``mujoco_backend``: ``mujoco.rollout``) and MuJoCo Warp
(``mujoco_warp_backend``: batched GPU kernels, or Warp's CPU device) step the same MJCF, so
they share one state vector, and a state from either continues in the other:

    [ mjSTATE_FULLPHYSICS: time, qpos (15 joints, object pos 3, quat 4), qvel (15, lin 3,
      ang 3 in the object frame) | setpoint (15) | target (15) ]

``setpoint`` and ``target`` are the controllers' state (see :mod:`rxr_bench.control`). The
host ``MjModel`` here is the one both engines start from; friction, torque limits and gravity
are applied to it, and an engine that keeps its own copy (Warp's device model) mirrors them
in :meth:`_apply_model_limits` and :meth:`_apply_gravity`. An engine provides the step and
the sensor values; the readout is assembled here from the sensors, identically for both.
"""

from __future__ import annotations

from abc import abstractmethod
from typing import Any

import mujoco
import numpy as np

from rxr_bench.control import setpoint_profile
from rxr_bench.geometry import ObjectGeometry
from rxr_bench.hand import HAND, HandSpec
from rxr_bench.rotations import quat_rotate, quat_to_matrix
from rxr_bench.simulator import MAX_SPEED, PhysicsParams, Readout, Simulator, StepResult
from rxr_bench_plugins.simulators.mjcf import build_mjcf

FULLPHYSICS = mujoco.mjtState.mjSTATE_FULLPHYSICS.value
SENSOR_OFF = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)


class MjcfSimulator(Simulator):
    """A MuJoCo engine's common part: subclasses implement ``_step`` and ``_sensors``."""

    def __init__(
        self,
        geometry: ObjectGeometry,
        hand: HandSpec = HAND,
        params: PhysicsParams | None = None,
    ) -> None:
        super().__init__(geometry, hand, params)
        self.xml = build_mjcf(hand, geometry, self.grasp.object_pos)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self._friction = self.model.geom_friction[:, 0].copy()
        self._forcerange = self.model.actuator_forcerange.copy()
        self._apply_model_limits()
        self._apply_gravity()
        # Sensors are only read by readout(), which switches them on for its forward pass;
        # computing them on every physics step would cost ~15% for nothing.
        self.model.opt.disableflags |= SENSOR_OFF
        self._kinematics = mujoco.MjData(self.model)
        self.n_full = mujoco.mj_stateSize(self.model, FULLPHYSICS)
        nq, nv, nj = self.model.nq, self.model.nv, hand.n_joints
        self._qpos = slice(1, 1 + nq)
        self._qvel = slice(1 + nq, 1 + nq + nv)
        self._setpoint = slice(self.n_full, self.n_full + nj)
        self._target = slice(self.n_full + nj, self.n_full + 2 * nj)
        self._offsets = self.params.offsets(hand)
        self._object_body = self.model.body("object").id
        self._tip_sensor = [self.model.sensor(f"f{i}_tip_force").adr[0] for i in range(5)]
        self._tip_force_index = np.array([[a + 1, a + 2, a + 3] for a in self._tip_sensor]).ravel()
        self._touch_sensors = [
            self.model.sensor(i).adr[0]
            for i in range(self.model.nsensor)
            if self.model.sensor(i).name.endswith("_touch")
        ]

    @abstractmethod
    def _sensors(self, states: np.ndarray) -> np.ndarray:
        """Sensor values (B, nsensordata) of B finite states, the controls at their setpoints."""

    @property
    def state_size(self) -> int:
        return self.n_full + 2 * self.hand.n_joints

    def _apply_gravity(self) -> None:
        if hasattr(self, "model"):
            self.model.opt.gravity[:] = (0.0, 0.0, self.params.gravity)

    def _apply_model_limits(self) -> None:
        self.model.geom_friction[:, 0] = self._friction * self.params.friction_scale
        limit = self.params.torque_limit
        forcerange = self._forcerange if limit is None else np.array([-limit, limit])
        self.model.actuator_forcerange[:] = forcerange

    def object_pose(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        start = self._qpos.start + self.hand.n_joints
        return states[..., start : start + 3], states[..., start + 3 : start + 7]

    def controller_targets(self, states: np.ndarray) -> np.ndarray:
        return states[..., self._target]

    def fingertips(self, q: np.ndarray) -> np.ndarray:
        data = self._kinematics
        data.qpos[: self.hand.n_joints] = q
        mujoco.mj_kinematics(self.model, data)
        return np.array([data.site(f"f{i}_tip").xpos for i in range(self.hand.n_fingers)])

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "mujoco": mujoco.__version__}

    def object_inertia(self) -> tuple[float, np.ndarray]:
        body = self.model.body("object").id
        rot = quat_to_matrix(self.model.body_iquat[body])
        inertia = rot @ np.diag(self.model.body_inertia[body]) @ rot.T
        return float(self.model.body_mass[body]), inertia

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
        nj = self.hand.n_joints
        state = np.zeros(self.state_size)
        quat = np.asarray(object_quat, dtype=float)
        quat = quat / np.linalg.norm(quat)
        qpos = np.concatenate([np.asarray(q, float) + self._offsets, object_pos, quat])
        angvel_world = np.zeros(3) if object_angvel is None else np.asarray(object_angvel)
        angvel_local = quat_rotate(quat * np.array([1, -1, -1, -1]), angvel_world)
        qvel = np.concatenate(
            [
                np.zeros(nj) if qd is None else np.asarray(qd, float),
                np.zeros(3) if object_linvel is None else np.asarray(object_linvel, float),
                angvel_local,
            ]
        )
        state[0] = time
        state[self._qpos] = qpos
        state[self._qvel] = qvel
        q_encoder = np.asarray(q, dtype=float)
        state[self._setpoint] = q_encoder if setpoint is None else setpoint
        state[self._target] = state[self._setpoint] if target is None else target
        return state

    def _profile(self, states: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """The setpoint of every physics step (B, T, substeps, 15) for ``targets``."""
        hand = self.hand
        return setpoint_profile(
            states[:, self._setpoint],
            states[:, self._target],
            targets,
            hand.substeps,
            hand.physics_dt,
            self.params.velocity_limit,
            self.params.latency_steps(hand),
        )

    def _result(
        self,
        states: np.ndarray,
        boundary: np.ndarray,
        profile: np.ndarray,
        targets: np.ndarray,
        substep_qpos: np.ndarray | None,
    ) -> StepResult:
        """The step's result from ``boundary`` (B, T, n_full), the engine's physics state at
        each period's end, and, when substeps are recorded, ``substep_qpos`` (B, T *
        substeps, nq) after every physics step. Every rollout is NaN from its first bad
        period on (non-finite, a speed above MAX_SPEED, or a clock that did not advance by
        the period), never passed off as valid."""
        hand = self.hand
        batch, periods, _ = targets.shape
        out = np.empty((batch, periods, self.state_size))
        out[..., : self.n_full] = boundary
        out[..., self._setpoint] = profile[:, :, -1]
        out[..., self._target] = targets
        expected = states[:, :1] + hand.physics_dt * hand.substeps * np.arange(1, periods + 1)
        qvel = out[..., self._qvel]
        bad_time = np.abs(out[..., 0] - expected) > 0.25 * hand.physics_dt
        bad = ~np.all(np.isfinite(out), axis=-1) | bad_time | (np.abs(qvel).max(-1) > MAX_SPEED)
        diverged = bad.any(axis=1)
        first_bad = np.where(bad.any(axis=1), bad.argmax(axis=1), periods)
        out[np.arange(periods)[None, :] >= first_bad[:, None]] = np.nan
        z = q = None
        if substep_qpos is not None:
            nj = hand.n_joints
            z = substep_qpos[..., nj + 2]
            q = substep_qpos[..., :nj] - self._offsets
        return StepResult(states=out, diverged=diverged, substep_object_z=z, substep_q=q)

    def _readout(self, states: np.ndarray) -> Readout:
        batch = states.shape[0]
        nj = self.hand.n_joints
        tip_force = np.full((batch, 5, 3), np.nan)
        non_tip = np.zeros(batch, dtype=int)
        finite = np.isfinite(states).all(axis=1)
        valid = slice(None) if finite.all() else np.flatnonzero(finite)
        sensors = self._sensors(states[valid])
        if len(sensors):
            found = sensors[:, self._tip_sensor] > 0
            forces = sensors[:, self._tip_force_index].reshape(-1, 5, 3)
            tip_force[valid] = np.where(found[..., None], forces, 0.0)
            non_tip[valid] = sensors[:, self._touch_sensors].sum(axis=1).astype(int)
        qpos, qvel = states[:, self._qpos], states[:, self._qvel]
        quat = qpos[:, nj + 3 : nj + 7]
        magnitude = np.linalg.norm(tip_force, axis=-1)
        return Readout(
            time=states[:, 0],
            q=qpos[:, :nj] - self._offsets,
            qd=qvel[:, :nj],
            setpoint=states[:, self._setpoint],
            target=states[:, self._target],
            tip_contact=magnitude > self.hand.touch_threshold,
            tip_force=tip_force,
            non_tip_contact=non_tip,
            object_pos=qpos[:, nj : nj + 3],
            object_quat=quat,
            object_linvel=qvel[:, nj : nj + 3],
            object_angvel=quat_rotate(quat, qvel[:, nj + 3 : nj + 6]),
        )

"""The MuJoCo backend: exact state get/set and batched steps through ``mujoco.rollout``.

State layout (``state_size`` = 1 + nq + nv + 2 * 15 = 74):

    [ mjSTATE_FULLPHYSICS: time, qpos (15 joints, object pos 3, quat 4), qvel (15, lin 3,
      ang 3 in the object frame) | setpoint (15) | target (15) ]

``setpoint`` and ``target`` are the controllers' state (see :mod:`rxr_bench.control`).

One stepping path. Every control period is one ``rollout`` call on a reusable thread pool,
started from a zero solver warm start; within the period the solver warm-starts as usual.
So the vector at a period boundary alone fixes the future bit for bit: a state restored from
a tree node continues exactly as a straight-through run would (and a period costs ~1.6x less
than with warm-starting disabled altogether, measured on this hand). Results are reproducible
only through this path: ``mj_step`` in a Python loop differs from ``rollout`` by ~1e-11
after 150 steps.
"""

from __future__ import annotations

import re
from collections import Counter

import mujoco
import mujoco.rollout
import numpy as np

from rxr_bench.control import setpoint_profile
from rxr_bench.geometry import ObjectGeometry
from rxr_bench.hand import HAND, HandSpec
from rxr_bench.rotations import quat_rotate, quat_to_matrix
from rxr_bench.simulator import MAX_SPEED, PhysicsParams, Readout, Simulator, StepResult
from rxr_bench_plugins.simulators.mjcf import build_mjcf

FULLPHYSICS = mujoco.mjtState.mjSTATE_FULLPHYSICS.value
CTRL = mujoco.mjtState.mjSTATE_CTRL.value
CTRL_AND_XFRC = CTRL | mujoco.mjtState.mjSTATE_XFRC_APPLIED.value
SENSOR_OFF = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
LOGGED_WARNINGS: Counter[str] = Counter()
"""MuJoCo's warning messages in this process, by kind (digits as N). MuJoCo's own handler
would append them to ``MUJOCO_LOG.TXT`` in the working directory and print them; this
backend counts them instead, and :meth:`MujocoSimulator.warning_counts` reports them."""


def _count_warning(message: str) -> None:
    first = message.split(". ")[0].strip().rstrip(".")
    LOGGED_WARNINGS[re.sub(r"\d+", "N", first)] += 1


mujoco.set_mju_user_warning(_count_warning)
SERIAL_READOUT_MAX = 24
"""Readouts of at most this many states run on the calling thread (see ``_sensors``)."""


class MujocoSimulator(Simulator):
    name = "mujoco"

    def __init__(
        self,
        geometry: ObjectGeometry,
        hand: HandSpec = HAND,
        params: PhysicsParams | None = None,
        nthread: int = 2,
    ) -> None:
        super().__init__(geometry, hand, params)
        self.xml = build_mjcf(hand, geometry, self.grasp.object_pos)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self._friction = self.model.geom_friction[:, 0].copy()
        self._forcerange = self.model.actuator_forcerange.copy()
        self._apply_model_limits()
        self._apply_gravity()
        # Sensors are only read by readout(), which switches them on for its mj_forward;
        # computing them on every physics step of a rollout would cost ~15% for nothing.
        self.model.opt.disableflags |= SENSOR_OFF
        self.nthread = max(0, int(nthread))
        self.datas = [mujoco.MjData(self.model) for _ in range(max(1, self.nthread))]
        self.pool = mujoco.rollout.Rollout(nthread=self.nthread)
        self._serial = mujoco.rollout.Rollout(nthread=0)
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

    def close(self) -> None:
        self.pool.close()
        self._serial.close()

    def warning_counts(self) -> dict[str, int]:
        """The engine's warning counters of this simulator's data, and the warning messages
        MuJoCo logged in this process (``LOGGED_WARNINGS``, which also catches warnings
        raised inside ``rollout``'s own threads)."""
        counts: dict[str, int] = dict(LOGGED_WARNINGS)
        names = [n for n in dir(mujoco.mjtWarning) if n.startswith("mjWARN_")]
        for data in self.datas:
            for name in names:
                number = int(data.warning[int(getattr(mujoco.mjtWarning, name))].number)
                if number:
                    counts[name] = counts.get(name, 0) + number
        return counts

    def object_pose(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        start = self._qpos.start + self.hand.n_joints
        return states[..., start : start + 3], states[..., start + 3 : start + 7]

    def controller_targets(self, states: np.ndarray) -> np.ndarray:
        return states[..., self._target]

    def fingertips(self, q: np.ndarray) -> np.ndarray:
        data = self.datas[0]
        data.qpos[: self.hand.n_joints] = q
        mujoco.mj_kinematics(self.model, data)
        return np.array([data.site(f"f{i}_tip").xpos for i in range(self.hand.n_fingers)])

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

    def _step(
        self,
        states: np.ndarray,
        targets: np.ndarray,
        record_substeps: bool,
        forces: np.ndarray | None,
    ) -> StepResult:
        hand = self.hand
        batch, periods, _ = targets.shape
        n = hand.substeps
        profile = setpoint_profile(
            states[:, self._setpoint],
            states[:, self._target],
            targets,
            n,
            hand.physics_dt,
            self.params.velocity_limit,
            self.params.latency_steps(hand),
        )
        control = profile + self._offsets
        spec = CTRL
        if forces is not None:
            # Perturbations ride in the control vector: [ctrl | xfrc_applied of every body].
            xfrc = np.zeros((batch, periods, n, self.model.nbody, 6))
            xfrc[:, :, :, self._object_body, :3] = forces[:, :, None, :]
            control = np.concatenate([control, xfrc.reshape(batch, periods, n, -1)], axis=-1)
            spec = CTRL_AND_XFRC
        full = np.empty((batch, periods, n, self.n_full))
        # rollout writes into contiguous buffers; inputs are checked above, so skip its checks
        period = np.empty((batch, n, self.n_full))
        sensordata = np.empty((batch, n, self.model.nsensordata))
        start = np.array(states[:, : self.n_full], order="C")
        warmstart = np.zeros((batch, self.model.nv))
        models = [self.model] * batch
        for t in range(periods):
            self.pool.rollout(
                models,
                self.datas,
                start,
                np.ascontiguousarray(control[:, t]),
                initial_warmstart=warmstart,
                state=period,
                sensordata=sensordata,
                nstep=n,
                control_spec=spec,
                skip_checks=True,
            )
            full[:, t] = period
            start[:] = period[:, -1]
        full = full.reshape(batch, periods * n, self.n_full)
        boundary = full[:, n - 1 :: n]
        out = np.empty((batch, periods, self.state_size))
        out[..., : self.n_full] = boundary
        out[..., self._setpoint] = profile[:, :, -1]
        out[..., self._target] = targets
        expected = states[:, :1] + hand.physics_dt * n * np.arange(1, periods + 1)
        qvel = out[..., self._qvel]
        bad_time = np.abs(out[..., 0] - expected) > 0.25 * hand.physics_dt
        bad = ~np.all(np.isfinite(out), axis=-1) | bad_time | (np.abs(qvel).max(-1) > MAX_SPEED)
        diverged = bad.any(axis=1)
        # A diverged rollout is NaN from its first bad period on, never passed off as valid.
        first_bad = np.where(bad.any(axis=1), bad.argmax(axis=1), periods)
        out[np.arange(periods)[None, :] >= first_bad[:, None]] = np.nan
        z = q = None
        if record_substeps:
            nj = hand.n_joints
            z = full[..., self._qpos.start + nj + 2]
            q = full[..., self._qpos.start : self._qpos.start + nj] - self._offsets
        return StepResult(states=out, diverged=diverged, substep_object_z=z, substep_q=q)

    def _sensors(self, states: np.ndarray) -> np.ndarray:
        """Sensor values of B finite states (B, nsensordata): a one-step rollout records the
        sensors of its initial state (computed by the step's mj_forward before integrating),
        so this is mj_forward for the whole batch, in C. Small batches (an environment's
        step, its resets) run on the calling thread: waking the pool costs more than it
        saves below ~24 copies (16 copies: 0.25 ms serial against 0.33 ms on the pool)."""
        batch = len(states)
        sensordata = np.empty((batch, 1, self.model.nsensordata))
        if batch == 0:
            return sensordata[:, 0]
        serial = batch <= SERIAL_READOUT_MAX
        pool, datas = (self._serial, self.datas[:1]) if serial else (self.pool, self.datas)
        self.model.opt.disableflags &= ~SENSOR_OFF
        try:
            pool.rollout(
                [self.model] * batch,
                datas,
                np.ascontiguousarray(states[:, : self.n_full]),
                np.ascontiguousarray(states[:, None, self._setpoint] + self._offsets),
                initial_warmstart=np.zeros((batch, self.model.nv)),
                sensordata=sensordata,
                nstep=1,
                control_spec=CTRL,
                skip_checks=True,
            )
        finally:
            self.model.opt.disableflags |= SENSOR_OFF
        return sensordata[:, 0]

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

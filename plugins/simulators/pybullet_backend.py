"""The PyBullet backend: one DIRECT client per worker, exact state restore.

State layout (``state_size`` = 90):

    [ time | q (15, joint positions) | qd (15) | object pos (3) | object quat (4, w x y z,
      of the object frame, not Bullet's inertial frame) | object linear velocity (3, world) |
      object angular velocity (3, world) | setpoint (15) | target (15) |
      tip forces (5 x 3, from the last physics step) | non-fingertip contacts (1) ]

The last 16 entries are sensor readings carried with the state (Bullet has no way to solve
contact forces without stepping); setting a state ignores them.

Known traps of restoring Bullet states, and what is done about each:
- sleeping: disabled on every body, or a resting object freezes and ignores a restored velocity;
- motors: URDF joints come with velocity motors that fight explicit torques; they are
  disabled once (force 0) and the PD law is applied as explicit torques every step, so no motor
  target survives a restore;
- the contact cache: Bullet keeps contact manifolds (and their warm-start impulses) between
  steps, which a restore does not reset; every control period therefore starts by restoring
  the state from the vector and flushing the cache (the object is moved away, collision
  detection drops its pairs, the object is put back), so a trajectory run straight through
  and one restored mid-way take exactly the same path;
- default damping: Bullet adds 0.04 linear and angular damping to every body; set to 0, as in
  MuJoCo.

The PD law matches MuJoCo's ``position`` actuator: ``tau = kp (setpoint - q) - kd qd``,
clipped to the torque limit (explicit here, implicit in velocity in MuJoCo).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import shutil
import tempfile
import weakref
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from importlib.metadata import version
from typing import Any

import numpy as np

from rxr_bench.control import setpoint_profile
from rxr_bench.geometry import ObjectGeometry
from rxr_bench.hand import HAND, HandSpec
from rxr_bench.simulator import MAX_SPEED, PhysicsParams, Readout, Simulator, StepResult
from rxr_bench_plugins.simulators.urdf import build_hand_urdf, build_object_urdf

NJ = 15
T, Q, QD, POS, QUAT, LIN, ANG = 0, 1, 16, 31, 34, 38, 41
SETPOINT, TARGET, FORCE, NONTIP = 44, 59, 74, 89
STATE_SIZE = 90
FAR = (100.0, 100.0, 100.0)


def _import_pybullet():
    """Import pybullet without its build-time banner on stderr."""
    with open(os.devnull, "w") as devnull:
        saved = os.dup(2)
        try:
            os.dup2(devnull.fileno(), 2)
            import pybullet
        finally:
            os.dup2(saved, 2)
            os.close(saved)
    return pybullet


@dataclass(frozen=True)
class _WorldConfig:
    hand_urdf: str
    object_urdf: str
    hand: HandSpec
    params: PhysicsParams


def _xyzw(q: np.ndarray) -> tuple[float, float, float, float]:
    return (float(q[1]), float(q[2]), float(q[3]), float(q[0]))


def _wxyz(q: tuple[float, ...]) -> np.ndarray:
    return np.array([q[3], q[0], q[1], q[2]])


class _World:
    """One PyBullet client holding the hand and the object."""

    def __init__(self, config: _WorldConfig) -> None:
        p = _import_pybullet()
        self.p = p
        self.config = config
        hand, params = config.hand, config.params
        self.client = p.connect(p.DIRECT)
        cid = self.client
        p.setPhysicsEngineParameter(
            fixedTimeStep=hand.physics_dt,
            numSubSteps=0,
            deterministicOverlappingPairs=1,
            physicsClientId=cid,
        )
        # Without URDF_USE_INERTIA_FROM_FILE Bullet recomputes inertia from collision shapes.
        flags = p.URDF_USE_INERTIA_FROM_FILE
        self.hand_id = p.loadURDF(
            config.hand_urdf, useFixedBase=True, flags=flags, physicsClientId=cid
        )
        self.object_id = p.loadURDF(config.object_urdf, flags=flags, physicsClientId=cid)
        self.joints = list(range(NJ))
        friction = hand.friction * params.friction_scale
        self.friction = friction
        # Per-link and per-body settings go in separate calls: changeDynamics silently ignores
        # a whole call that mixes body-only keys (damping, activation) with a link index.
        for body, links in ((self.hand_id, self.joints), (self.object_id, [])):
            p.changeDynamics(
                body,
                -1,
                linearDamping=0.0,
                angularDamping=0.0,
                activationState=p.ACTIVATION_STATE_DISABLE_SLEEPING,
                physicsClientId=cid,
            )
            for link in [-1, *links]:
                p.changeDynamics(
                    body,
                    link,
                    lateralFriction=friction,
                    spinningFriction=0.005,
                    rollingFriction=0.0001,
                    physicsClientId=cid,
                )
            for link in links:
                p.changeDynamics(body, link, jointDamping=0.0, physicsClientId=cid)
        p.setJointMotorControlArray(
            self.hand_id, self.joints, p.VELOCITY_CONTROL, forces=[0.0] * NJ, physicsClientId=cid
        )
        info = p.getDynamicsInfo(self.object_id, -1, physicsClientId=cid)
        self.local_inertial = (info[3], info[4])
        self.mass = info[0]
        self.inertia_diagonal = np.array(info[2])
        self.tip_links = [3 * i + 2 for i in range(5)]
        self.tip_offset = np.array([0.0, 0.0, -hand.distal.length])
        self.gravity = None
        self.set_gravity(params.gravity)
        self.offsets = params.offsets(hand)
        self.limit = params.torque_limit if params.torque_limit is not None else hand.torque_limit

    def set_limits(self, torque_limit: float | None, friction_scale: float) -> None:
        """The transfer curriculum's torque limit and friction (changes only)."""
        hand = self.config.hand
        self.limit = torque_limit if torque_limit is not None else hand.torque_limit
        friction = hand.friction * friction_scale
        if friction != self.friction:
            for body, links in ((self.hand_id, self.joints), (self.object_id, [])):
                for link in [-1, *links]:
                    self.p.changeDynamics(
                        body, link, lateralFriction=friction, physicsClientId=self.client
                    )
            self.friction = friction

    def set_gravity(self, gravity: float) -> None:
        if gravity != self.gravity:
            self.p.setGravity(0.0, 0.0, gravity, physicsClientId=self.client)
            self.gravity = gravity

    # -- state -------------------------------------------------------------------------
    def set_state(self, state: np.ndarray) -> None:
        p, cid = self.p, self.client
        for j in self.joints:
            p.resetJointState(
                self.hand_id, j, float(state[Q + j]), float(state[QD + j]), physicsClientId=cid
            )
        # Flush the contact cache: move the object out of reach, let the broadphase drop its
        # pairs (and their manifolds), then put it where the state says.
        p.resetBasePositionAndOrientation(self.object_id, FAR, (0, 0, 0, 1), physicsClientId=cid)
        p.performCollisionDetection(physicsClientId=cid)
        com_pos, com_orn = p.multiplyTransforms(
            state[POS : POS + 3].tolist(), _xyzw(state[QUAT : QUAT + 4]), *self.local_inertial
        )
        p.resetBasePositionAndOrientation(self.object_id, com_pos, com_orn, physicsClientId=cid)
        angvel = state[ANG : ANG + 3]
        lever = np.asarray(com_pos) - state[POS : POS + 3]
        linvel = state[LIN : LIN + 3] + np.cross(angvel, lever)
        p.resetBaseVelocity(self.object_id, linvel.tolist(), angvel.tolist(), physicsClientId=cid)

    def object_pose(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        p, cid = self.p, self.client
        com_pos, com_orn = p.getBasePositionAndOrientation(self.object_id, physicsClientId=cid)
        inv_pos, inv_orn = p.invertTransform(*self.local_inertial)
        pos, orn = p.multiplyTransforms(com_pos, com_orn, inv_pos, inv_orn)
        linvel, angvel = p.getBaseVelocity(self.object_id, physicsClientId=cid)
        angvel = np.asarray(angvel)
        lever = np.asarray(com_pos) - np.asarray(pos)
        origin_vel = np.asarray(linvel) - np.cross(angvel, lever)
        return np.asarray(pos), _wxyz(orn), origin_vel, angvel

    def contacts(self) -> tuple[np.ndarray, int]:
        """Net force of each fingertip on the object (5, 3), and the non-fingertip count."""
        p = self.p
        forces = np.zeros((5, 3))
        non_tip = 0
        points = p.getContactPoints(self.hand_id, self.object_id, physicsClientId=self.client)
        tip_centres = {}
        for point in points:
            link, distance = point[3], point[8]
            if distance > 0.0:
                continue
            finger = self.tip_finger(link, np.asarray(point[5]), tip_centres)
            if finger is None:
                non_tip += 1
                continue
            normal_on_object = np.asarray(point[7])  # from the object towards the hand
            force = -point[9] * normal_on_object
            force -= point[10] * np.asarray(point[11]) + point[12] * np.asarray(point[13])
            forces[finger] += force
        return forces, non_tip

    def tip_finger(self, link: int, position: np.ndarray, cache: dict) -> int | None:
        """Which finger's tip sphere a contact on ``link`` lies on, if any."""
        if link not in self.tip_links:
            return None
        if link not in cache:
            state = self.p.getLinkState(self.hand_id, link, physicsClientId=self.client)
            frame_pos, frame_orn = np.asarray(state[4]), state[5]
            rot = np.asarray(self.p.getMatrixFromQuaternion(frame_orn)).reshape(3, 3)
            cache[link] = frame_pos + rot @ self.tip_offset
        radius = self.config.hand.tip_radius
        if np.linalg.norm(position - cache[link]) <= radius + 1e-3:
            return self.tip_links.index(link)
        return None

    def capture(self, time: float, out: np.ndarray) -> None:
        p, cid = self.p, self.client
        joint_states = p.getJointStates(self.hand_id, self.joints, physicsClientId=cid)
        out[T] = time
        out[Q : Q + NJ] = [s[0] for s in joint_states]
        out[QD : QD + NJ] = [s[1] for s in joint_states]
        pos, quat, linvel, angvel = self.object_pose()
        out[POS : POS + 3], out[QUAT : QUAT + 4] = pos, quat
        out[LIN : LIN + 3], out[ANG : ANG + 3] = linvel, angvel
        forces, non_tip = self.contacts()
        out[FORCE : FORCE + 15] = forces.ravel()
        out[NONTIP] = non_tip

    # -- stepping ----------------------------------------------------------------------
    def run(
        self,
        state: np.ndarray,
        profile: np.ndarray,
        targets: np.ndarray,
        record: bool,
        forces: np.ndarray | None = None,
    ) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray] | None]:
        """Run one state through ``profile`` (T, substeps, 15), pushing the object with
        ``forces`` (T, 3) when given; states after each period, and with ``record`` the
        object height and joint positions after every physics step."""
        p, cid = self.p, self.client
        hand = self.config.hand
        periods, substeps, _ = profile.shape
        out = np.full((periods, STATE_SIZE), np.nan)
        z = np.full(periods * substeps, np.nan) if record else None
        q_steps = np.full((periods * substeps, NJ), np.nan) if record else None
        current = state.copy()
        kp, kd, limit = hand.kp, hand.kd, self.limit
        for t in range(periods):
            self.set_state(current)
            time = float(current[T])
            for k in range(substeps):
                joint_states = p.getJointStates(self.hand_id, self.joints, physicsClientId=cid)
                q = np.fromiter((s[0] for s in joint_states), float, NJ)
                qd = np.fromiter((s[1] for s in joint_states), float, NJ)
                tau = np.clip(kp * (profile[t, k] + self.offsets - q) - kd * qd, -limit, limit)
                p.setJointMotorControlArray(
                    self.hand_id, self.joints, p.TORQUE_CONTROL, forces=tau, physicsClientId=cid
                )
                if forces is not None:  # cleared by every stepSimulation, so set each step
                    com = p.getBasePositionAndOrientation(self.object_id, physicsClientId=cid)
                    p.applyExternalForce(
                        self.object_id, -1, forces[t], com[0], p.WORLD_FRAME, physicsClientId=cid
                    )
                p.stepSimulation(physicsClientId=cid)
                if record:
                    z[t * substeps + k] = p.getBasePositionAndOrientation(
                        self.object_id, physicsClientId=cid
                    )[0][2]
                    after = p.getJointStates(self.hand_id, self.joints, physicsClientId=cid)
                    q_steps[t * substeps + k] = [s[0] for s in after] - self.offsets
            time += substeps * hand.physics_dt
            self.capture(time, current)
            current[SETPOINT : SETPOINT + NJ] = profile[t, -1]
            current[TARGET : TARGET + NJ] = targets[t]
            speeds = np.abs(np.concatenate([current[QD : QD + NJ], current[LIN : ANG + 3]]))
            if not np.all(np.isfinite(current)) or speeds.max() > MAX_SPEED:
                break
            out[t] = current
        return out, (z, q_steps) if record else None


_WORKER: _World | None = None


def _worker_init(config: _WorldConfig) -> None:
    global _WORKER
    _WORKER = _World(config)


def _worker_run(args: tuple) -> list[tuple[np.ndarray, tuple[np.ndarray, np.ndarray] | None]]:
    states, profiles, targets, record, (gravity, limit, friction), forces = args
    assert _WORKER is not None
    _WORKER.set_gravity(gravity)
    _WORKER.set_limits(limit, friction)
    pushes = [None] * len(states) if forces is None else list(forces)
    return [
        _WORKER.run(s, prof, tgt, record, f)
        for s, prof, tgt, f in zip(states, profiles, targets, pushes, strict=True)
    ]


class PybulletSimulator(Simulator):
    name = "pybullet"

    def __init__(
        self,
        geometry: ObjectGeometry,
        hand: HandSpec = HAND,
        params: PhysicsParams | None = None,
        nworkers: int = 0,
    ) -> None:
        super().__init__(geometry, hand, params)
        self._dir = tempfile.mkdtemp(prefix="rxr-bench-urdf-")
        self._cleanup = weakref.finalize(self, shutil.rmtree, self._dir, True)
        hand_path = os.path.join(self._dir, "hand.urdf")
        object_path = os.path.join(self._dir, f"{geometry.name}.urdf")
        with open(hand_path, "w") as f:
            f.write(build_hand_urdf(hand))
        with open(object_path, "w") as f:
            f.write(build_object_urdf(geometry, hand.friction * self.params.friction_scale))
        self._config = _WorldConfig(hand_path, object_path, hand, self.params)
        self.world = _World(self._config)
        self.nworkers = max(0, int(nworkers))
        self._pool: ProcessPoolExecutor | None = None

    @property
    def state_size(self) -> int:
        return STATE_SIZE

    def _apply_gravity(self) -> None:
        if hasattr(self, "world"):
            self.world.set_gravity(self.params.gravity)

    def _apply_model_limits(self) -> None:
        self.world.set_limits(self.params.torque_limit, self.params.friction_scale)

    def _executor(self) -> ProcessPoolExecutor:
        if self._pool is None:
            self._pool = ProcessPoolExecutor(
                self.nworkers,
                mp_context=multiprocessing.get_context("spawn"),
                initializer=_worker_init,
                initargs=(self._config,),
            )
        return self._pool

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
            self._pool = None
        with contextlib.suppress(Exception):
            self.world.p.disconnect(physicsClientId=self.world.client)
        self._cleanup()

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
        state = np.zeros(STATE_SIZE)
        quat = np.asarray(object_quat, dtype=float)
        state[T] = time
        state[Q : Q + NJ] = np.asarray(q, float) + self.params.offsets(self.hand)
        state[QD : QD + NJ] = 0.0 if qd is None else qd
        state[POS : POS + 3] = object_pos
        state[QUAT : QUAT + 4] = quat / np.linalg.norm(quat)
        state[LIN : LIN + 3] = 0.0 if object_linvel is None else object_linvel
        state[ANG : ANG + 3] = 0.0 if object_angvel is None else object_angvel
        state[SETPOINT : SETPOINT + NJ] = q if setpoint is None else setpoint
        state[TARGET : TARGET + NJ] = state[SETPOINT : SETPOINT + NJ] if target is None else target
        # Sensor fields: contacts of the geometry as placed (forces unknown until a step).
        self.world.set_state(state)
        self.world.p.performCollisionDetection(physicsClientId=self.world.client)
        forces, non_tip = self.world.contacts()
        state[FORCE : FORCE + 15] = forces.ravel()
        state[NONTIP] = non_tip
        return state

    def _step(
        self,
        states: np.ndarray,
        targets: np.ndarray,
        record_substeps: bool,
        forces: np.ndarray | None,
    ) -> StepResult:
        hand = self.hand
        batch = targets.shape[0]
        profile = setpoint_profile(
            states[:, SETPOINT : SETPOINT + NJ],
            states[:, TARGET : TARGET + NJ],
            targets,
            hand.substeps,
            hand.physics_dt,
            self.params.velocity_limit,
            self.params.latency_steps(hand),
        )
        if self.nworkers > 0 and batch > 1:
            chunks = np.array_split(np.arange(batch), min(self.nworkers, batch))
            jobs = [
                (
                    states[c],
                    profile[c],
                    targets[c],
                    record_substeps,
                    (self.params.gravity, self.params.torque_limit, self.params.friction_scale),
                    None if forces is None else forces[c],
                )
                for c in chunks
            ]
            results = [r for part in self._executor().map(_worker_run, jobs) for r in part]
        else:
            results = [
                self.world.run(
                    states[b],
                    profile[b],
                    targets[b],
                    record_substeps,
                    None if forces is None else forces[b],
                )
                for b in range(batch)
            ]
        out = np.stack([r[0] for r in results])
        z = q = None
        if record_substeps:
            z = np.stack([r[1][0] for r in results])
            q = np.stack([r[1][1] for r in results])
        diverged = ~np.all(np.isfinite(out[:, -1]), axis=-1)
        return StepResult(states=out, diverged=diverged, substep_object_z=z, substep_q=q)

    def _readout(self, states: np.ndarray) -> Readout:
        offsets = self.params.offsets(self.hand)
        forces = states[:, FORCE : FORCE + 15].reshape(-1, 5, 3)
        return Readout(
            time=states[:, T],
            q=states[:, Q : Q + NJ] - offsets,
            qd=states[:, QD : QD + NJ],
            setpoint=states[:, SETPOINT : SETPOINT + NJ],
            target=states[:, TARGET : TARGET + NJ],
            tip_contact=np.linalg.norm(forces, axis=-1) > self.hand.touch_threshold,
            tip_force=forces,
            non_tip_contact=np.nan_to_num(states[:, NONTIP]).astype(int),
            object_pos=states[:, POS : POS + 3],
            object_quat=states[:, QUAT : QUAT + 4],
            object_linvel=states[:, LIN : LIN + 3],
            object_angvel=states[:, ANG : ANG + 3],
        )

    def object_pose(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return states[..., POS : POS + 3], states[..., QUAT : QUAT + 4]

    def controller_targets(self, states: np.ndarray) -> np.ndarray:
        return states[..., TARGET : TARGET + NJ]

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "pybullet": version("pybullet")}

    def object_inertia(self) -> tuple[float, np.ndarray]:
        p = self.world.p
        rot = np.asarray(p.getMatrixFromQuaternion(self.world.local_inertial[1])).reshape(3, 3)
        return self.world.mass, rot @ np.diag(self.world.inertia_diagonal) @ rot.T

    def fingertips(self, q: np.ndarray) -> np.ndarray:
        p, world = self.world.p, self.world
        for j in world.joints:
            p.resetJointState(world.hand_id, j, float(q[j]), 0.0, physicsClientId=world.client)
        tips = np.empty((5, 3))
        for i, link in enumerate(world.tip_links):
            state = p.getLinkState(
                world.hand_id, link, computeForwardKinematics=True, physicsClientId=world.client
            )
            rot = np.asarray(p.getMatrixFromQuaternion(state[5])).reshape(3, 3)
            tips[i] = np.asarray(state[4]) + rot @ world.tip_offset
        return tips

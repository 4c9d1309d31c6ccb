"""The MuJoCo Warp backend: the same MJCF stepped by MuJoCo Warp, batched over many copies.

MuJoCo Warp (``mujoco-warp``, on NVIDIA's Warp) runs one batch of "worlds" per kernel
launch, on a CUDA GPU or on Warp's CPU device (slow, for development and tests without a
GPU). It needs the ``gpu`` extra: ``pip install 'rxr-bench[gpu]'``.

The model, the state layout and the readout are :mod:`mujoco_model`'s, shared with the CPU
engine, so a state from one backend continues in the other. What differs:

- **float32.** MuJoCo Warp computes in single precision; states come back as float64
  vectors of float32 values. Trajectories agree with the CPU engine's to about 1e-5 rad
  over 2 s from the grasp (``tests/test_mujoco_warp.py`` states the bounds), never
  bit for bit, and contact-rich motion lets the two drift apart as any two engines do.
- **The period as one device program.** Each ``step`` uploads the batch's states and the
  setpoint of every physics step once, steps every world through all the periods on the
  device (the setpoints copied in on the device between physics steps, the solver's warm
  start zeroed at each period boundary as the CPU engine does), and downloads the
  boundary states once. Only what ``record_substeps`` asks for is kept per physics step.
- **The clock.** The simulation time is kept on the host (float32 would lose 2 ms steps
  after a few minutes); no physics here depends on it.
- **Capacity.** Contacts and constraint rows are allocated per world (``nconmax``,
  ``njmax``). A world that overflows them is reported as diverged (its physics would be
  wrong) and counted in :meth:`warning_counts`, never passed off as valid.

On the CPU device each physics step costs ~10 ms of kernel launches whatever the batch
(0.3-1.4k physics steps/s at 8-32 worlds on 2 cores, against the CPU engine's 37-66k); this
backend pays off on a GPU with thousands of copies (``benchmarks/gpu_speed.py``).
"""

from __future__ import annotations

from collections import Counter, OrderedDict
from importlib.metadata import version
from typing import Any

import mujoco_warp as mjw
import numpy as np
import warp as wp

from rxr_bench.errors import UsageError
from rxr_bench.geometry import ObjectGeometry
from rxr_bench.hand import HAND, HandSpec
from rxr_bench.simulator import PhysicsParams, StepResult
from rxr_bench_plugins.simulators.mujoco_model import SENSOR_OFF, MjcfSimulator

wp.config.log_level = wp.LOG_WARNING  # no line per compiled kernel module
DATA_CACHE = 6
"""Device data kept for this many world counts (powers of two: see :func:`worlds_for`)."""
FATAL_OVERFLOW = int(
    mjw.OverflowType.NEFC
    | mjw.OverflowType.NJMAX_NNZ
    | mjw.OverflowType.BROADPHASE
    | mjw.OverflowType.NARROWPHASE
    | mjw.OverflowType.CCD
)
"""Overflows that drop contacts or constraint rows, so the world's physics is wrong."""


def worlds_for(batch: int) -> int:
    """Worlds a batch of ``batch`` states runs in: the next power of two, so the batch sizes
    a run steps (the G-RRT's holds vary with its valid candidates) share a few device data
    allocations. Padding worlds repeat the first state; worlds never interact."""
    return 1 << max(0, batch - 1).bit_length()


def padded(values: np.ndarray, worlds: int, axis: int = 0) -> np.ndarray:
    """``values`` with its ``axis`` filled to ``worlds`` by repeating its first entry."""
    extra = worlds - values.shape[axis]
    if extra == 0:
        return values
    first = np.take(values, [0], axis=axis)
    return np.concatenate([values, np.repeat(first, extra, axis=axis)], axis=axis)


def resolve_device(name: str) -> Any:
    """The Warp device for ``name``: ``auto`` (the first CUDA GPU, else the CPU), ``cpu``,
    ``cuda`` or ``cuda:N``."""
    if name == "auto":
        name = "cuda" if wp.get_cuda_device_count() > 0 else "cpu"
    valid = ["auto", "cpu"] + [f"cuda:{i}" for i in range(wp.get_cuda_device_count())]
    if name != "cpu" and not wp.get_cuda_device_count():
        raise UsageError(f"mujoco_warp device {name!r}: Warp finds no CUDA GPU; valid: auto, cpu")
    try:
        return wp.get_device(name)
    except (RuntimeError, ValueError):
        known = ", ".join(valid)
        raise UsageError(f"mujoco_warp device {name!r} is unknown; valid: {known}") from None


class MujocoWarpSimulator(MjcfSimulator):
    name = "mujoco_warp"

    def __init__(
        self,
        geometry: ObjectGeometry,
        hand: HandSpec = HAND,
        params: PhysicsParams | None = None,
        device: str = "auto",
        nconmax: int = 32,
        njmax: int = 128,
    ) -> None:
        if nconmax < 1 or njmax < 1:
            raise UsageError(
                f"mujoco_warp nconmax and njmax must be positive, got {nconmax} and {njmax}"
            )
        self.device = resolve_device(device)
        super().__init__(geometry, hand, params)
        self.nconmax, self.njmax = int(nconmax), int(njmax)
        with wp.ScopedDevice(self.device):
            self._step_model = mjw.put_model(self.model)
            self.model.opt.disableflags &= ~SENSOR_OFF
            try:
                self._read_model = mjw.put_model(self.model)
            finally:
                self.model.opt.disableflags |= SENSOR_OFF
        self._datas: OrderedDict[int, Any] = OrderedDict()
        self._warnings: Counter[str] = Counter()
        self._sync_device_model()

    def describe(self) -> dict[str, Any]:
        return {
            **super().describe(),
            "device": str(self.device),
            "device_name": str(getattr(self.device, "name", self.device)),
            "warp": wp.__version__,
            "mujoco_warp": version("mujoco-warp"),
            "nconmax": self.nconmax,
            "njmax": self.njmax,
        }

    @property
    def parallel_width(self) -> int:
        """Every world of a batch runs in the same kernel launches: a batch costs about what
        one world does (on the CPU device too, where launches dominate)."""
        return 1 << 20

    def resident(self, n: int, graph: bool | None = None) -> Any:
        """``n`` worlds kept on the device between control periods (``WarpWorlds``; on a
        CUDA device each period one captured graph unless ``graph`` is False)."""
        from rxr_bench_plugins.simulators.mujoco_warp_resident import WarpWorlds

        return WarpWorlds(self, n, graph)

    # -- the device model follows the host model ----------------------------------------
    def _apply_gravity(self) -> None:
        super()._apply_gravity()
        self._sync_device_model()

    def _apply_model_limits(self) -> None:
        super()._apply_model_limits()
        self._sync_device_model()

    def _sync_device_model(self) -> None:
        if not hasattr(self, "_read_model"):
            return  # still in the base constructor; put_model copies the host model
        gravity = np.asarray(self.model.opt.gravity, dtype=np.float32)[None]
        friction = np.asarray(self.model.geom_friction, dtype=np.float32)[None]
        forcerange = np.asarray(self.model.actuator_forcerange, dtype=np.float32)[None]
        for model in (self._step_model, self._read_model):
            model.opt.gravity.assign(gravity)
            model.geom_friction.assign(friction)
            model.actuator_forcerange.assign(forcerange)

    def _data(self, batch: int) -> Any:
        """Device data for ``batch`` worlds (cached for the last DATA_CACHE counts)."""
        data = self._datas.pop(batch, None)
        if data is None:
            with wp.ScopedDevice(self.device):
                data = mjw.make_data(
                    self.model, nworld=batch, nconmax=self.nconmax, njmax=self.njmax
                )
            while len(self._datas) >= DATA_CACHE:
                self._datas.popitem(last=False)
        self._datas[batch] = data
        return data

    def warning_counts(self) -> dict[str, int]:
        """Worlds whose contacts, constraints or solver iterations overflowed, by kind,
        counted once per world and step call."""
        return dict(self._warnings)

    def _load(self, data: Any, states: np.ndarray, controls: np.ndarray) -> None:
        """Put B states and their controls into ``data``, from a zero warm start."""
        data.qpos.assign(np.ascontiguousarray(states[:, self._qpos], dtype=np.float32))
        data.qvel.assign(np.ascontiguousarray(states[:, self._qvel], dtype=np.float32))
        data.ctrl.assign(np.ascontiguousarray(controls, dtype=np.float32))
        data.qacc_warmstart.zero_()
        data.xfrc_applied.zero_()
        data.overflow.zero_()

    def _count_overflows(self, data: Any, asked: int) -> np.ndarray:
        """True for the first ``asked`` worlds whose physics is wrong; their every overflow
        counted by kind (padding worlds are not counted)."""
        flags = data.overflow.numpy()[:asked]
        for kind in mjw.OverflowType:
            hits = int(np.count_nonzero(flags & int(kind)))
            if hits:
                self._warnings[f"overflow_{str(kind.name).lower()}"] += hits
        return (flags & FATAL_OVERFLOW) != 0

    def _step(
        self,
        states: np.ndarray,
        targets: np.ndarray,
        record_substeps: bool,
        forces: np.ndarray | None,
    ) -> StepResult:
        asked, periods, _ = targets.shape
        n = self.hand.substeps
        nq, nv, nj = self.model.nq, self.model.nv, self.hand.n_joints
        profile = self._profile(states, targets)
        batch = worlds_for(asked)
        control = np.ascontiguousarray(
            padded((profile + self._offsets).transpose(1, 2, 0, 3), batch, axis=2),
            dtype=np.float32,
        )  # (T, n, worlds, 15): one physics step's controls are contiguous
        with wp.ScopedDevice(self.device):
            data = self._data(batch)
            self._load(data, padded(states, batch), control[0, 0])
            controls = wp.array(control.ravel(), dtype=float)
            pushes = None
            if forces is not None:
                xfrc = np.zeros((periods, batch, self.model.nbody, 6), dtype=np.float32)
                xfrc[:, :asked, self._object_body, :3] = forces.transpose(1, 0, 2)
                pushes = wp.array(xfrc.reshape(-1, 6), dtype=wp.spatial_vector)
            kept = periods * n if record_substeps else periods
            qpos_out = wp.empty(kept * batch * nq, dtype=float)
            qvel_out = wp.empty(periods * batch * nv, dtype=float)
            per_control, per_push, per_qpos = batch * nj, batch * self.model.nbody, batch * nq
            for t in range(periods):
                data.qacc_warmstart.zero_()
                if pushes is not None:
                    wp.copy(data.xfrc_applied, pushes, src_offset=t * per_push, count=per_push)
                for k in range(n):
                    step = t * n + k
                    wp.copy(data.ctrl, controls, src_offset=step * per_control, count=per_control)
                    mjw.step(self._step_model, data)
                    if record_substeps:
                        wp.copy(qpos_out, data.qpos, dest_offset=step * per_qpos, count=per_qpos)
                if not record_substeps:
                    wp.copy(qpos_out, data.qpos, dest_offset=t * per_qpos, count=per_qpos)
                wp.copy(qvel_out, data.qvel, dest_offset=t * batch * nv, count=batch * nv)
            qpos = qpos_out.numpy().astype(float).reshape(kept, batch, nq)[:, :asked]
            qvel = qvel_out.numpy().astype(float).reshape(periods, batch, nv)[:, :asked]
            qpos, qvel = qpos.transpose(1, 0, 2), qvel.transpose(1, 0, 2)
            broken = self._count_overflows(data, asked)
        boundary = np.empty((asked, periods, self.n_full))
        boundary[..., 0] = states[:, :1] + self.hand.physics_dt * n * np.arange(1, periods + 1)
        boundary[..., self._qpos] = qpos[:, n - 1 :: n] if record_substeps else qpos
        boundary[..., self._qvel] = qvel
        boundary[broken] = np.nan
        return self._result(states, boundary, profile, targets, qpos if record_substeps else None)

    def _sensors(self, states: np.ndarray) -> np.ndarray:
        """Sensor values of B finite states: one forward pass of the sensing model."""
        asked = len(states)
        if asked == 0:
            return np.empty((0, self.model.nsensordata))
        states = padded(states, worlds_for(asked))
        with wp.ScopedDevice(self.device):
            data = self._data(len(states))
            self._load(data, states, states[:, self._setpoint] + self._offsets)
            mjw.forward(self._read_model, data)
            return data.sensordata.numpy().astype(float)[:asked]

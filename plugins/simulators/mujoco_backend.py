"""The MuJoCo backend: exact state get/set and batched steps through ``mujoco.rollout``.

The model, the state layout and the readout are :mod:`mujoco_model`'s, shared with the
MuJoCo Warp backend.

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

from rxr_bench.geometry import ObjectGeometry
from rxr_bench.hand import HAND, HandSpec
from rxr_bench.simulator import PhysicsParams, StepResult
from rxr_bench_plugins.simulators.mujoco_model import SENSOR_OFF, MjcfSimulator

CTRL = mujoco.mjtState.mjSTATE_CTRL.value
CTRL_AND_XFRC = CTRL | mujoco.mjtState.mjSTATE_XFRC_APPLIED.value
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


class MujocoSimulator(MjcfSimulator):
    name = "mujoco"

    def __init__(
        self,
        geometry: ObjectGeometry,
        hand: HandSpec = HAND,
        params: PhysicsParams | None = None,
        nthread: int = 2,
    ) -> None:
        super().__init__(geometry, hand, params)
        self.nthread = max(0, int(nthread))
        self.datas = [mujoco.MjData(self.model) for _ in range(max(1, self.nthread))]
        self.pool = mujoco.rollout.Rollout(nthread=self.nthread)
        self._serial = mujoco.rollout.Rollout(nthread=0)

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

    def _step(
        self,
        states: np.ndarray,
        targets: np.ndarray,
        record_substeps: bool,
        forces: np.ndarray | None,
    ) -> StepResult:
        batch, periods, _ = targets.shape
        n = self.hand.substeps
        profile = self._profile(states, targets)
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
        substeps = full[..., self._qpos] if record_substeps else None
        return self._result(states, full[:, n - 1 :: n], profile, targets, substeps)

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

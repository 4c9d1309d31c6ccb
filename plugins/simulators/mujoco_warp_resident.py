"""MuJoCo Warp worlds that stay on the device between control periods.

:meth:`MujocoWarpSimulator.resident` returns :class:`WarpWorlds`: ``n`` worlds whose physics
state lives in one MuJoCo Warp ``Data`` on the simulator's device for as long as training
runs. Torch sees the device arrays through Warp's interop (``wp.to_torch``: the same memory,
no copy), so the resident environment (:mod:`rxr_bench.envs.resident`) reads readouts and
writes controls as torch tensors on the device, and nothing of the physics crosses to the
host per control period. The host path (:meth:`MujocoWarpSimulator.step`) uploads every
state and downloads every result each period instead.

A period here is what one host ``step`` of one period does, on the same device, in the same
order: the solver's warm start zeroed, the controls of every physics step from the same
setpoint profile (:mod:`rxr_bench.control`; velocity limit and latency included), then a
forward pass of the sensing model for the readout. ``tests/test_mujoco_warp.py`` steps
both paths from the same states with the same actions on Warp's CPU device and finds the
same physics states, and rewards and observations equal to float64 rounding.

On a CUDA device the period's physics steps are captured once as a CUDA graph and replayed
(one launch per period instead of ~50 x the solver's kernels); ``graph=False`` launches
them one by one, as the CPU device always does.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any

import mujoco_warp as mjw
import numpy as np
import torch
import warp as wp

from rxr_bench.envs.device_readout import DeviceReadout, quat_rotate
from rxr_bench.errors import UsageError
from rxr_bench.simulator import MAX_SPEED
from rxr_bench_plugins.simulators.mujoco_warp_backend import FATAL_OVERFLOW, MujocoWarpSimulator


def period_profile(
    setpoint: torch.Tensor,
    target: torch.Tensor,
    new: torch.Tensor,
    substeps: int,
    physics_dt: float,
    velocity_limit: float,
    latency_steps: int,
) -> torch.Tensor:
    """:func:`rxr_bench.control.setpoint_profile` for one period, in torch: the setpoint of
    every physics step (n, substeps, J) from the controllers' ``setpoint`` and ``target``
    (n, J) and the period's ``new`` target."""
    out = torch.empty((*new.shape[:1], substeps, new.shape[1]), dtype=new.dtype, device=new.device)
    limited = np.isfinite(velocity_limit)
    steps = torch.arange(1, substeps + 1, dtype=new.dtype, device=new.device)
    ramp = (velocity_limit * physics_dt * steps)[None, :, None]
    current, k0 = setpoint, 0
    for goal, count in ((target, latency_steps), (new, substeps - latency_steps)):
        if count == 0:
            continue
        if limited:
            delta = (goal - current)[:, None, :]
            step = torch.maximum(torch.minimum(delta, ramp[:, :count]), -ramp[:, :count])
            out[:, k0 : k0 + count] = current[:, None, :] + step
        else:
            out[:, k0 : k0 + count] = goal[:, None, :]
        current = out[:, k0 + count - 1]
        k0 += count
    return out


class WarpWorlds:
    """``n`` worlds of ``sim`` kept on its device (see the module docstring)."""

    def __init__(self, sim: MujocoWarpSimulator, n: int, graph: bool | None = None) -> None:
        if n < 1:
            raise UsageError(f"resident worlds need at least 1 world, got {n}")
        self.sim, self.n = sim, int(n)
        self.device = torch.device(wp.device_to_torch(sim.device))
        cuda = bool(sim.device.is_cuda)
        if graph and not cuda:
            raise UsageError("CUDA graph capture needs a CUDA device; mujoco_warp runs on cpu")
        self.graph = cuda if graph is None else bool(graph)
        hand, model = sim.hand, sim.model
        self.substeps, self.nj = hand.substeps, hand.n_joints
        with wp.ScopedDevice(sim.device):
            self.data = mjw.make_data(model, nworld=self.n, nconmax=sim.nconmax, njmax=sim.njmax)
            self._controls = wp.zeros(self.substeps * self.n * self.nj, dtype=float)
            wp.synchronize_device(sim.device)  # allocated before torch first touches them
        as_torch = wp.to_torch
        self.qpos, self.qvel = as_torch(self.data.qpos), as_torch(self.data.qvel)
        self.ctrl, self.sensordata = as_torch(self.data.ctrl), as_torch(self.data.sensordata)
        self.controls = as_torch(self._controls).view(self.substeps, self.n, self.nj)
        self._captured: Any = None
        tensor = lambda values, **kw: torch.as_tensor(values, device=self.device, **kw)  # noqa: E731
        self.offsets = tensor(sim._offsets, dtype=torch.float64)
        ranges = hand.joint_ranges
        self.low = tensor(ranges[:, 0], dtype=torch.float64)
        self.high = tensor(ranges[:, 1], dtype=torch.float64)
        self.tip_sensor = tensor(sim._tip_sensor, dtype=torch.long)
        self.tip_force_index = tensor(sim._tip_force_index, dtype=torch.long)
        self.touch_sensors = tensor(sim._touch_sensors, dtype=torch.long)
        self.time = torch.zeros(self.n, dtype=torch.float64, device=self.device)
        self.setpoint = torch.zeros(self.n, self.nj, dtype=torch.float64, device=self.device)
        self.target = torch.zeros_like(self.setpoint)
        self.load(torch.arange(self.n, device=self.device), sim.initial_state()[None])

    # -- state ---------------------------------------------------------------------------
    def load(self, index: torch.Tensor, states: np.ndarray | torch.Tensor) -> None:
        """Put flat simulator states (k, S) (or one state for all of them) into the worlds
        at ``index`` (k,)."""
        sim = self.sim
        if isinstance(states, np.ndarray):
            states = torch.from_numpy(np.array(states, dtype=np.float64))
        states = states.to(device=self.device, dtype=torch.float64)
        states = states.expand(len(index), -1)
        self.qpos[index] = states[:, sim._qpos].float()
        self.qvel[index] = states[:, sim._qvel].float()
        self.time[index] = states[:, 0]
        self.setpoint[index] = states[:, sim._setpoint]
        self.target[index] = states[:, sim._target]

    def states(self) -> torch.Tensor:
        """The worlds' flat simulator states (n, S), float64 holding the float32 physics."""
        sim = self.sim
        out = torch.empty(self.n, sim.state_size, dtype=torch.float64, device=self.device)
        out[:, 0] = self.time
        out[:, sim._qpos] = self.qpos.double()
        out[:, sim._qvel] = self.qvel.double()
        out[:, sim._setpoint] = self.setpoint
        out[:, sim._target] = self.target
        return out

    # -- one control period ----------------------------------------------------------------
    def step(self, targets: torch.Tensor) -> torch.Tensor:
        """Advance every world one control period towards ``targets`` (n, J) (clipped to
        the joint ranges). Returns the worlds whose physics went bad (non-finite, a speed
        above MAX_SPEED, or an overflow that drops contacts); they are put back to their
        state before the period (their episodes end as drops)."""
        sim, hand = self.sim, self.sim.hand
        targets = torch.minimum(torch.maximum(targets.to(torch.float64), self.low), self.high)
        profile = period_profile(
            self.setpoint, self.target, targets, self.substeps, hand.physics_dt,
            sim.params.velocity_limit, sim.params.latency_steps(hand),
        )  # fmt: skip
        self.controls.copy_((profile + self.offsets).transpose(0, 1))
        before = self.qpos.clone(), self.qvel.clone()
        with self._warp_section():
            self.data.overflow.zero_()
            self._physics()
        finite = torch.isfinite(self.qpos).all(1) & torch.isfinite(self.qvel).all(1)
        fast = self.qvel.abs().amax(1) > MAX_SPEED
        overflow = (wp.to_torch(self.data.overflow) & FATAL_OVERFLOW) != 0
        bad = ~finite | fast | overflow
        self.qpos.copy_(torch.where(bad[:, None], before[0], self.qpos))
        self.qvel.copy_(torch.where(bad[:, None], before[1], self.qvel))
        keep = bad[:, None]
        self.time += (~bad).double() * (hand.physics_dt * self.substeps)
        self.setpoint = torch.where(keep, self.setpoint, profile[:, -1])
        self.target = torch.where(keep, self.target, targets)
        return bad

    def _physics(self) -> None:
        if not self.graph:
            self._substeps()
            return
        if self._captured is None:
            qpos, qvel = wp.clone(self.data.qpos), wp.clone(self.data.qvel)
            self._substeps()  # load every kernel before capturing (capture runs nothing)
            wp.copy(self.data.qpos, qpos)
            wp.copy(self.data.qvel, qvel)
            with wp.ScopedCapture() as capture:
                self._substeps()
            self._captured = capture.graph
        wp.capture_launch(self._captured)

    @contextlib.contextmanager
    def _warp_section(self) -> Iterator[None]:
        """Warp's launches on the simulator's device, ordered after torch's work on the
        arrays they share and before torch's next reads (on a CUDA device the two run on
        different streams; each waits for the other's event, never the host)."""
        with wp.ScopedDevice(self.sim.device):
            if not self.sim.device.is_cuda:
                yield
                return
            ours = wp.get_stream(self.sim.device)
            theirs = wp.stream_from_torch(torch.cuda.current_stream(self.device))
            ours.wait_stream(theirs)
            yield
            theirs.wait_stream(ours)

    def _substeps(self) -> None:
        sim, data, per = self.sim, self.data, self.n * self.nj
        data.qacc_warmstart.zero_()
        data.xfrc_applied.zero_()
        for k in range(self.substeps):
            wp.copy(data.ctrl, self._controls, src_offset=k * per, count=per)
            mjw.step(sim._step_model, data)

    # -- what the worlds read --------------------------------------------------------------
    def readout(self) -> DeviceReadout:
        """The worlds' readout, as :meth:`Simulator.readout` assembles it, in float64
        tensors on the device: one forward pass of the sensing model."""
        sim, nj = self.sim, self.nj
        self.ctrl.copy_((self.setpoint + self.offsets).float())
        with self._warp_section():
            self.data.qacc_warmstart.zero_()  # as the host path's readout starts its solve
            mjw.forward(sim._read_model, self.data)
        sensors = self.sensordata.double()
        found = sensors[:, self.tip_sensor] > 0
        forces = sensors[:, self.tip_force_index].reshape(-1, 5, 3)
        tip_force = torch.where(found[..., None], forces, 0.0)
        qpos, qvel = self.qpos.double(), self.qvel.double()
        quat = qpos[:, nj + 3 : nj + 7]
        return DeviceReadout(
            time=self.time.clone(),
            q=qpos[:, :nj] - self.offsets,
            qd=qvel[:, :nj],
            setpoint=self.setpoint.clone(),
            target=self.target.clone(),
            tip_contact=torch.linalg.vector_norm(tip_force, dim=-1) > sim.hand.touch_threshold,
            tip_force=tip_force,
            non_tip_contact=sensors[:, self.touch_sensors].sum(1).long(),
            object_pos=qpos[:, nj : nj + 3],
            object_quat=quat,
            object_linvel=qvel[:, nj : nj + 3],
            object_angvel=quat_rotate(quat, qvel[:, nj + 3 : nj + 6]),
        )

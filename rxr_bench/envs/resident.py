"""The batched training environment with its physics, readouts and rewards on a device.

:class:`ResidentEpisodeBatch` is :class:`rxr_bench.envs.EpisodeBatch` over a simulator's
resident worlds (:meth:`Simulator.resident`: MuJoCo Warp keeps them on its GPU, or on
Warp's CPU device): the worlds' states stay on the device between control periods, the
readout is read there, the task scores the step there (``Task.device_reward``) and the
observations are built there, all as torch tensors. :class:`ResidentTorchEnv` is
:class:`rxr_bench.envs.torch_env.RxrTorchEnv` over it, so torchrl's collector, the policy and PPO
run on the device too (``PPOTrainer`` puts the networks where the environment is).

What still crosses to the host per control period: whether any copy finished (the done
mask torchrl's collector resets by), one flag that the policy's actions are finite (a policy
bug is an error, never a drop), and, for the copies that finished, their new start states
from the reset source (a host object: tree nodes, the fixed grasp) going up. A
reset source that watches training (``er``) also gets every copy's state each step, which
costs a download: the batch says so (:attr:`ResidentEpisodeBatch.watched`).

It computes what the host path computes, in the same order and in float64 around the
engine's float32 physics: from the same states with the same actions the two give the
same physics states, and rewards and observations equal to float64 rounding, and PPO on
either trains the same weights (``tests/test_mujoco_warp.py``, on Warp's CPU device).
Tasks with ``device_reward_support`` (gait) train here; the transfer curriculum does not
(it needs the host's per-copy limits).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase

from rxr_bench.envs import EpisodeBatchBase
from rxr_bench.envs.device_readout import DeviceReadout, canonical_quat, twist_about_z
from rxr_bench.envs.pose import common_pose_offset, pose_offset
from rxr_bench.envs.torch_env import INFO_KEYS, RxrTorchEnv
from rxr_bench.errors import PolicyError, UsageError
from rxr_bench.grasp import DROP_MARGIN
from rxr_bench.resets import ResetSource
from rxr_bench.simulator import Readout, Simulator
from rxr_bench.task import ACTION_SCALE, Task


def offers_resident_worlds(sim: Simulator, task: Task) -> bool:
    """Whether ``sim`` can keep worlds on a device and ``task`` can be scored there."""
    engine = type(sim).resident is not Simulator.resident
    return engine and task.device_reward_support and not task.transfer


@dataclass
class DeviceEpisodes:
    """:class:`rxr_bench.task.EpisodeVars` for the resident environment (tensors)."""

    initial_pos: torch.Tensor
    previous_quat: torch.Tensor
    rotation_z: torch.Tensor
    steps: torch.Tensor
    speed_target: torch.Tensor
    start_setpoint: torch.Tensor

    @classmethod
    def start(cls, readout: DeviceReadout, speed_target: float) -> DeviceEpisodes:
        quat = readout.object_quat
        return cls(
            initial_pos=readout.object_pos.clone(),
            previous_quat=quat.clone(),
            rotation_z=torch.zeros_like(quat[:, 0]),
            steps=torch.zeros(len(quat), dtype=torch.long, device=quat.device),
            speed_target=torch.full_like(quat[:, 0], float(speed_target)),
            start_setpoint=readout.target.clone(),
        )

    def assign(self, index: torch.Tensor, other: DeviceEpisodes) -> None:
        for f in fields(self):
            getattr(self, f.name)[index] = getattr(other, f.name)[index]


def _host(values: dict[str, torch.Tensor]) -> dict[str, np.ndarray]:
    return {key: value.detach().cpu().numpy().copy() for key, value in values.items()}


class ResidentEpisodeBatch(EpisodeBatchBase):
    """N episodes of ``task`` on ``sim``'s resident worlds (see the module docstring);
    :class:`rxr_bench.envs.EpisodeBatch`'s interface with tensors where it has arrays."""

    def __init__(
        self,
        task: Task,
        sim: Simulator,
        n: int,
        palm: str = "down",
        reset_source: ResetSource | None = None,
    ) -> None:
        if not task.device_reward_support:
            raise UsageError(
                f"task {task.name} cannot be scored on a device (no device reward); the "
                "resident environment trains: gait"
            )
        if task.transfer:
            raise UsageError("the resident environment does not train for transfer")
        super().__init__(task, sim, n, palm, reset_source)
        self.worlds = sim.resident(n)
        self.device = self.worlds.device
        self.readout = self.worlds.readout()
        self.episodes = DeviceEpisodes.start(self.readout, task.target_speed)

    @property
    def watched(self) -> bool:
        """The reset source watches training's states (each step downloads them)."""
        source = self.reset_source
        return source is not None and type(source).observe is not ResetSource.observe

    @property
    def states(self) -> np.ndarray:
        """The copies' flat simulator states, on the host (a download)."""
        return self.worlds.states().cpu().numpy()

    def set_training_progress(self, progress: float | None) -> None:
        """Nothing follows training's progress here (no transfer curriculum)."""

    def reset(
        self, index: np.ndarray, rng: np.random.Generator, states: np.ndarray | None = None
    ) -> None:
        """Start new episodes for the copies in ``index`` (an integer array)."""
        count = len(index)
        if count == 0:
            return
        new = self.new_states(count, rng, states)
        rows = torch.as_tensor(index, dtype=torch.long, device=self.device)
        self.worlds.load(rows, new)
        self.readout = self.worlds.readout()
        start = DeviceEpisodes.start(self.readout, self.task.target_speed)
        self.episodes.assign(rows, start)

    def state_dict(self) -> dict[str, Any]:
        """:meth:`EpisodeBatch.state_dict`'s layout (host arrays), so a checkpoint holds the
        same whichever path trained it."""
        episodes = _host(vars(self.episodes))
        goal = np.repeat(self.root_quat[None], self.n, axis=0)  # gait's: no goal
        episodes.update(goal=goal, previous_error=np.zeros(self.n))
        return {
            "states": self.states,
            "readout": _host(vars(self.readout)),
            "episodes": episodes,
            "transfer": None,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.worlds.load(torch.arange(self.n, device=self.device), np.asarray(state["states"]))
        tensor = lambda values: torch.as_tensor(np.asarray(values), device=self.device)  # noqa: E731
        self.readout = DeviceReadout(**{f.name: tensor(state["readout"][f.name])
                                        for f in fields(Readout)})  # fmt: skip
        self.episodes = DeviceEpisodes(**{f.name: tensor(state["episodes"][f.name])
                                          for f in fields(DeviceEpisodes)})  # fmt: skip

    def _policy_parts(self) -> list[torch.Tensor]:
        """``[q, q_setpoint, contacts]`` (+ the absolute setpoints, + the object's orientation
        for tasks that include them), the joint parts less the episode's start setpoints for a
        start-relative task,
        float64 (``Task.policy_observation``)."""
        readout = self.readout
        q, setpoint = readout.q, readout.target
        if self.task.start_relative:
            start = self.episodes.start_setpoint
            q, setpoint = q - start, setpoint - start
        parts = [q, setpoint, readout.tip_contact.double()]
        if self.task.observes_setpoints:
            parts.append(readout.target)
        if self.task.includes_orientation:
            parts.append(canonical_quat(readout.object_quat))
        return parts

    def observe(self) -> torch.Tensor:
        """The policy observation (n, obs) float32."""
        return torch.cat(self._policy_parts(), dim=-1).nan_to_num().float()

    def critic_observe(self) -> torch.Tensor:
        """The critic's: the policy's plus object pose, velocities and fingertip forces
        (``Task.critic_observation``)."""
        readout = self.readout
        parts = [
            *self._policy_parts(),
            readout.object_pos,
            canonical_quat(readout.object_quat),
            readout.object_linvel,
            readout.object_angvel,
            readout.tip_force.nan_to_num().reshape(self.n, -1),
        ]
        return torch.cat(parts, dim=-1).nan_to_num().float()

    def step(self, actions: torch.Tensor) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """Advance every copy one control step; rewards and per-copy info tensors."""
        if actions.shape != (self.n, self.n_joints):
            raise UsageError(
                f"actions must have shape ({self.n}, {self.n_joints}); got {tuple(actions.shape)}"
            )
        actions = actions.to(torch.float64)
        if not bool(torch.isfinite(actions).all()):
            raise PolicyError(
                "the policy produced non-finite actions (NaN or inf): a policy bug or "
                "diverged weights, not a benchmark result"
            )
        targets = self.readout.target + ACTION_SCALE * actions.clamp(-1.0, 1.0)
        bad = self.worlds.step(targets)
        readout = self.worlds.readout()
        episodes = self.episodes
        quat = torch.where(bad[:, None], episodes.previous_quat, readout.object_quat)
        turn = twist_about_z(episodes.previous_quat, quat)
        episodes.rotation_z = episodes.rotation_z + turn
        episodes.previous_quat = quat
        fall = self.up_sign * (readout.object_pos[:, 2] - episodes.initial_pos[:, 2])
        dropped = bad | ~torch.isfinite(fall) | (fall.nan_to_num(nan=-1.0) < -DROP_MARGIN)
        dt = self.sim.hand.control_dt
        reward = self.task.device_reward(readout, episodes, turn, dt)
        reward = torch.where(dropped, self.task.device_drop_reward(episodes), reward)
        episodes.steps = episodes.steps + 1
        self.readout = readout
        truncated = (episodes.steps >= self.task.episode_steps) & ~dropped
        info = {
            "rotation_z": episodes.rotation_z.clone(),
            "dropped": dropped,
            "success": torch.zeros_like(dropped),
            "terminated": dropped,
            "truncated": truncated,
            "diverged": bad,
            "pose_offset": pose_offset(readout.target, episodes.start_setpoint),
            "pose_common": common_pose_offset(
                readout.target, episodes.start_setpoint, self.sim.hand.n_fingers
            ),
        }
        return reward, info


class ResidentTorchEnv(RxrTorchEnv):
    """:class:`RxrTorchEnv` over a :class:`ResidentEpisodeBatch`: every tensor it hands the
    collector is on the batch's device."""

    batch: ResidentEpisodeBatch  # type: ignore[assignment]

    def _observation(self, info: dict[str, torch.Tensor] | None = None) -> dict[str, torch.Tensor]:
        n = self.batch.n
        out = {
            "observation": self.batch.observe(),
            "critic_observation": self.batch.critic_observe(),
        }
        for key in INFO_KEYS:
            values = torch.zeros(n, device=self.device) if info is None else info[key]
            out[key] = values.float().reshape(n, 1)
        return out

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        reward, info = self.batch.step(tensordict.get("action").detach())
        terminated, truncated = info["terminated"], info["truncated"]
        if self.batch.watched:
            alive = ~terminated.cpu().numpy()
            self.reset_source.observe(self.batch.states[alive])
        self.total_steps += self.batch.n
        self._apply_schedules()
        n = self.batch.n
        observation = self._observation(info)
        self._noisy(observation, np.arange(n))
        return TensorDict(
            {
                **observation,
                "reward": reward.float().reshape(n, 1),
                "done": (terminated | truncated).reshape(n, 1),
                "terminated": terminated.reshape(n, 1),
                "truncated": truncated.reshape(n, 1),
            },
            batch_size=self.batch_size,
            device=self.device,
        )

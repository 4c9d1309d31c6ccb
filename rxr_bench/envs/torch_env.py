"""A native torchrl ``EnvBase`` over the batched episodes (batch size ``[N]``).

It steps all N copies through one batched simulator call, like
:class:`rxr_bench.envs.BatchedTaskEnv`, but speaks TensorDicts, so torchrl's collector,
GAE and PPO loss use it directly; partial resets come through torchrl's ``"_reset"`` mask.
It also connects the reset source to training: visited states go to
:meth:`ResetSource.observe` (explored restarts) and gravity follows
:meth:`ResetSource.gravity` (the gravity curriculum).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs import EnvBase

from rxr_bench.envs import EpisodeBatch
from rxr_bench.resets import ResetSource

INFO_KEYS = ("rotation_z", "success", "dropped", "pose_offset", "pose_common")
"""Per-step outcomes every step's TensorDict carries: ``pose_offset`` and ``pose_common`` are
the pose penalty's two measures of how far the setpoints are from the episode's start
(:mod:`rxr_bench.envs.pose`, ``PPOConfig.pose_penalty`` and ``pose_common``)."""


class RxrTorchEnv(EnvBase):
    def __init__(
        self,
        batch: EpisodeBatch,
        reset_source: ResetSource | None,
        seed: int = 0,
        schedule_steps: int | None = None,
        setpoint_noise: float = 0.0,
    ):
        device = getattr(batch, "device", "cpu")  # a resident batch's (resident_env.py)
        super().__init__(batch_size=torch.Size([batch.n]), device=device)
        self.batch = batch
        self.reset_source = reset_source
        self.rng = np.random.default_rng(seed)
        self.total_steps = 0
        self.schedule_steps = schedule_steps
        """Training length the curricula (gravity aside) are spread over; None = none."""
        self.setpoint_noise = setpoint_noise
        """Std (rad) of the Gaussian noise on the setpoints the policy observes
        (``PPOConfig.setpoint_noise``): one draw per copy and step, added to every setpoint
        block of the observation alike; the critic's observation stays exact."""
        self.setpoint_blocks = batch.task.setpoint_inputs(batch.n_joints, batch.n_tips)
        self.noise = np.zeros((batch.n, batch.n_joints))
        """The draw on each copy's current observation, kept (and checkpointed) so that a
        partial reset redraws only the copies it resets and a resumed run sees the
        observation the uninterrupted one saw."""
        n, obs = batch.n, batch.observation_space.shape[0]
        self.observation_spec = Composite(
            observation=Unbounded(shape=(n, obs), dtype=torch.float32),
            critic_observation=Unbounded(shape=(n, batch.critic_size), dtype=torch.float32),
            **{key: Unbounded(shape=(n, 1), dtype=torch.float32) for key in INFO_KEYS},
            shape=(n,),
            device=device,
        )
        self.action_spec = Bounded(
            -1.0, 1.0, shape=(n, batch.n_joints), dtype=torch.float32, device=device
        )
        self.reward_spec = Unbounded(shape=(n, 1), dtype=torch.float32, device=device)
        self._continue = False
        """Set by :meth:`load_state_dict`: the next full reset continues the restored episodes."""
        self._apply_schedules()

    def state_dict(self) -> dict[str, Any]:
        """The environment's whole training state (episodes, random streams, step count,
        the reset source's), numpy arrays and plain values."""
        return {
            "batch": self.batch.state_dict(),
            "rng": self.rng.bit_generator.state,
            "total_steps": self.total_steps,
            "reset_source": {} if self.reset_source is None else self.reset_source.state_dict(),
            "setpoint_noise": self.noise.copy(),
        }

    def load_state_dict(self, state: dict[str, Any], continue_episodes: bool = True) -> None:
        """Restore :meth:`state_dict`. With ``continue_episodes`` the next full reset (a new
        collector's) hands back the restored episodes instead of starting new ones, so
        training goes on exactly where the state was taken."""
        self.batch.load_state_dict(state["batch"])
        self.rng.bit_generator.state = state["rng"]
        if self.reset_source is not None:
            self.reset_source.load_state_dict(state["reset_source"])
        self.set_total_steps(int(state["total_steps"]))
        if "setpoint_noise" in state:
            self.noise = np.asarray(state["setpoint_noise"], dtype=float).copy()
        self._continue = continue_episodes

    def _apply_schedules(self) -> None:
        """Gravity (the gravity curriculum) and training progress (the transfer curriculum)
        for the current step count."""
        if self.schedule_steps:
            self.batch.set_training_progress(min(1.0, self.total_steps / self.schedule_steps))
        if self.reset_source is None:
            return
        gravity = self.reset_source.gravity(self.total_steps)
        if gravity is not None:
            self.batch.sim.set_gravity(gravity * self.batch.up_sign)

    def set_total_steps(self, steps: int) -> None:
        """Resume the step count that schedules (the gravity and transfer curricula) use."""
        self.total_steps = int(steps)
        self._apply_schedules()

    def _observation(self, info: dict[str, np.ndarray] | None = None) -> dict[str, torch.Tensor]:
        n = self.batch.n
        out = {
            "observation": torch.from_numpy(self.batch.observe()),
            "critic_observation": torch.from_numpy(self.batch.critic_observe()),
        }
        for key in INFO_KEYS:
            values = np.zeros(n) if info is None else np.asarray(info[key], dtype=float)
            out[key] = torch.from_numpy(values.astype(np.float32)).reshape(n, 1)
        return out

    def _noisy(self, observation: dict[str, torch.Tensor], redraw: np.ndarray) -> None:
        """Add the setpoint noise to ``observation["observation"]`` in place, with fresh
        draws for the copies ``redraw`` and the kept ones for the rest."""
        if self.setpoint_noise <= 0:
            return
        shape = (len(redraw), self.noise.shape[1])
        self.noise[redraw] = self.setpoint_noise * self.rng.standard_normal(shape)
        policy = observation["observation"]
        noise = torch.from_numpy(self.noise).to(policy)
        for block in self.setpoint_blocks:
            policy[:, block] += noise

    def _reset(self, tensordict: TensorDictBase | None, **kwargs) -> TensorDictBase:
        n = self.batch.n
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(n).cpu().numpy()
        index = np.arange(n) if mask is None else np.flatnonzero(mask)
        if self._continue and mask is None:
            index = index[:0]  # the restored episodes go on
        self._continue = False
        self.batch.reset(index, self.rng)
        observation = self._observation()
        self._noisy(observation, index)
        done = torch.zeros(n, 1, dtype=torch.bool, device=self.device)
        return TensorDict(
            {**observation, "done": done, "terminated": done.clone(),
             "truncated": done.clone()},
            batch_size=self.batch_size,
            device=self.device,
        )  # fmt: skip

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        actions = tensordict.get("action").detach().numpy().astype(float)
        reward, info = self.batch.step(np.clip(actions, -1.0, 1.0))
        terminated, truncated = info["terminated"], info["truncated"]
        if self.reset_source is not None:
            alive = ~terminated
            self.reset_source.observe(self.batch.states[alive])
        self.total_steps += self.batch.n
        self._apply_schedules()
        n = self.batch.n
        observation = self._observation(info)
        self._noisy(observation, np.arange(n))
        as_column = lambda values: torch.from_numpy(np.asarray(values)).reshape(n, 1)  # noqa: E731
        return TensorDict(
            {
                **observation,
                "reward": as_column(reward.astype(np.float32)),
                "done": as_column(terminated | truncated),
                "terminated": as_column(terminated),
                "truncated": as_column(truncated),
            },
            batch_size=self.batch_size,
        )

    def _set_seed(self, seed: int | None) -> None:
        self.rng = np.random.default_rng(seed)

"""PPO with an asymmetric actor-critic, on torchrl's pieces. Read it top to bottom.

The actor sees the policy observation, the critic the privileged one (the task's
``critic_observation``). torchrl provides the collector, GAE, the clipped PPO loss and the
replay buffer; this module provides the networks, observation normalisation, the training
loop, checkpoints and the learning curve.

Hyper-parameters and their reasons are in :class:`~rxr_bench.training.ppo_config.PPOConfig` (one
place; every task uses them, as the paper trains all its tasks with one asymmetric-critic
PPO).
"""

from __future__ import annotations

import io
import logging
import math
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, ReplayBuffer
from torchrl.data.replay_buffers.samplers import SamplerWithoutReplacement
from torchrl.modules import IndependentNormal, ProbabilisticActor, ValueOperator
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from rxr_bench.atomic import write_bytes
from rxr_bench.envs.torch_env import RxrTorchEnv
from rxr_bench.hand import HAND
from rxr_bench.training.checkpoints import read_checkpoint, to_arrays, to_tensors
from rxr_bench.training.ppo_config import LR_RANGE, PPOConfig
from rxr_bench.training.validation import better

if TYPE_CHECKING:
    from rxr_bench.envs import EpisodeBatch

logging.getLogger("torchrl").setLevel(logging.WARNING)  # its INFO lines would drown progress

LEARNING_THREADS = 2
"""torch threads for gradient steps (PPO updates, imitation pre-training). The simulator's
threads idle meanwhile, so both cores serve the update (1.6x faster here than one thread);
collection keeps one torch thread beside the simulator's pool. A fixed number, not the
run's ``--threads``, so a run's numbers never depend on ``--threads``."""


@contextmanager
def torch_threads(count: int) -> Iterator[None]:
    """Run the block with ``count`` torch threads, then restore the caller's."""
    before = torch.get_num_threads()
    torch.set_num_threads(count)
    try:
        yield
    finally:
        torch.set_num_threads(before)


class RunningNorm(nn.Module):
    """Observation normalisation with running mean and variance (updated explicitly)."""

    def __init__(self, size: int, clip: float) -> None:
        super().__init__()
        self.clip = clip
        self.register_buffer("mean", torch.zeros(size))
        self.register_buffer("var", torch.ones(size))
        self.register_buffer("count", torch.tensor(1e-4))

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        x = x.reshape(-1, x.shape[-1]).double()
        batch_mean, batch_var, n = x.mean(0), x.var(0, unbiased=False), x.shape[0]
        total = self.count + n
        delta = batch_mean - self.mean
        self.mean += (delta * n / total).float()
        m2 = self.var * self.count + batch_var * n + delta**2 * self.count * n / total
        self.var.copy_((m2 / total).float())
        self.count.copy_(total)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        z = (x - self.mean) / torch.sqrt(self.var + 1e-8)
        return z.clamp(-self.clip, self.clip)


def mlp(inputs: int, hidden: tuple[int, ...], outputs: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    size = inputs
    for width in hidden:
        layers += [nn.Linear(size, width), nn.ELU()]
        size = width
    layers.append(nn.Linear(size, outputs))
    return nn.Sequential(*layers)


def symmetry_group(generator: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Every power of a relabelling (``Task.finger_rotation``): (K, obs) indices turning an
    observation k times and (K, actions) indices turning an action back k times."""
    observation, action = (np.asarray(g) for g in generator)
    turns, backs = [np.arange(len(observation))], [np.arange(len(action))]
    joint = np.arange(len(action))
    while True:
        turned, joint = turns[-1][observation], joint[action]
        if np.array_equal(turned, turns[0]):
            return np.stack(turns), np.stack(backs)
        turns.append(turned)
        backs.append(np.argsort(joint))


class GaussianActor(nn.Module):
    """obs -> (loc, scale): a squashed MLP mean in [-1, 1] and a learned state-independent
    std. Actions are drawn from the Gaussian and clipped to the action space by the
    environment (CleanRL's choice; cheaper than a tanh-transformed distribution).

    With ``config.finger_symmetry`` and the task's ``symmetry`` (``Task.finger_rotation``)
    the mean is the network's output averaged over every turn of the hand, each turned back
    (``mean(s) = 1/K sum_k P^-k f(P^k s)``), and the std is shared by each joint's images, so
    the policy is exactly equivariant: a state turned by a finger spacing gets the turned
    action, whatever the weights."""

    def __init__(
        self,
        obs: int,
        actions: int,
        config: PPOConfig,
        symmetry: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        super().__init__()
        self.norm = RunningNorm(obs, config.obs_clip)
        self.net = mlp(obs, config.hidden, actions)
        self.log_std = nn.Parameter(torch.full((actions,), math.log(config.init_std)))
        if config.final_std > 0:  # scheduled by the trainer (PPOTrainer.schedule_std)
            self.log_std.requires_grad_(False)
        self.limit = config.action_limit
        turns = backs = None  # buffers (not saved: the task's), so .to() moves them
        if config.finger_symmetry and symmetry is not None:
            turns, backs = (torch.from_numpy(group) for group in symmetry_group(symmetry))
        self.turns: torch.Tensor | None
        self.backs: torch.Tensor | None
        self.register_buffer("turns", turns, persistent=False)
        self.register_buffer("backs", backs, persistent=False)
        last = self.net[-1]
        with torch.no_grad():
            last.weight.mul_(config.actor_output_gain)
            last.bias.zero_()

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        loc = self.mean_action(obs)
        log_std = self.log_std
        if self.backs is not None:  # each joint's std is its images' mean
            log_std = log_std[self.backs].mean(0)
        return loc, log_std.exp().expand_as(loc)

    def mean_action(self, obs: torch.Tensor) -> torch.Tensor:
        """The deterministic action: the squashed mean (symmetrised when asked)."""
        if self.turns is None or self.backs is None:
            return self.limit * torch.tanh(self.net(self.norm(obs)))
        turned = obs[..., self.turns]  # (..., K, obs)
        out = self.limit * torch.tanh(self.net(self.norm(turned)))  # (..., K, actions)
        back = torch.gather(out, -1, self.backs.expand(*out.shape[:-2], *self.backs.shape))
        return back.mean(-2)

    def update_norm(self, obs: torch.Tensor) -> None:
        """Normalisation statistics from ``obs`` (and every turn of it, when symmetric)."""
        if self.turns is not None:
            obs = obs[..., self.turns].reshape(-1, obs.shape[-1])
        self.norm.update(obs)


class GaussianSampler(nn.Module):
    """The collection policy: the actor's Gaussian, drawn from and scored in one call.

    The distribution is the loss's (torchrl's ``IndependentNormal`` over the actor's loc and
    scale); only the TensorDict plumbing of a ``ProbabilisticActor`` is skipped, ~1 ms of
    each ~15 ms collection step here. A test checks that the loss scores the collected
    actions with the log-probs collected beside them."""

    def __init__(self, actor: GaussianActor) -> None:
        super().__init__()
        self.actor = actor

    @torch.no_grad()
    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, ...]:
        loc, scale = self.actor(obs)
        action = loc + scale * torch.randn_like(loc)
        return loc, scale, action, IndependentNormal(loc, scale).log_prob(action)


class Critic(nn.Module):
    def __init__(self, obs: int, config: PPOConfig) -> None:
        super().__init__()
        self.norm = RunningNorm(obs, config.obs_clip)
        self.net = mlp(obs, config.hidden, 1)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(self.norm(obs))


@dataclass
class ActorCritic:
    actor: GaussianActor
    critic: Critic

    @classmethod
    def create(
        cls,
        obs: int,
        critic_obs: int,
        actions: int,
        config: PPOConfig,
        symmetry: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> ActorCritic:
        return cls(GaussianActor(obs, actions, config, symmetry), Critic(critic_obs, config))

    @classmethod
    def for_batch(cls, batch: EpisodeBatch, config: PPOConfig) -> ActorCritic:
        """The networks for ``batch``'s observations, actions and task symmetry."""
        hand = batch.sim.hand
        return cls.create(
            batch.observation_space.shape[0],
            batch.critic_size,
            hand.n_joints,
            config,
            batch.task.finger_rotation(hand.n_joints, hand.n_fingers),
        )

    def policy_module(self, env: RxrTorchEnv) -> ProbabilisticActor:
        module = TensorDictModule(self.actor, in_keys=["observation"], out_keys=["loc", "scale"])
        return ProbabilisticActor(
            module,
            in_keys=["loc", "scale"],
            spec=env.action_spec,
            distribution_class=IndependentNormal,
            return_log_prob=True,
        )

    def collector(self, env: RxrTorchEnv, frames_per_batch: int, total_frames: int) -> Collector:
        """torchrl's collector over ``env``, as training and pre-training use it: running
        :class:`GaussianSampler` under the policy module's keys, tracking no trajectory ids
        (nothing reads them; tracking costs time every step)."""
        policy = TensorDictModule(
            GaussianSampler(self.actor),
            in_keys=["observation"],
            out_keys=["loc", "scale", "action", self.policy_module(env).log_prob_key],
        )
        return Collector(
            env,
            policy,
            frames_per_batch=frames_per_batch,
            total_frames=total_frames,
            auto_register_policy_transforms=False,
            track_traj_ids=False,
        )

    @property
    def device(self) -> torch.device:
        return self.actor.log_std.device

    def to(self, device: torch.device | str) -> ActorCritic:
        """Both networks (parameters and normalisation statistics) on ``device``."""
        self.actor.to(device)
        self.critic.to(device)
        return self

    def value_module(self) -> ValueOperator:
        return ValueOperator(self.critic, in_keys=["critic_observation"])

    def state_dict(self) -> dict[str, Any]:
        return {"actor": self.actor.state_dict(), "critic": self.critic.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])


def deterministic(net: ActorCritic) -> Callable[[np.ndarray], np.ndarray]:
    """The actor's deterministic policy (the squashed mean action) on numpy observations."""

    @torch.no_grad()
    def policy(observations: np.ndarray) -> np.ndarray:
        observations = torch.from_numpy(observations).to(net.device)
        return net.actor.mean_action(observations).cpu().numpy()

    return policy


class EpisodeTracker:
    """Returns, lengths, success and rotation of the episodes finished in collected batches."""

    def __init__(self, n: int) -> None:
        self.returns = np.zeros(n)
        self.lengths = np.zeros(n, dtype=int)

    def update(self, batch: TensorDictBase) -> list[dict[str, float]]:
        reward = batch.get(("next", "reward")).squeeze(-1).cpu().numpy()
        done = batch.get(("next", "done")).squeeze(-1).cpu().numpy()
        success = batch.get(("next", "success")).squeeze(-1).cpu().numpy()
        rotation = batch.get(("next", "rotation_z")).squeeze(-1).cpu().numpy()
        finished = []
        for t in range(reward.shape[1]):
            self.returns += reward[:, t]
            self.lengths += 1
            for i in np.flatnonzero(done[:, t]):
                finished.append(
                    {
                        "return": float(self.returns[i]),
                        "length": int(self.lengths[i]),
                        "success": float(success[i, t] > 0.5),
                        "rotation_z": float(rotation[i, t]),
                    }
                )
                self.returns[i], self.lengths[i] = 0.0, 0
        return finished


def tracking_effort(observation: torch.Tensor) -> torch.Tensor:
    """Mean squared setpoint-minus-joint error of policy observations ``[q, q_setpoint,
    ...]`` (..., 1): what the position servos push with, the torque of HORA's penalty over
    the servos' stiffness."""
    joints = HAND.n_joints  # every task's policy observation starts [q, q_setpoint]
    error = observation[..., joints : 2 * joints] - observation[..., :joints]
    return (error**2).mean(-1, keepdim=True)


def scaled_rewards(
    batch: TensorDictBase, config: PPOConfig, progress: float = 0.0
) -> TensorDictBase:
    """``batch`` with the rewards training optimises: the task's, less the training-only
    penalties (action, effort, pose), times the reward scale (a copy when they differ).
    ``progress`` is the fraction of training done (the pose penalty's decay and rise)."""
    shaped = (config.action_penalty, config.effort_penalty, config.pose_penalty,
              config.rotation_gain)  # fmt: skip
    if config.reward_scale == 1.0 and not any(shaped):
        return batch
    batch = batch.clone()
    reward = batch.get(("next", "reward"))
    if config.action_penalty:
        action = batch.get("action").clamp(-1.0, 1.0)
        reward = reward - config.action_penalty * (action**2).mean(-1, keepdim=True)
    if config.effort_penalty:
        reward = reward - config.effort_penalty * tracking_effort(
            batch.get(("next", "observation"))
        )
    if config.pose_penalty:
        measure = "pose_common" if config.pose_common else "pose_offset"
        weight = config.pose_penalty * (1.0 - config.pose_decay * progress)
        if config.pose_rise > 0:
            weight *= min(1.0, progress / config.pose_rise)
        reward = reward - weight * batch.get(("next", measure))
    if config.rotation_gain:
        reward = reward + config.rotation_gain * rotation_rate(batch)
    batch.set(("next", "reward"), reward * config.reward_scale)
    return batch


ROTATION_RATE_CLIP = 0.6
"""rad/s: the fastest turn ``PPOConfig.rotation_gain`` pays for (the gait reward's clip)."""


def rotation_rate(batch: TensorDictBase) -> torch.Tensor:
    """Each step's rotation rate about +z (rad/s), from the episodes' accumulated rotation
    before and after it, clipped to +-ROTATION_RATE_CLIP; 0 on a step that drops the object
    (its last turn is the fall's)."""
    turn = batch.get(("next", "rotation_z")) - batch.get("rotation_z")
    rate = (turn / HAND.control_dt).clamp(-ROTATION_RATE_CLIP, ROTATION_RATE_CLIP)
    return torch.where(batch.get(("next", "dropped")) > 0, torch.zeros_like(rate), rate)


def value_targets(batch: TensorDictBase, net: ActorCritic, config: PPOConfig) -> TensorDictBase:
    """GAE advantages and value targets of ``batch`` (rewards scaled as training scales them)."""
    batch = scaled_rewards(batch, config)
    gae = GAE(gamma=config.gamma, lmbda=config.lmbda, value_network=net.value_module())
    with torch.no_grad():
        gae(batch)
    return batch


def atomic_torch_save(obj: Any, path: Path) -> None:
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    write_bytes(path, buffer.getvalue())


CurveRow = dict[str, float]


class PPOTrainer:
    """Trains ``net`` on ``env`` for ``total_steps`` environment steps, checkpointing to
    ``checkpoint`` after every iteration; ``resume`` continues from it."""

    def __init__(
        self,
        env: RxrTorchEnv,
        net: ActorCritic,
        config: PPOConfig,
        total_steps: int,
        rollout_steps: int,
        epochs: int,
        minibatch: int,
        seed: int,
        checkpoint: Path,
        validator: Callable[[Any, int], dict[str, float]] | None = None,
        validate_every: int = 0,
    ) -> None:
        self.env, self.net, self.config = env, net.to(env.device), config  # nets beside the env
        self.total_steps = total_steps
        self.frames_per_batch = env.batch.n * rollout_steps
        self.epochs, self.minibatch = epochs, minibatch
        self.seed, self.checkpoint = seed, checkpoint
        self.policy = net.policy_module(env)
        self.loss = ClipPPOLoss(
            self.policy,
            net.value_module(),
            clip_epsilon=config.clip_epsilon,
            entropy_bonus=config.entropy_coeff > 0,
            entropy_coeff=config.entropy_coeff,
            critic_coeff=config.critic_coeff,
            loss_critic_type="l2",
            normalize_advantage=True,
            clip_value=config.value_clip or None,
        )
        self.loss.make_value_estimator(gamma=config.gamma, lmbda=config.lmbda)
        self.optimizer = torch.optim.Adam(self.loss.parameters(), lr=config.learning_rate)
        self.steps = 0
        self.started: float | None = None
        self.wall_offset = 0.0
        self.curve: list[CurveRow] = []
        self.tracker = EpisodeTracker(env.batch.n)
        self.validator, self.validate_every = validator, validate_every
        self.validation: list[dict[str, float]] = []
        self.best: dict[str, Any] | None = None
        """The weights with the best validation score so far: ``steps``, ``net``, ``row``."""

    # -- checkpoints ---------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Everything the next iteration depends on, so that a run restored from it (a
        checkpoint's contents) is the uninterrupted one, number for number."""
        return {
            "net": self.net.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "steps": self.steps,
            "wall_time": self.wall_time(),
            "curve": self.curve,
            "validation": self.validation,
            "best": self.best,
            "config": asdict(self.config),
            "torch_rng": torch.get_rng_state(),
            "device_rng": self._device_rng(),
            "env": to_tensors(self.env.state_dict()),
            "tracker": to_tensors(
                {"returns": self.tracker.returns, "lengths": self.tracker.lengths}
            ),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Go on from ``state`` (:meth:`state_dict`) exactly."""
        self.net.load_state_dict(state["net"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.steps = int(state["steps"])
        self.wall_offset = float(state["wall_time"])
        self.started = None
        self.curve = list(state["curve"])
        self.validation = list(state.get("validation") or [])
        self.best = state.get("best")
        torch.set_rng_state(state["torch_rng"])
        self._set_device_rng(state.get("device_rng"))
        # A step-0 state precedes the collector's first reset, which must still happen.
        self.env.load_state_dict(to_arrays(state["env"]), continue_episodes=self.steps > 0)
        tracker = to_arrays(state["tracker"])
        self.tracker.returns, self.tracker.lengths = tracker["returns"], tracker["lengths"]

    def save(self) -> None:
        atomic_torch_save(self.state_dict(), self.checkpoint)

    def load(self) -> None:
        """Continue from the checkpoint exactly (a damaged one is a
        :class:`~rxr_bench.training.checkpoints.CheckpointError`)."""
        self.load_state_dict(read_checkpoint(self.checkpoint, resume=True))

    def _device_rng(self) -> torch.Tensor | None:
        """The random stream of the CUDA device the environment and the networks are on (the
        collection's action noise is drawn there); None on the CPU, whose stream is
        ``torch_rng``."""
        device = torch.device(self.env.device)
        return torch.cuda.get_rng_state(device) if device.type == "cuda" else None

    def _set_device_rng(self, state: torch.Tensor | None) -> None:
        if state is not None:
            torch.cuda.set_rng_state(state, torch.device(self.env.device))

    def wall_time(self) -> float:
        """Seconds spent training (set-up and pre-training excluded)."""
        if self.started is None:
            return self.wall_offset
        return self.wall_offset + time.time() - self.started

    # -- training ------------------------------------------------------------------------
    def train(self, on_iteration: Callable[[PPOTrainer, CurveRow], None] | None = None) -> None:
        remaining = self.total_steps - self.steps
        if remaining <= 0:
            return
        self.started = time.time()  # the curve's wall time counts training, not set-up
        # Fresh, training seeds torch; resumed, it goes on with the checkpoint's stream (as
        # load left it), set after the collector's construction, which draws from it.
        resumed_rng = torch.get_rng_state() if self.steps > 0 else None
        resumed_device_rng = self._device_rng() if self.steps > 0 else None
        if resumed_rng is None:
            torch.manual_seed(self.seed)
        iterations = math.ceil(remaining / self.frames_per_batch)
        collector = self.net.collector(
            self.env, self.frames_per_batch, iterations * self.frames_per_batch
        )
        if resumed_rng is not None:
            torch.set_rng_state(resumed_rng)
            self._set_device_rng(resumed_device_rng)
        buffer = ReplayBuffer(
            storage=LazyTensorStorage(self.frames_per_batch, device=self.env.device),
            sampler=SamplerWithoutReplacement(),
            batch_size=self.minibatch,
        )
        tracker = self.tracker
        self.schedule_std()
        if self.steps == 0:
            self.validate()  # the starting policy (untrained, or pre-trained) is a candidate
        try:
            for batch in collector:
                self.update(batch, buffer)
                finished = tracker.update(batch)
                before, self.steps = self.steps, self.steps + batch.numel()
                self.schedule_std()
                row = self.curve_row(finished)
                self.curve.append(row)
                every = self.validate_every
                if every > 0 and (self.steps // every > before // every
                                  or self.steps >= self.total_steps):  # fmt: skip
                    self.validate()
                self.save()
                if on_iteration is not None:
                    on_iteration(self, row)
                if self.steps >= self.total_steps:
                    break
        finally:
            collector.shutdown()

    @property
    def progress(self) -> float:
        """The fraction of the run's steps done (the schedules of ``final_std``,
        ``pose_decay`` and ``pose_rise``)."""
        return min(1.0, self.steps / max(1, self.total_steps))

    def schedule_std(self) -> None:
        """Set the action std for the next collection (``PPOConfig.final_std``)."""
        start, end = self.config.init_std, self.config.final_std
        if end <= 0:
            return
        log_std = math.log(start) + self.progress * (math.log(end) - math.log(start))
        self.net.actor.log_std.data.fill_(log_std)

    def validate(self) -> None:
        """Score the deterministic policy on the validation states; keep it if it is the best
        so far (:mod:`rxr_bench.training.validation`)."""
        if self.validator is None or self.validate_every <= 0:
            return
        row = self.validator(deterministic(self.net), self.steps)
        self.validation.append(row)
        if better(row, None if self.best is None else self.best["row"]):
            self.best = {
                "steps": self.steps,
                "row": row,
                "net": {k: {n: t.clone() for n, t in v.items()}
                        for k, v in self.net.state_dict().items()},
            }  # fmt: skip

    def update(self, batch: TensorDictBase, buffer: ReplayBuffer) -> None:
        with torch_threads(LEARNING_THREADS):
            self._update(batch, buffer)

    def _update(self, batch: TensorDictBase, buffer: ReplayBuffer) -> None:
        batch = scaled_rewards(batch, self.config, self.progress)
        with torch.no_grad():
            self.loss.value_estimator(batch)  # advantages once per batch, as in CleanRL
        buffer.empty()
        buffer.extend(batch.reshape(-1))
        adaptive = self.config.kl_target > 0
        for _ in range(self.epochs):
            kls = []
            for _ in range(max(1, self.frames_per_batch // self.minibatch)):
                sample = buffer.sample()
                losses = self.loss(sample)
                if adaptive:
                    kls.append(float(losses["kl_approx"]))
                total = losses["loss_objective"] + losses["loss_critic"]
                if "loss_entropy" in losses.keys():
                    total = total + losses["loss_entropy"]
                self.optimizer.zero_grad()
                total.backward()
                nn.utils.clip_grad_norm_(self.loss.parameters(), self.config.max_grad_norm)
                self.optimizer.step()
            if adaptive:
                self.adapt_learning_rate(float(np.mean(kls)))
        # Normalisation statistics change only between iterations, never under the log-probs
        # the batch was collected with.
        self.net.actor.update_norm(batch.get("observation"))
        self.net.critic.norm.update(batch.get("critic_observation"))

    def adapt_learning_rate(self, kl: float) -> None:
        """rl_games' adaptive schedule (see ``PPOConfig.kl_target``)."""
        target = self.config.kl_target
        if target <= 0:
            return
        low, high = LR_RANGE
        for group in self.optimizer.param_groups:
            if kl > 2.0 * target:
                group["lr"] = max(group["lr"] / 1.5, low)
            elif kl < 0.5 * target:
                group["lr"] = min(group["lr"] * 1.5, high)

    def curve_row(self, finished: list[dict[str, float]]) -> CurveRow:
        def mean(key: str) -> float:
            return float(np.mean([e[key] for e in finished])) if finished else float("nan")

        return {
            "steps": float(self.steps),
            "wall_time": self.wall_time(),
            "mean_return": mean("return"),
            "success_rate": mean("success"),
            "episode_length": mean("length"),
            "mean_rotation_z": mean("rotation_z"),
            "episodes": float(len(finished)),
        }

"""Gymnasium environments for every task and object: one copy, and N copies batched.

:class:`EpisodeBatch` holds N episodes and steps them all through one call of the
simulator's batched step; :class:`TaskEnv` (a ``gymnasium.Env``) is a batch of one, and
:class:`BatchedTaskEnv` (a ``gymnasium.vector.VectorEnv``) a batch of N with per-copy
autoreset (same-step: a finished copy is reset at once; its last observation is in
``info["final_obs"]``). Both take their start states from a reset source, or from the
object's documented initial grasp when none is given.

The environment stage's other modules: the torchrl ``EnvBase`` the trainer steps
(:mod:`.torch_env`), the batch kept resident on a simulator's device (:mod:`.resident`, its
readouts as tensors in :mod:`.device_readout`) and the real hand's limits switched on for
transfer training (:mod:`.transfer`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar, Protocol

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from rxr_bench.build import build_simulator, parse_options
from rxr_bench.envs.pose import common_pose_offset, pose_offset
from rxr_bench.envs.transfer import TransferCurriculum
from rxr_bench.errors import PolicyError, UsageError
from rxr_bench.numeric import finite
from rxr_bench.plugins import get_registry
from rxr_bench.simulator import PhysicsParams, Readout, Simulator
from rxr_bench.task import ACTION_SCALE, EpisodeVars, Task

PALMS = ("down", "up")
ENV_ID_VERSION = 1
"""Bumped whenever a task, object, hand or simulator definition changes what an id computes."""
OFFICIAL_TASKS = ["g2r", "gait", "reorient"]
OFFICIAL_OBJECTS = ["L", "U", "cube", "cuboid", "cuboid_long", "cylinder", "sphere"]
"""The benchmark's own tasks and objects, registered as Gymnasium ids when ``rxr_bench`` is
imported (without loading plugins: a plugin importing ``rxr_bench`` must not trigger its own
loading). A test keeps these lists equal to what the built-in plugins register."""


class ResetSource(Protocol):
    """Where episodes start: ``sample`` returns ``n`` simulator states (n, state_size)."""

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray: ...


def load_task(name: str, options: dict[str, Any] | None = None) -> Task:
    """The task ``name``, built with ``options`` (typed values of options it declares)."""
    spec = get_registry().get("task", name)
    spec.require_options(options or {})
    task = spec.load_factory()(**(options or {}))
    if not isinstance(task, Task):
        raise UsageError(f"task '{name}': factory returned {type(task).__name__}, not Task")
    return task


def parse_task_options(name: str, pairs: list[str]) -> dict[str, Any]:
    """``--task-option KEY=VALUE`` pairs as the typed options that differ from the task's
    defaults, checked by building the task (so a value it refuses is a usage error now)."""
    spec = get_registry().get("task", name)
    defaults = spec.defaults()
    options = {k: v for k, v in parse_options(spec, pairs).items() if v != defaults[k]}
    load_task(name, options)
    return options


def build_parts(
    task: str,
    object: str,
    simulator: str,
    palm: str,
    sim_options: Mapping[str, Any] | None,
    params: PhysicsParams | None,
) -> tuple[Task, Simulator]:
    if palm not in PALMS:
        raise UsageError(f"unknown palm orientation {palm!r}; valid: {', '.join(PALMS)}")
    params = params or PhysicsParams()
    if palm == "up":
        params = PhysicsParams(**{**params.__dict__, "gravity": -params.gravity})
    return load_task(task), build_simulator(
        get_registry(), simulator, object, params=params, options=sim_options
    )


class EpisodeBatchBase:
    """What every batch of N episodes shares, wherever its copies are stepped (the host's
    :class:`EpisodeBatch`, :class:`rxr_bench.envs.resident.ResidentEpisodeBatch` on a
    device): the task, simulator and reset source, the spaces, and where new episodes
    start."""

    def __init__(
        self,
        task: Task,
        sim: Simulator,
        n: int,
        palm: str = "down",
        reset_source: ResetSource | None = None,
    ) -> None:
        self.task, self.sim, self.n = task, sim, n
        self.up_sign = 1.0 if palm == "down" else -1.0
        self.reset_source = reset_source
        hand = sim.hand
        self.n_joints, self.n_tips = hand.n_joints, hand.n_fingers
        self.action_space = spaces.Box(-1.0, 1.0, (hand.n_joints,), dtype=np.float32)
        low, high = task.policy_bounds(hand.joint_ranges, hand.n_fingers)
        self.observation_space = spaces.Box(low.astype(np.float32), high.astype(np.float32))
        self.critic_size = task.critic_size(hand.n_joints, hand.n_fingers)
        self.root_quat = sim.object_pose(sim.initial_state())[1]

    def start_states(self, rng: np.random.Generator, n: int) -> np.ndarray:
        if self.reset_source is None:
            return np.repeat(self.sim.initial_state()[None], n, axis=0)
        return self.sim.check_states(self.reset_source.sample(rng, n))

    def new_states(
        self, count: int, rng: np.random.Generator, states: np.ndarray | None
    ) -> np.ndarray:
        """``count`` start states: ``states`` (checked), or drawn from the reset source."""
        new = self.start_states(rng, count) if states is None else self.sim.check_states(states)
        if len(new) != count:
            raise UsageError(f"reset needs {count} states; got {len(new)}")
        return new


class EpisodeBatch(EpisodeBatchBase):
    """N episodes of one task on one simulator, stepped together."""

    def __init__(
        self,
        task: Task,
        sim: Simulator,
        n: int,
        palm: str = "down",
        reset_source: ResetSource | None = None,
        transfer_seed: int = 0,
    ) -> None:
        super().__init__(task, sim, n, palm, reset_source)
        self.transfer = (
            TransferCurriculum(sim, n, task.episode_steps, seed=transfer_seed)
            if task.transfer
            else None
        )
        self.states = np.repeat(sim.initial_state()[None], n, axis=0)
        self.readout = self._sense(sim.readout(self.states))
        goals = self.task.goal_for(self.root_quat, np.random.default_rng(0), n)
        self.episodes = EpisodeVars.start(self.readout, goals, self.speed_target)

    def set_training_progress(self, progress: float | None) -> None:
        """Where training is (0..1), for the transfer curriculum; None outside training."""
        if self.transfer is not None:
            self.transfer.set_progress(progress)

    @property
    def speed_target(self) -> float:
        """The rotation speed new episodes' rewards track (0 = maximise): the task's target
        speed, which training for transfer switches on at its curriculum stage."""
        if self.transfer is None:
            return self.task.target_speed
        return self.transfer.speed_target(self.task.target_speed)

    def _sense(self, readout: Readout, index: np.ndarray | slice = slice(None)) -> Readout:
        return readout if self.transfer is None else self.transfer.sense(readout, index)

    def reset(
        self,
        index: np.ndarray,
        rng: np.random.Generator,
        states: np.ndarray | None = None,
        goals: np.ndarray | None = None,
    ) -> None:
        """Start new episodes for the copies in ``index`` (an integer array)."""
        count = len(index)
        if count == 0:
            return
        new = self.new_states(count, rng, states)
        if goals is None:
            goals = self.task.goal_for(self.root_quat, rng, count)
        goals = np.asarray(goals, dtype=float).reshape(count, 4)
        goals = goals / np.linalg.norm(goals, axis=-1, keepdims=True)
        if self.transfer is not None:
            self.transfer.on_reset(index, rng)
        readout = self._sense(self.sim.readout(new), index)
        self.states[index] = new
        for name in Readout.__dataclass_fields__:
            getattr(self.readout, name)[index] = getattr(readout, name)
        self.episodes.assign(index, EpisodeVars.start(readout, goals, self.speed_target))

    def state_dict(self) -> dict[str, Any]:
        """Everything the next step depends on: the copies' states, their readouts, their
        episodes' bookkeeping and the transfer curriculum's draws (numpy arrays and plain
        values; :meth:`load_state_dict` restores it exactly)."""
        return {
            "states": self.states.copy(),
            "readout": {k: v.copy() for k, v in vars(self.readout).items()},
            "episodes": {k: v.copy() for k, v in vars(self.episodes).items()},
            "transfer": None if self.transfer is None else self.transfer.state_dict(),
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.states = np.array(state["states"], dtype=float)
        self.readout = Readout(**{k: np.array(v) for k, v in state["readout"].items()})
        self.episodes = EpisodeVars(**{k: np.array(v) for k, v in state["episodes"].items()})
        if self.transfer is not None and state.get("transfer") is not None:
            self.transfer.load_state_dict(state["transfer"])

    def observe(self) -> np.ndarray:
        episodes = self.episodes
        obs = self.task.policy_observation(self.readout, episodes.goal, episodes.start_setpoint)
        return finite(obs).astype(np.float32)

    def critic_observe(self) -> np.ndarray:
        episodes = self.episodes
        obs = self.task.critic_observation(self.readout, episodes.goal, episodes.start_setpoint)
        return finite(obs).astype(np.float32)

    def check_actions(self, actions: np.ndarray) -> np.ndarray:
        actions = np.asarray(actions)
        if actions.shape != (self.n, self.n_joints) or not np.issubdtype(actions.dtype, np.number):
            raise UsageError(
                f"actions must have shape ({self.n}, {self.n_joints}) for "
                f"{self.action_space} (one row per copy); got {actions.shape}"
            )
        finite_rows = np.all(np.isfinite(actions), axis=1)
        if not finite_rows.all():
            copies = np.flatnonzero(~finite_rows)
            raise PolicyError(
                f"the policy produced non-finite actions (NaN or inf) for copy "
                f"{', '.join(map(str, copies[:5]))}{' ...' if len(copies) > 5 else ''} "
                f"of {self.n}: a policy bug or diverged weights, not a benchmark result"
            )
        if np.abs(actions).max() > 1.0 + 1e-6:
            raise UsageError(f"actions must lie in the action space {self.action_space}")
        return actions.astype(float)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Advance every copy one control step. Returns rewards and per-copy info arrays."""
        actions = self.check_actions(actions)
        targets = self.readout.target + ACTION_SCALE * actions
        if self.transfer is None:
            result = self.sim.step(self.states, targets[:, None])
        else:
            commanded = self.transfer.command(targets)[:, None]
            result = self.sim.step(self.states, commanded, forces=self.transfer.advance())
        states = result.states[:, 0]
        readout = self._sense(self.sim.readout(states))
        outcome = self.task.evaluate(
            readout, self.episodes, self.up_sign, result.diverged, self.sim.hand.control_dt
        )
        # A diverged copy keeps its last valid state; its episode ends as a drop.
        keep = result.diverged
        states[keep] = self.states[keep]
        for name in Readout.__dataclass_fields__:
            getattr(readout, name)[keep] = getattr(self.readout, name)[keep]
        self.states, self.readout = states, readout
        terminated = outcome.dropped | (outcome.success & self.task.terminate_on_success)
        truncated = (self.episodes.steps >= self.task.episode_steps) & ~terminated
        info = {
            "rotation_z": outcome.rotation_z,
            "revolutions": np.trunc(outcome.rotation_z / (2 * np.pi)).astype(int),
            "dropped": outcome.dropped,
            "success": outcome.success,
            "orientation_error": outcome.orientation_error,
            "tips_in_contact": readout.tip_contact.sum(axis=-1),
            "non_tip_contacts": readout.non_tip_contact,
            "diverged": result.diverged,
            "terminated": terminated,
            "truncated": truncated,
            "pose_offset": pose_offset(readout.target, self.episodes.start_setpoint),
            "pose_common": common_pose_offset(
                readout.target, self.episodes.start_setpoint, self.sim.hand.n_fingers
            ),
        }
        return outcome.reward, info


def _state_option(options: dict[str, Any] | None, key: str) -> np.ndarray | None:
    if options is None or options.get(key) is None:
        return None
    return np.asarray(options[key], dtype=float)


class TaskEnv(gymnasium.Env):
    """One copy of a task on one object, as a Gymnasium environment.

    ``reset(options={"state": s})`` starts from simulator state ``s``; ``{"goal": quat}`` sets
    the goal orientation of goal-conditioned tasks.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(
        self,
        task: str = "gait",
        object: str = "cube",
        simulator: str = "mujoco",
        palm: str = "down",
        reset_source: ResetSource | None = None,
        sim_options: Mapping[str, Any] | None = None,
        params: PhysicsParams | None = None,
    ) -> None:
        options = {"nthread": 0} if simulator == "mujoco" and sim_options is None else sim_options
        task_obj, sim = build_parts(task, object, simulator, palm, options, params)
        self.batch = EpisodeBatch(task_obj, sim, 1, palm, reset_source)
        self.action_space = self.batch.action_space
        self.observation_space = self.batch.observation_space
        self.spec_task, self.spec_object, self.spec_simulator = task, object, simulator

    @property
    def simulator(self) -> Simulator:
        return self.batch.sim

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        state = _state_option(options, "state")
        goal = _state_option(options, "goal")
        self.batch.reset(
            np.array([0]),
            self.np_random,
            None if state is None else state.reshape(1, -1),
            None if goal is None else goal.reshape(1, 4),
        )
        return self.batch.observe()[0], {"state": self.batch.states[0].copy()}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        action = np.asarray(action)
        if action.shape != self.action_space.shape:
            raise UsageError(
                f"action must have shape {self.action_space.shape} for {self.action_space}; "
                f"got {action.shape}"
            )
        reward, info = self.batch.step(action[None])
        flat = {key: value[0].item() for key, value in info.items()}
        flat["state"] = self.batch.states[0].copy()
        return (
            self.batch.observe()[0],
            float(reward[0]),
            bool(flat.pop("terminated")),
            bool(flat.pop("truncated")),
            flat,
        )

    def close(self) -> None:
        self.batch.sim.close()


class BatchedTaskEnv(VectorEnv):
    """N copies stepped through one batched simulator call, with same-step autoreset."""

    metadata: ClassVar[dict[str, Any]] = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(
        self,
        num_envs: int,
        task: str = "gait",
        object: str = "cube",
        simulator: str = "mujoco",
        palm: str = "down",
        reset_source: ResetSource | None = None,
        sim_options: Mapping[str, Any] | None = None,
        params: PhysicsParams | None = None,
    ) -> None:
        if num_envs < 1:
            raise UsageError(f"num_envs must be at least 1, got {num_envs}")
        task_obj, sim = build_parts(task, object, simulator, palm, sim_options, params)
        self.batch = EpisodeBatch(task_obj, sim, num_envs, palm, reset_source)
        self.num_envs = num_envs
        self.single_action_space = self.batch.action_space
        self.single_observation_space = self.batch.observation_space
        self.action_space = spaces.Box(-1.0, 1.0, (num_envs, sim.hand.n_joints), np.float32)
        single = self.single_observation_space
        self.observation_space = spaces.Box(
            np.repeat(single.low[None], num_envs, 0), np.repeat(single.high[None], num_envs, 0)
        )
        self._rng = np.random.default_rng()
        self.autoreset_mode = AutoresetMode.SAME_STEP  # read by wrappers such as torchrl's

    @property
    def simulator(self) -> Simulator:
        return self.batch.sim

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        states = _state_option(options, "state")
        goals = _state_option(options, "goal")
        self.batch.reset(np.arange(self.num_envs), self._rng, states, goals)
        return self.batch.observe(), {}

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        reward, info = self.batch.step(actions)
        terminated, truncated = info.pop("terminated"), info.pop("truncated")
        done = terminated | truncated
        observation = self.batch.observe()
        if done.any():
            info["final_obs"] = observation.copy()
            info["_final_obs"] = done
            info["final_critic_obs"] = self.batch.critic_observe()
            self.batch.reset(np.flatnonzero(done), self._rng)
            observation = self.batch.observe()
        return observation, reward.astype(np.float32), terminated, truncated, info

    def critic_observation(self) -> np.ndarray:
        return self.batch.critic_observe()

    def close_extras(self, **kwargs: Any) -> None:
        self.batch.sim.close()


def env_id(task: str, object: str) -> str:
    """``rxr_bench/Gait-U-v0``: the id's version tracks the suite's environment definitions."""
    return f"rxr_bench/{task[:1].upper()}{task[1:]}-{object}-v{ENV_ID_VERSION}"


def register_gymnasium_envs(
    tasks: list[str] | None = None, objects: list[str] | None = None
) -> list[str]:
    """Register ``rxr_bench/<Task>-<object>-v0`` ids. By default every task and object of the
    plugin registry; call it after installing a plugin that adds tasks or objects."""
    if tasks is None or objects is None:
        registry = get_registry()
        tasks = registry.names("task") if tasks is None else tasks
        objects = registry.names("object") if objects is None else objects
    ids = []
    for task in tasks:
        for obj in objects:
            ident = env_id(task, obj)
            if ident not in gymnasium.registry:
                gymnasium.register(
                    id=ident,
                    entry_point="rxr_bench.envs:TaskEnv",
                    kwargs={"task": task, "object": obj},
                )
            ids.append(ident)
    return ids

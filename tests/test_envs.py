"""The Gymnasium environments, single and batched, on both backends."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rxr_bench  # noqa: F401 - registers the ids
from rxr_bench.envs import OFFICIAL_OBJECTS, OFFICIAL_TASKS, BatchedTaskEnv, TaskEnv, env_id
from rxr_bench.errors import PolicyError, UsageError
from rxr_bench.plugins import get_registry
from rxr_bench.task import DROP_PENALTY

ENVS = [(task, obj) for task in OFFICIAL_TASKS for obj in OFFICIAL_OBJECTS]


def test_official_ids_match_the_builtin_plugins() -> None:
    registry = get_registry()
    assert registry.names("task") == OFFICIAL_TASKS
    assert registry.names("object") == OFFICIAL_OBJECTS
    assert env_id("gait", "U") == "rxr_bench/Gait-U-v1"


@pytest.mark.parametrize(("task", "obj"), ENVS)
def test_check_env_passes_on_mujoco(task: str, obj: str) -> None:
    env = gymnasium.make(env_id(task, obj))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_env(env.unwrapped)
    finally:
        env.close()


@pytest.mark.parametrize("obj", ["cube", "U"])
def test_check_env_passes_on_pybullet(obj: str) -> None:
    env = gymnasium.make(env_id("gait", obj), simulator="pybullet")
    try:
        check_env(env.unwrapped)
    finally:
        env.close()


def test_unknown_ids_get_gymnasiums_did_you_mean() -> None:
    with pytest.raises(gymnasium.error.Error, match="Did you mean: `Gait-cube`"):
        gymnasium.make("rxr_bench/Gait-cubee-v1")


def test_bad_actions_name_the_action_space() -> None:
    env = TaskEnv("gait", "cube")
    env.reset(seed=0)
    with pytest.raises(UsageError, match=r"shape \(15,\) for Box\(-1.0, 1.0, \(15,\), float32\)"):
        env.step(np.zeros(14))
    with pytest.raises(UsageError, match="must lie in the action space Box"):
        env.step(np.full(15, 2.0))
    env.close()


def test_non_finite_actions_are_a_policy_failure_not_a_usage_error() -> None:
    env = BatchedTaskEnv(3, "gait", "cube")
    env.reset(seed=0)
    actions = np.zeros((3, 15))
    actions[1, 4] = np.nan
    with pytest.raises(PolicyError, match=r"non-finite actions .* for copy 1 of 3") as raised:
        env.step(actions)
    assert not isinstance(raised.value, UsageError) and raised.value.exit_code == 1
    env.close()


def amplify_actuators(env: TaskEnv | BatchedTaskEnv, scale: float) -> None:
    """Make the hand's position servos ``scale`` times stiffer: unstable at 100."""
    model = env.simulator.model
    model.actuator_gainprm[:, 0] *= scale
    model.actuator_biasprm[:, 1] *= scale


def test_a_diverged_copy_keeps_its_last_state_and_ends_as_a_drop() -> None:
    env = TaskEnv("gait", "cube")
    env.reset(seed=0)
    env.step(np.zeros(15))
    last = env.batch.states[0].copy()
    amplify_actuators(env, 100.0)
    observation, reward, terminated, truncated, info = env.step(np.zeros(15))
    assert info["diverged"] and info["dropped"] and terminated and not truncated
    assert np.array_equal(info["state"], last)  # the last valid state, not NaN
    assert np.all(np.isfinite(observation))
    assert np.isfinite(reward) and reward <= DROP_PENALTY + 1.0, reward  # scored as a drop
    env.close()


def test_reset_to_a_given_state_and_a_drop_terminates_with_the_flag() -> None:
    env = TaskEnv("gait", "sphere")
    sim = env.simulator
    start = sim.readout(sim.initial_state())
    opened = sim.make_state(
        sim.grasp.q_open, start.object_pos[0], start.object_quat[0], setpoint=sim.grasp.q_open
    )
    env.reset(seed=0, options={"state": opened})
    assert np.array_equal(env.batch.states[0], opened)
    taken = 0
    for _ in range(10):
        _, reward, terminated, truncated, info = env.step(np.zeros(15, dtype=np.float32))
        taken += 1
        if terminated:
            break
    assert terminated and not truncated
    remaining = env.batch.task.episode_steps - taken  # a gait drop forfeits the cap per step
    assert info["dropped"] and reward == pytest.approx(DROP_PENALTY - 0.2 * remaining)
    env.close()


def test_holding_still_runs_to_truncation_with_benchmark_info() -> None:
    env = TaskEnv("gait", "cube")
    env.reset(seed=0)
    steps = 0
    while True:
        _, _, terminated, truncated, info = env.step(np.zeros(15, dtype=np.float32))
        steps += 1
        if terminated or truncated:
            break
    assert truncated and not terminated and steps == env.batch.task.episode_steps
    assert {"rotation_z", "revolutions", "dropped", "success", "orientation_error"} <= set(info)
    assert abs(info["rotation_z"]) < 0.1 and info["revolutions"] == 0
    env.close()


def test_goal_option_sets_the_reorientation_goal() -> None:
    env = TaskEnv("reorient", "cube")
    goal = np.array([0.0, 1.0, 0.0, 0.0])
    obs, _ = env.reset(seed=1, options={"goal": goal})
    assert np.allclose(obs[-4:], goal)
    env.close()


def test_batched_copies_match_single_environments_step_for_step() -> None:
    batched = BatchedTaskEnv(3, task="gait", object="U", sim_options={"nthread": 2})
    single = TaskEnv("gait", "U")
    try:
        batched.reset(seed=0)
        single.reset(seed=0)
        rng = np.random.default_rng(4)
        for _ in range(5):
            actions = rng.uniform(-1, 1, (3, 15)).astype(np.float32)
            obs, rewards, *_ = batched.step(actions)
            obs1, reward1, *_ = single.step(actions[0])
            assert np.array_equal(obs[0], obs1)
            assert rewards[0] == np.float32(reward1)
    finally:
        batched.close()
        single.close()


def test_batched_env_resets_finished_copies_in_the_same_step() -> None:
    env = BatchedTaskEnv(2, task="gait", object="sphere", sim_options={"nthread": 0})
    sim = env.simulator
    start = sim.readout(sim.initial_state())
    opened = sim.make_state(
        sim.grasp.q_open, start.object_pos[0], start.object_quat[0], setpoint=sim.grasp.q_open
    )
    env.reset(seed=0, options={"state": np.stack([opened, sim.initial_state()])})
    taken = 0
    for _ in range(10):
        obs, rewards, terminated, _, info = env.step(np.zeros((2, 15), np.float32))
        taken += 1
        if terminated.any():
            break
    assert terminated.tolist() == [True, False]
    assert info["_final_obs"].tolist() == [True, False]
    assert rewards[0] == pytest.approx(DROP_PENALTY - 0.2 * (200 - taken))
    # Copy 0 starts again from the initial grasp: its observation is the grasp's.
    assert np.allclose(env.batch.states[0], sim.initial_state())
    assert not np.array_equal(info["final_obs"][0], obs[0])
    env.close()

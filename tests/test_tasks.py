"""The three tasks: rewards mean what they say, on states set by hand, on real physics."""

from __future__ import annotations

import numpy as np
import pytest

from rxr_bench.build import build_simulator
from rxr_bench.envs import load_task
from rxr_bench.numeric import finite
from rxr_bench.plugins import get_registry
from rxr_bench.rotations import cross, quat_from_axis_angle, quat_multiply
from rxr_bench.simulator import Readout
from rxr_bench.task import DROP_PENALTY, EpisodeVars, twist_about_z
from rxr_bench_plugins.tasks import gait as gait_module


@pytest.fixture(scope="module")
def sim():
    simulator = build_simulator(get_registry(), "mujoco", "cube")
    yield simulator
    simulator.close()


def _turned(sim, angle: float, axis=(0.0, 0.0, 1.0), shift=(0.0, 0.0, 0.0)) -> Readout:
    """The initial grasp with the object turned by ``angle`` about ``axis`` (hand-set)."""
    start = sim.readout(sim.initial_state())
    quat = quat_multiply(
        quat_from_axis_angle(np.array(axis), np.array(angle)), start.object_quat[0]
    )
    state = sim.make_state(
        start.q[0],
        start.object_pos[0] + np.array(shift),
        quat,
        setpoint=start.setpoint[0],
        target=start.target[0],
    )
    return sim.readout(state)


def _score(task, sim, readouts: list[Readout], goal=None):
    first = readouts[0]
    goal = first.object_quat if goal is None else goal
    episodes = EpisodeVars.start(first, goal)
    rewards, outcomes = [], []
    for readout in readouts[1:]:
        outcome = task.evaluate(readout, episodes, 1.0, np.array([False]), sim.hand.control_dt)
        rewards.append(float(outcome.reward[0]))
        outcomes.append(outcome)
    return rewards, outcomes


def test_hot_path_helpers_compute_what_numpy_computes() -> None:
    """``cross`` is ``np.cross`` bit for bit; ``finite`` is ``np.nan_to_num``, handing back
    finite input itself instead of a copy."""
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(16, 3)), rng.normal(size=(16, 3))
    assert np.array_equal(cross(a, b), np.cross(a, b))
    assert np.array_equal(cross(a[0], b), np.cross(a[0], b))
    bad = a.copy()
    bad[2, 1], bad[3, 0] = np.nan, np.inf
    assert np.array_equal(finite(bad), np.nan_to_num(bad))
    assert finite(a) is a


def test_twist_about_z_is_unwrapped_over_full_turns() -> None:
    angles = np.linspace(0, 4 * np.pi, 81)
    quats = quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), angles)
    total = sum(float(twist_about_z(quats[i], quats[i + 1])) for i in range(80))
    assert total == pytest.approx(4 * np.pi)


def test_gait_rewards_rotation_about_plus_z(sim) -> None:
    task = load_task("gait")
    forward = [_turned(sim, 0.05 * k) for k in range(4)]
    backward = [_turned(sim, -0.05 * k) for k in range(4)]
    rewards, outcomes = _score(task, sim, forward)
    assert min(rewards) > gait_module.ALIVE  # rotation term on top of holding
    assert outcomes[-1].rotation_z[0] == pytest.approx(0.15, abs=1e-9)
    back, _ = _score(task, sim, backward)
    assert max(back) < 0


def test_gait_penalises_drift_beyond_the_free_zone_only(sim) -> None:
    task = load_task("gait")
    still = _score(task, sim, [_turned(sim, 0.0), _turned(sim, 0.0, shift=(0.005, 0, 0))])[0]
    drifted = _score(task, sim, [_turned(sim, 0.0), _turned(sim, 0.0, shift=(0.03, 0, 0))])[0]
    assert still[0] == pytest.approx(gait_module.ALIVE)
    assert drifted[0] < still[0] - 0.3


def test_gait_reward_avoids_the_prototypes_failure_modes(sim) -> None:
    """Holding on from the root pays more than twisting ~1 rad and dropping, even with slow
    creep; gaiting pays more than holding; non-fingertip contact costs a little and never
    ends an episode."""
    task = load_task("gait")
    steps = task.episode_steps
    creep = [_turned(sim, 0.0, shift=(0.00008 * k, 0, 0)) for k in range(steps + 1)]
    hold_return = sum(_score(task, sim, creep)[0])
    twist = [_turned(sim, 0.1 * k) for k in range(11)]  # 1 rad at 1 rad/s
    twist_rewards, _ = _score(task, sim, twist)
    dropped_at = EpisodeVars.start(twist[0], twist[0].object_quat)
    dropped_at.steps[:] = len(twist_rewards)
    twist_and_drop = sum(twist_rewards) + float(task.drop_reward(dropped_at)[0])
    gaiting = [_turned(sim, 0.05 * k) for k in range(steps + 1)]  # 0.5 rad/s for 10 s
    gait_return = sum(_score(task, sim, gaiting)[0])
    assert gait_return > hold_return > twist_and_drop + 10
    touching = _turned(sim, 0.0)
    touching.non_tip_contact[:] = 2
    rewards, outcomes = _score(task, sim, [_turned(sim, 0.0), touching])
    assert rewards[0] == pytest.approx(gait_module.ALIVE - 2 * gait_module.W_NON_TIP)
    assert not outcomes[0].dropped[0]


def test_gait_dropping_always_costs_more_than_staying(sim) -> None:
    """Penalties are capped at PENALTY_CAP per step and a drop forfeits that much for every
    remaining step, so no state makes ending the episode pay (version 1's failure: a random
    policy's drift penalty outweighed the alive bonus and PPO learned to drop early)."""
    task = load_task("gait")
    cap = gait_module.PENALTY_CAP
    far = _score(task, sim, [_turned(sim, 0.0), _turned(sim, 0.0, shift=(0.2, 0, 0))])[0]
    assert far[0] == pytest.approx(-cap)  # 19 cm of drift, not held: the cap, no more
    episodes = EpisodeVars.start(_turned(sim, 0.0), _turned(sim, 0.0).object_quat)
    for done in range(task.episode_steps):
        episodes.steps[:] = done
        remaining = task.episode_steps - done - 1
        drop = float(task.drop_reward(episodes)[0])
        assert drop == pytest.approx(DROP_PENALTY - cap * remaining)
        assert drop < -cap * remaining  # worse than the worst way of staying still
    assert load_task("gait").version == get_registry().get("task", "gait").version == "2"


@pytest.mark.parametrize("name", ["g2r", "reorient"])
def test_goal_tasks_reward_moving_towards_the_goal(sim, name: str) -> None:
    task = load_task(name)
    goal = _turned(sim, 0.6).object_quat
    towards = [_turned(sim, a) for a in (0.0, 0.03, 0.06)]
    away = [_turned(sim, a) for a in (0.0, -0.03, -0.06)]
    rewards, outcomes = _score(task, sim, towards, goal)
    assert all(r > 0 for r in rewards)
    assert outcomes[-1].orientation_error[0] == pytest.approx(0.54, abs=1e-6)
    assert all(r < 0 for r in _score(task, sim, away, goal)[0])


@pytest.mark.parametrize("name", ["g2r", "reorient"])
def test_a_state_meeting_all_four_criteria_is_a_success(sim, name: str) -> None:
    task = load_task(name)
    goal = _turned(sim, 0.1).object_quat
    rewards, outcomes = _score(task, sim, [_turned(sim, 0.0), _turned(sim, 0.1)], goal)
    assert outcomes[0].success[0]
    assert rewards[0] > task.c_success  # progress plus the success bonus
    moving = _turned(sim, 0.1)
    moving.object_angvel[:] = [0.0, 0.0, 1.0]  # still spinning: criterion 4 fails
    assert not _score(task, sim, [_turned(sim, 0.0), moving], goal)[1][0].success[0]
    far = _score(task, sim, [_turned(sim, 0.0), _turned(sim, 0.5)], goal)[1][0]
    assert not far.success[0]  # criterion 1 fails


def test_observations_follow_the_paper(sim) -> None:
    readout = sim.readout(sim.initial_state())
    goal = _turned(sim, 0.3).object_quat
    sizes = {name: load_task(name).policy_observation(readout, goal).shape[-1] for name in
             ("gait", "g2r", "reorient")}  # fmt: skip
    assert sizes == {"gait": 35, "g2r": 39, "reorient": 43}
    gait = load_task("gait")
    obs = gait.policy_observation(readout, goal)[0]
    assert np.array_equal(obs[:15], readout.q[0])
    assert np.array_equal(obs[15:30], readout.target[0])
    assert obs[30:].tolist() == [1.0] * 5
    critic = gait.critic_observation(readout, goal)[0]
    assert critic.shape == (35 + 13 + 15,)
    assert np.allclose(critic[-15:], readout.tip_force[0].ravel())

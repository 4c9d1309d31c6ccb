"""The three tasks: rewards mean what they say, on states set by hand, on real physics."""

from __future__ import annotations

import dataclasses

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
    assert load_task("gait").version == get_registry().get("task", "gait").version == "4"


# -- gait v3: what one episode ranks -------------------------------------------------------
def _sequence(start: Readout, angles: np.ndarray, tips: np.ndarray, drop_at: int | None = None):
    """Synthetic readouts: the grasp's readout with the object turned to ``angles[k]`` about z
    and ``tips[k]`` fingertips touching; from ``drop_at`` on, the object 5 cm lower."""
    readouts = []
    for k, (angle, touching) in enumerate(zip(angles, tips, strict=True)):
        r = start[0:1]
        r = Readout(
            **{name: np.array(getattr(r, name), copy=True) for name in r.__dataclass_fields__}
        )
        r.object_quat = quat_multiply(
            quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), np.array([angle])), r.object_quat
        )
        r.tip_contact[:] = np.arange(5) < touching
        r.object_linvel[:] = 0.0
        r.object_angvel[:] = 0.0
        r.non_tip_contact[:] = 0
        if drop_at is not None and k >= drop_at:
            r.object_pos[:, 2] -= 0.05
        readouts.append(r)
    return readouts


def _gaiting(speed: float, steps: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """A gait at ``speed`` rad/s on average with a re-grasp every 2 s: for two steps of every
    twenty only two fingertips touch (the alive bonus lost) while the object slips back
    0.02 rad, and the other steps turn it a little faster to keep the mean."""
    rates = np.empty(steps)
    tips = np.full(steps + 1, 3)
    for k in range(steps):
        regrasp = k % 20 in (18, 19)
        rates[k] = -0.02 if regrasp else (speed * dt * 20 + 0.04) / 18
        tips[k + 1] = 2 if regrasp else 3
    return np.concatenate([[0.0], np.cumsum(rates)]), tips


def test_gait_v3_ranks_drop_hold_twist_and_gaiting_within_one_episode(sim) -> None:
    """dropping < holding still < the best in-grasp twist (2 rad, the fingers' reach, then
    stillness) < sustained rotation at the real hand's speeds with re-grasps, each by a
    margin; scored directly from synthetic readout sequences."""
    task = load_task("gait")
    dt = sim.hand.control_dt
    steps = task.episode_steps
    start = sim.readout(sim.initial_state())
    three = np.full(steps + 1, 3)
    still = np.zeros(steps + 1)

    def score(angles, tips, drop_at=None):
        return task.score_sequence(_sequence(start, angles, tips, drop_at), dt)

    dropped = score(still, three, drop_at=steps // 4)
    hold = score(still, three)
    twist_angles = np.minimum(np.arange(steps + 1) * 0.5 * dt, 2.0)  # 2 rad at 0.5 rad/s
    twist = score(twist_angles, three)
    steady = score(np.arange(steps + 1) * 0.3 * dt, three)  # 0.3 rad/s, three tips
    slow_gait = score(*_gaiting(0.25, steps, dt))
    fast_gait = score(*_gaiting(0.44, steps, dt))
    assert dropped.dropped[0] and not hold.dropped[0]
    assert twist.rotation_z[0] == pytest.approx(2.0)
    assert slow_gait.rotation_z[0] == pytest.approx(0.25 * steps * dt, rel=0.02)
    r = {
        name: float(s.returns[0])
        for name, s in [("drop", dropped), ("hold", hold), ("twist", twist), ("steady", steady),
                        ("slow_gait", slow_gait), ("fast_gait", fast_gait)]
    }  # fmt: skip
    assert r["drop"] + 10 < r["hold"] < r["twist"] - 10
    assert r["twist"] + 10 < r["slow_gait"] < r["fast_gait"]
    assert r["twist"] + 20 < r["steady"]
    # At version 2's 10 s the slow gait (2.5 rad, minus its re-grasps) and the twist (2 rad)
    # would be within 5 of each other; at 20 s the gait earns twice the twist's gain.
    assert (r["slow_gait"] - r["hold"]) > 2 * (r["twist"] - r["hold"])


def test_rescoring_a_recorded_rollout_gives_the_environments_returns(sim) -> None:
    """A rollout recorded on the simulator (random setpoint changes from the grasp), rescored
    from its readouts, has the return and drop the environment paid out: the reward is a
    function of readouts alone."""
    from rxr_bench.envs import EpisodeBatch

    task = load_task("gait")
    batch = EpisodeBatch(task, sim, 4, "down", None)
    batch.reset(np.arange(4), np.random.default_rng(0))
    rng = np.random.default_rng(1)
    readouts, paid = [batch.readout], np.zeros(4)
    done = np.zeros(4, dtype=bool)
    for _ in range(40):
        reward, info = batch.step(rng.uniform(-1, 1, size=(4, sim.hand.n_joints)))
        readouts.append(batch.readout)
        paid[~done] += reward[~done]
        done |= info["terminated"]
    score = task.score_sequence(readouts, sim.hand.control_dt)
    assert np.allclose(score.returns, paid)
    assert np.array_equal(score.dropped, done)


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
    start = readout.target
    sizes = {name: load_task(name).policy_observation(readout, goal, start).shape[-1]
             for name in ("gait", "g2r", "reorient")}  # fmt: skip
    assert sizes == {"gait": 35, "g2r": 39, "reorient": 43}
    reorient = load_task("reorient").policy_observation(readout, goal)[0]
    assert np.array_equal(reorient[:15], readout.q[0])  # absolute joints
    assert np.array_equal(reorient[15:30], readout.target[0])
    gait = load_task("gait")
    assert gait.start_relative
    obs = gait.policy_observation(readout, goal, start)[0]
    assert np.array_equal(obs[:15], readout.q[0] - start[0])  # relative to the start
    assert np.array_equal(obs[15:30], np.zeros(15))  # the start's own setpoints
    assert obs[30:].tolist() == [1.0] * 5
    moved = start - 0.2
    assert np.allclose(gait.policy_observation(readout, goal, moved)[0][15:30], 0.2)
    with pytest.raises(ValueError, match="start setpoints"):
        gait.policy_observation(readout, goal)
    critic = gait.critic_observation(readout, goal, start)[0]
    assert critic.shape == (35 + 13 + 15,)
    assert np.array_equal(critic[:35], obs)
    assert np.allclose(critic[-15:], readout.tip_force[0].ravel())


def test_the_setpoints_option_shows_where_the_fingers_sit_which_relative_joints_hide(sim) -> None:
    """Two grasps that differ only in how far the fingers are rolled look the same to the
    start-relative observation at their starts; with ``setpoints`` the policy also sees
    the absolute setpoints, in their own block that the finger relabelling turns as it
    turns the joints, within the joint ranges' bounds."""
    readout = sim.readout(sim.initial_state())
    goal = readout.object_quat
    rolled = dataclasses.replace(readout, target=readout.target + 0.3)
    plain, seeing = load_task("gait"), load_task("gait", {"setpoints": True})
    assert not plain.observes_setpoints and seeing.observes_setpoints
    starts = [plain.policy_observation(r, goal, r.target)[0] for r in (readout, rolled)]
    assert np.array_equal(starts[0][15:35], starts[1][15:35])  # relative: the same
    seen = [seeing.policy_observation(r, goal, r.target)[0] for r in (readout, rolled)]
    assert seen[0].shape == (seeing.policy_size(15, 5),) == (50,)
    assert np.array_equal(seen[0][:35], starts[0])  # the plain observation, then
    assert np.array_equal(seen[0][35:], readout.target[0])  # the absolute setpoints
    assert np.allclose(seen[1][35:] - seen[0][35:], 0.3)
    assert seeing.critic_observation(readout, goal, readout.target).shape[-1] == 50 + 13 + 15
    low, high = seeing.policy_bounds(sim.hand.joint_ranges, 5)
    assert len(low) == len(high) == 50
    assert np.array_equal(low[35:], sim.hand.joint_ranges[:, 0])
    assert np.array_equal(high[35:], sim.hand.joint_ranges[:, 1])
    observation, action = seeing.finger_rotation(15, 5)
    assert np.array_equal(observation[35:], 35 + action)  # the setpoints turn as joints do
    assert np.array_equal(observation[:35], plain.finger_rotation(15, 5)[0])

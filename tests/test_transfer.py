"""Training for transfer: the gait task's target-speed reward and the sim-to-real curriculum."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rxr_bench.build import build_simulator
from rxr_bench.envs import EpisodeBatch, load_task
from rxr_bench.envs.torch_env import RxrTorchEnv
from rxr_bench.envs.transfer import STAGES, active_stages
from rxr_bench.errors import UsageError
from rxr_bench.plugins import get_registry
from rxr_bench.rotations import quat_from_axis_angle, quat_multiply
from rxr_bench.task import EpisodeVars


@pytest.fixture(scope="module")
def sim():
    simulator = build_simulator(get_registry(), "mujoco", "cube")
    yield simulator
    simulator.close()


def _rotation_reward(task, sim, rate: float, speed_target: float) -> float:
    """Gait's reward for one step turning the held cube at ``rate`` rad/s about +z."""
    start = sim.readout(sim.initial_state())
    turn = quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), np.array(rate * 0.1))
    state = sim.make_state(
        start.q[0],
        start.object_pos[0],
        quat_multiply(turn, start.object_quat[0]),
        setpoint=start.setpoint[0],
        target=start.target[0],
    )
    episodes = EpisodeVars.start(start, start.object_quat, speed_target)
    outcome = task.evaluate(sim.readout(state), episodes, 1.0, np.array([False]), 0.1)
    return float(outcome.reward[0])


def test_the_target_speed_reward_peaks_at_the_target(sim) -> None:
    task = load_task("gait", {"target_speed": 0.4})
    tracked = {r: _rotation_reward(task, sim, r, 0.4) for r in (0.0, 0.2, 0.4, 0.5, 0.6)}
    assert max(tracked, key=tracked.get) == 0.4
    assert tracked[0.5] < tracked[0.4] and tracked[0.6] < tracked[0.5]
    assert tracked[0.2] < tracked[0.4]
    maximised = {r: _rotation_reward(task, sim, r, 0.0) for r in (0.4, 0.6, 1.0)}
    assert maximised[0.6] > maximised[0.4]  # speed target 0: the benchmark's maximising reward
    assert maximised[1.0] == pytest.approx(maximised[0.6])  # paid up to 0.6 rad/s, no more
    assert maximised[0.4] == pytest.approx(tracked[0.4])  # both equal up to the target
    with pytest.raises(UsageError, match=r"target_speed must be within 0\.\.0\.6"):
        load_task("gait", {"target_speed": 2.0})
    with pytest.raises(UsageError, match="no option 'speed'"):
        load_task("gait", {"speed": 2.0})


def test_curriculum_stages_come_on_in_the_papers_order() -> None:
    assert active_stages(None) == ()
    assert active_stages(0.0) == ()
    assert [len(active_stages(k / 8)) for k in range(9)] == [0, 1, 2, 3, 4, 5, 6, 7, 7]
    assert active_stages(1.0) == STAGES
    assert STAGES[:3] == ("servo_limits", "latency", "tracking")


def test_the_batch_applies_each_stage_and_lifts_them_outside_training(sim) -> None:
    task = load_task("gait", {"transfer": True, "target_speed": 0.4})
    batch = EpisodeBatch(task, sim, 8, "down", None, transfer_seed=3)
    rng = np.random.default_rng(0)
    assert batch.speed_target == 0.4  # outside training: the configured task
    batch.set_training_progress(0.0)
    assert batch.speed_target == 0.0 and math.isinf(sim.params.velocity_limit)
    batch.set_training_progress(2 / 8)
    assert sim.params.velocity_limit == 0.6 and sim.params.latency == 0.05
    assert sim.params.torque_limit == 0.5 and batch.speed_target == 0.0
    batch.set_training_progress(1.0)
    assert batch.speed_target == 0.4
    batch.reset(np.arange(8), rng)
    offsets = batch.transfer.offsets
    assert np.all(np.abs(offsets) <= 0.1) and np.abs(offsets).min() > 0
    raw = sim.readout(batch.states)
    assert np.allclose(batch.readout.q, raw.q - offsets)
    force = np.linalg.norm(np.nan_to_num(raw.tip_force), axis=-1)
    assert np.array_equal(batch.readout.tip_contact, force > 1.0)
    assert np.allclose(batch.episodes.speed_target, 0.4)
    pushed = 0
    frictions = set()
    for _ in range(240):  # friction is redrawn once per episode (200 steps)
        pushes = batch.transfer.advance()
        pushed += 0 if pushes is None else int((np.abs(pushes).sum(axis=-1) > 0).sum())
        frictions.add(batch.transfer.friction)
    assert 0.05 * 1920 < pushed < 0.15 * 1920  # 10 % of copy-steps
    assert len(frictions) >= 2 and all(0.6 <= f <= 1.4 for f in frictions)
    batch.set_training_progress(None)
    assert math.isinf(sim.params.velocity_limit) and sim.params.latency == 0.0
    assert sim.params.torque_limit is None and sim.params.friction_scale == 1.0
    assert np.all(batch.transfer.offsets == 0)


def test_the_trainer_drives_the_curriculum_by_training_steps(sim) -> None:
    task = load_task("gait", {"transfer": True})
    batch = EpisodeBatch(task, sim, 4, "down", None)
    env = RxrTorchEnv(batch, None, seed=0, schedule_steps=80)
    seen = []
    env.reset()
    for _ in range(20):
        td = env.rand_step(env.reset() if not seen else None)
        seen.append(batch.transfer.stages)
        del td
    assert seen[0] == ()  # 4 of 80 steps
    assert seen[-1] == STAGES  # 80 of 80
    assert [len(s) for s in seen] == sorted(len(s) for s in seen)
    batch.set_training_progress(None)


def test_run_refuses_bad_task_options_before_making_a_run_directory(
    tmp_path, capsys: pytest.CaptureFixture[str]
) -> None:
    from rxr_bench.cli import main

    out = tmp_path / "run"
    base = ["run", "--method", "fi", "--object", "cube", "--budget", "smoke", "--out", str(out)]
    assert main([*base, "--task", "gait", "--task-option", "target_speed=9"]) == 2
    assert "target_speed must be within" in capsys.readouterr().err
    assert main([*base, "--task", "g2r", "--task-option", "transfer=true"]) == 2
    assert "task 'g2r' has no option 'transfer'" in capsys.readouterr().err
    assert main([*base, "--task", "gait", "--task-option", "transfer=maybe"]) == 2
    assert "expects true/false" in capsys.readouterr().err
    assert not out.exists()

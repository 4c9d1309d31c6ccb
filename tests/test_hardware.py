"""Hardware targets: the sim-to-real stand-in's limits, its revolutions table and leaderboard
columns (the real hand's target, its emulator and set-up commands: test_dynamixel.py)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rxr_bench.envs import load_task
from rxr_bench.errors import UsageError
from rxr_bench.hardware import (
    TargetContext,
    run_trials,
)
from rxr_bench.plugins import get_registry
from rxr_bench.resolve import RunRequest, resolve_run
from rxr_bench.runner import Run
from rxr_bench_plugins.hardware.sim2real import plain_sim, sim2real

GAIT = load_task("gait")
IDS = list(range(1, 16))


# -- sim2real ------------------------------------------------------------------------------
@pytest.mark.parametrize("simulator", ["mujoco", "pybullet"])
def test_sim2real_setpoints_arrive_late_and_joints_move_no_faster_than_the_limit(
    simulator: str,
) -> None:
    """A setpoint step of -0.3 rad on each joint of a finger in turn: in sim2real nothing moves
    for the 0.05 s latency, and then no faster than 0.6 rad/s (5 % for the PD loop's ripple);
    plain simulation moves within a few milliseconds and many times faster."""
    context = TargetContext(simulator, "cube", "gait")
    for make in (sim2real, plain_sim):
        target = make(context)
        with target:
            start = target.home(0)
            assert target.sim is not None
            dt = target.hand.physics_dt
            for joint in range(3):
                setpoint = start.setpoint.copy()
                setpoint[joint] -= 0.3
                result = target.sim.step(
                    target.state, np.tile(setpoint, (1, 3, 1)), record_substeps=True
                )
                assert result.substep_q is not None
                q = np.concatenate([[start.q[joint]], result.substep_q[0, :, joint]])
                onset = np.argmax(np.abs(q - q[0]) > 2e-3) * dt
                fastest = float(np.abs(np.diff(q)).max() / dt)
                if target.name == "sim2real":
                    assert onset >= 0.05 - 1e-9, (joint, onset)
                    assert fastest <= 0.6 * 1.05, (joint, fastest)
                    assert abs(q[-1] - q[0]) > 0.03  # it did move, after the latency
                else:
                    assert onset <= 0.006 and fastest > 3.0, (joint, onset, fastest)


def test_sim2real_holds_a_still_grasp_under_every_limit_and_varies_between_trials() -> None:
    """Homing happens before the limits apply, so a policy that holds still keeps the cube
    for the whole trial; the per-trial draws (offsets, friction, pushes) differ by trial and
    repeat with the seed."""
    context = TargetContext("mujoco", "cube", "gait")

    def still(observation: np.ndarray) -> np.ndarray:
        return np.zeros((1, 15))

    first = run_trials(sim2real(context), still, GAIT, trials=3, trial_seconds=3.0)
    again = run_trials(sim2real(context), still, GAIT, trials=3, trial_seconds=3.0)
    assert [r.dropped for r in first] == [False] * 3
    assert all(r.seconds == pytest.approx(3.0) for r in first)
    assert [r.rotation for r in first] == [r.rotation for r in again]
    assert len({r.rotation for r in first}) == 3


def test_a_trial_shows_the_policy_its_joints_relative_to_the_trials_start() -> None:
    """Gait observes joints relative to the episode's start; on a target the start is the
    homed grasp's setpoints, so the first observation's setpoint part is zero and a
    policy's moves show up there as offsets from it, as in simulation."""
    context = TargetContext("mujoco", "cube", "gait")
    seen: list[np.ndarray] = []

    def close_finger(observation: np.ndarray) -> np.ndarray:
        seen.append(observation[0].copy())
        return np.full((1, 15), 0.5)

    run_trials(plain_sim(context), close_finger, GAIT, trials=1, trial_seconds=0.3)
    assert len(seen) == 3
    assert np.array_equal(seen[0][15:30], np.zeros(15))
    assert np.all(seen[1][15:30] != 0.0) and np.all(np.abs(seen[2][15:30]) > np.abs(seen[1][15:30]))


def test_sim2real_options_are_checked() -> None:
    context = TargetContext("mujoco", "cube", "gait")
    with pytest.raises(UsageError, match="friction_range must be below 1"):
        sim2real(context, friction_range=1.5)
    with pytest.raises(UsageError, match="latency must be within"):
        run_trials(sim2real(context, latency=0.5), lambda o: np.zeros((1, 15)), GAIT, 1, 1.0)


def test_hardware_targets_refuse_tasks_whose_policy_needs_the_object_pose() -> None:
    context = TargetContext("mujoco", "cube", "g2r")
    with pytest.raises(UsageError, match="does not sense"):
        run_trials(plain_sim(context), lambda o: np.zeros((1, 15)), load_task("g2r"), 1, 1.0)


def test_a_transfer_run_records_its_task_options_and_evaluates_on_plain_physics(
    smoke_run: Path,
) -> None:
    config = json.loads((smoke_run / "config.json").read_text())
    assert config["request"]["task_options"] == {"transfer": True}
    written = json.loads((smoke_run / "evaluation.json").read_text())
    run = Run(smoke_run, progress=False, log=False)
    assert written == run.evaluate_checkpoint()  # evaluate rebuilds the task with its options
    with pytest.raises(UsageError, match="no option 'transfr'"):
        resolve_run(get_registry(), RunRequest("fi", "gait", "cube", task_options={"transfr": 1}))


def test_evaluate_on_sim2real_prints_the_table_and_the_leaderboard_shows_the_gap(
    smoke_run: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from rxr_bench.cli import main

    for target in ("sim", "sim2real"):
        code = main(
            ["evaluate", str(smoke_run), "--target", target, "--protocol", "revolutions",
             "--trial-seconds", "5"]
        )  # fmt: skip
        assert code == 0
        out = capsys.readouterr().out
        assert f"revolutions on {target}: fi / gait / cube (mujoco), 10 trials" in out
        assert "median revolutions" in out and "mean speed" in out
        stored = json.loads((smoke_run / "targets" / f"{target}-revolutions.json").read_text())
        assert stored["complete"] and len(stored["trials"]) == 10
        trials = stored["trials"]
        expected = float(np.median([t["revolutions"] for t in trials]))
        assert stored["metrics"]["median_revolutions"] == expected
        speed = sum(t["rotation"] for t in trials) / sum(t["seconds"] for t in trials)
        assert stored["metrics"]["mean_speed"] == pytest.approx(speed)
    assert main(["leaderboard", str(smoke_run), "--format", "json"]) == 0
    data = json.loads(capsys.readouterr().out)
    tables = {
        (t["protocol"], t["metric"]): t
        for t in data["tables"]
        if t["protocol"] == "revolutions on hardware targets"
    }
    assert set(tables) == {
        ("revolutions on hardware targets", "median_revolutions"),
        ("revolutions on hardware targets", "mean_speed"),
    }
    speed = tables[("revolutions on hardware targets", "mean_speed")]
    assert speed["task_version"] == 'gait v4 {"transfer": true}'
    assert speed["methods"] == ["fi · sim", "fi · sim2real", "fi · sim2real gap"]
    cells = speed["rows"][0]["cells"]
    sim = json.loads((smoke_run / "targets" / "sim-revolutions.json").read_text())
    real = json.loads((smoke_run / "targets" / "sim2real-revolutions.json").read_text())
    assert cells["fi · sim"]["iqm"] == sim["metrics"]["mean_speed"]
    assert cells["fi · sim2real"]["iqm"] == real["metrics"]["mean_speed"]
    gap = real["metrics"]["mean_speed"] - sim["metrics"]["mean_speed"]
    assert cells["fi · sim2real gap"]["iqm"] == pytest.approx(gap)
    assert main(["leaderboard", str(smoke_run)]) == 0
    markdown = capsys.readouterr().out
    assert "| fi · sim | fi · sim2real | fi · sim2real gap |" in markdown


def test_evaluate_target_usage_errors(smoke_run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from rxr_bench.cli import main

    cases = [
        (["--target", "sim2rael"], "did you mean 'sim2real'"),
        (["--target", "sim", "--protocol", "returns"], "valid: revolutions"),
        (["--target", "sim2real", "--target-option", "latency=x"], "'latency' expects float"),
        (["--protocol", "revolutions"], "need --target"),
        (["--target", "sim", "--trials", "0"], "--trials must be at least 1"),
    ]
    for extra, message in cases:
        assert main(["evaluate", str(smoke_run), *extra]) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, err

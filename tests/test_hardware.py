"""Hardware targets: the sim-to-real stand-in's limits, its revolutions table and leaderboard
columns, and the real-hand target against an emulated XM430 bus through the real SDK."""

from __future__ import annotations

import io
import json
import math
import os
import time
from pathlib import Path

import numpy as np
import pytest

from rxr_bench.budgets import get_budget
from rxr_bench.envs import load_task
from rxr_bench.errors import HardwareError, UsageError
from rxr_bench.hardware import (
    HandReading,
    TargetContext,
    TouchSource,
    TrialMonitor,
    TrialResult,
    run_trials,
)
from rxr_bench.plugins import get_registry
from rxr_bench.resolve import RunRequest, resolve_run
from rxr_bench.runner import Run
from rxr_bench_plugins.hardware.dynamixel import DynamixelHand, OperatorMonitor
from rxr_bench_plugins.hardware.joint_map import example_joint_map, load_joint_map
from rxr_bench_plugins.hardware.sim2real import plain_sim, sim2real
from rxr_bench_plugins.hardware.xm430_emulator import (
    EmulatedBus,
    crc16,
    packet,
    stuff,
    unstuff,
)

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


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A gait smoke run trained for transfer (the workflow the targets are for)."""
    cache = tmp_path_factory.mktemp("cache")
    previous = os.environ.get("RXR_BENCH_CACHE")
    os.environ["RXR_BENCH_CACHE"] = str(cache)
    try:
        request = RunRequest(
            method="fi", task="gait", object="cube", task_options={"transfer": True}
        )
        resolved = resolve_run(get_registry(), request)
        directory = tmp_path_factory.mktemp("runs") / "fi-smoke"
        run = Run.create(resolved, get_budget("smoke"), directory, progress=False, log=False)
        run.execute()
    finally:
        if previous is None:
            os.environ.pop("RXR_BENCH_CACHE")
        else:
            os.environ["RXR_BENCH_CACHE"] = previous
    return directory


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
        speeds = [t["rotation"] / t["seconds"] for t in trials]
        assert stored["metrics"]["mean_speed"] == pytest.approx(np.mean(speeds))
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
    assert speed["task_version"] == 'gait v3 {"transfer": true}'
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


# -- the emulator and the real-hand target -------------------------------------------------
def test_protocol_packets_round_trip_with_stuffing_and_the_sdk_crc() -> None:
    from dynamixel_sdk import PacketHandler

    body = bytes([0x03, 0xFF, 0xFF, 0xFD, 0x01])
    assert stuff(body) == bytes([0x03, 0xFF, 0xFF, 0xFD, 0xFD, 0x01])
    assert unstuff(stuff(body)) == body
    frame = packet(1, 0x03, body[1:])
    sdk = PacketHandler(2.0)
    assert crc16(frame[:-2]) == sdk.updateCRC(0, list(frame[:-2]), len(frame) - 2)


@pytest.fixture
def joint_map(tmp_path: Path) -> Path:
    path = tmp_path / "joint_map.toml"
    path.write_text(example_joint_map())
    return path


class StepsTracker(TrialMonitor):
    """A tracker plugin for the tests: the object 'drops' after 8 steps, one revolution."""

    def begin(self, trial: int) -> None:
        self.steps = 0

    def update(self, reading: HandReading) -> bool:
        self.steps += 1
        return self.steps >= 8

    def finish(self, trial: int, steps: int, seconds: float) -> TrialResult:
        return TrialResult(1, 2 * math.pi, seconds, True, steps)


class HalfTouch(TouchSource):
    def read(self) -> np.ndarray:
        return np.array([0.5, 1.5, 0.0, 2.0, 0.9])


class Shown(io.StringIO):
    """What the target printed for the operator."""

    def __contains__(self, text: object) -> bool:
        return str(text) in self.getvalue()


def _torque_off(bus: EmulatedBus) -> bool:
    """Whether every servo's torque is off, once the bus has taken the last packet (the
    emulator serves in its own thread, and a sync write has no reply to wait for)."""
    deadline = time.monotonic() + 2.0
    while any(bus.torque().values()) and time.monotonic() < deadline:
        time.sleep(0.01)
    return not any(bus.torque().values())


def _hand(port: str, joint_map: Path, tracker: str, **options) -> tuple[DynamixelHand, Shown]:
    read_fd, write_fd = os.pipe()
    stdin = os.fdopen(read_fd, "r")
    with os.fdopen(write_fd, "w") as placements:  # the operator presses Enter to place
        placements.write("\n" * 4)
    out = Shown()
    hand = DynamixelHand(
        TargetContext("mujoco", "cube", "gait"),
        port=port,
        joint_map=str(joint_map),
        homing_speed=6.0,
        tracker=tracker,
        stdin=stdin,
        stdout=out,
        **options,
    )
    return hand, out


def test_a_full_trial_runs_through_the_real_sdk_one_sync_write_per_step(
    joint_map: Path, tmp_path: Path
) -> None:
    log = tmp_path / "bus.jsonl"
    with EmulatedBus(IDS, velocity_limit=6.0, log_path=log) as bus:
        hand, out = _hand(
            bus.port, joint_map, "tests.test_hardware:StepsTracker",
            touch="tests.test_hardware:HalfTouch",
        )  # fmt: skip
        readings: list[HandReading] = []

        def policy(observation: np.ndarray) -> np.ndarray:
            readings.append(observation)
            return np.full((1, 15), 0.5)

        before = len(bus.instructions("sync_write"))
        results = run_trials(hand, policy, GAIT, trials=1, trial_seconds=5.0)
        torque_off = _torque_off(bus)
    [result] = results
    assert (result.revolutions, result.dropped, result.steps) == (1, True, 8)
    assert result.seconds == pytest.approx(0.7)  # 7 steps held before the drop
    assert torque_off and "dynamixel: torque off" in out
    entries = [json.loads(line) for line in log.read_text().splitlines()]
    pings = [e["id"] for e in entries if e["instruction"] == "ping"]
    assert pings == IDS  # every servo checked before torque went on
    goal_writes = [e for e in entries if e["instruction"] == "sync_write" and e["address"] == 116]
    assert all(e["ids"] == IDS for e in goal_writes)
    # the trial: 8 control steps after homing, one goal sync write each
    trial_writes = goal_writes[-8:]
    times = np.diff([e["time"] for e in trial_writes])
    assert np.all(times > 0.08) and np.all(times < 0.2)
    assert len(goal_writes) - before >= 8
    reads = [e for e in entries if e["instruction"] == "sync_read"]
    assert all(e["ids"] == IDS and e["address"] == 132 for e in reads)
    # the policy saw [q, setpoint, touch]; touch thresholded at 1 N
    assert np.array_equal(readings[0][0, 30:], [0, 1, 0, 1, 0])
    grasp = hand.grasp.q_close
    assert np.allclose(readings[0][0, 15:30], np.clip(grasp, *hand.hand.joint_ranges.T), atol=1e-6)


@pytest.mark.parametrize("fault", ["drop_reply", "corrupt_checksum"])
def test_a_lost_or_corrupt_reply_turns_the_torque_off_and_stops(
    fault: str, joint_map: Path
) -> None:
    with EmulatedBus(IDS, velocity_limit=6.0) as bus:
        hand, out = _hand(bus.port, joint_map, "tests.test_hardware:StepsTracker")
        calls = 0

        def policy(observation: np.ndarray) -> np.ndarray:
            nonlocal calls
            calls += 1
            if calls == 3:
                bus.inject(fault, servo_id=7)
            return np.zeros((1, 15))

        with pytest.raises(HardwareError) as error:
            run_trials(hand, policy, GAIT, trials=1, trial_seconds=5.0)
        torque_off = _torque_off(bus)
    kind = "lost reply" if fault == "drop_reply" else "corrupt reply"
    assert f"{kind} from servo 7 (f2_roll)" in str(error.value)
    assert "torque off, stopped" in str(error.value)
    assert torque_off and "dynamixel: torque off" in out


def test_ctrl_c_mid_trial_turns_the_torque_off(joint_map: Path) -> None:
    with EmulatedBus(IDS, velocity_limit=6.0) as bus:
        hand, out = _hand(bus.port, joint_map, "tests.test_hardware:StepsTracker")

        def policy(observation: np.ndarray) -> np.ndarray:
            if bus.torque()[1]:
                raise KeyboardInterrupt
            return np.zeros((1, 15))

        with pytest.raises(KeyboardInterrupt):
            run_trials(hand, policy, GAIT, trials=1, trial_seconds=5.0)
        assert _torque_off(bus) and "dynamixel: torque off" in out


def _rename_joint(text: str) -> str:
    return text.replace("[joints.f3_flex2]", "[joints.f3_flex9]")


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda t: t.replace("id = 5\n", "id = 4\n"), "servo id 4 is used twice"),
        (_rename_joint, "unknown joint 'f3_flex9'"),
        (lambda t: t.split("[joints.f4_flex2]")[0], "joint 'f4_flex2' is missing"),
        (lambda t: t.replace("direction = 1", "direction = 2", 1), "direction must be 1 or -1"),
    ],
)
def test_a_bad_joint_map_is_refused_before_anything_moves(
    edit, message: str, joint_map: Path
) -> None:
    joint_map.write_text(edit(joint_map.read_text()))
    with EmulatedBus(IDS) as bus:
        with pytest.raises(UsageError, match=message):
            _hand(bus.port, joint_map, "operator")
        assert bus.log == []  # not one byte reached the bus


def test_the_shipped_joint_map_template_is_valid() -> None:
    root = Path(__file__).resolve().parent.parent
    shipped = root / "docs" / "hardware" / "joint_map.example.toml"
    assert shipped.read_text() == example_joint_map()
    assert load_joint_map(shipped).ids == IDS


def test_a_missing_servo_is_found_by_ping_before_torque_goes_on(joint_map: Path) -> None:
    with EmulatedBus([i for i in IDS if i != 9]) as bus:
        hand, _ = _hand(bus.port, joint_map, "operator")
        with pytest.raises(HardwareError, match=r"servo 9 \(f2_flex2\) does not answer a ping"):
            run_trials(hand, lambda o: np.zeros((1, 15)), GAIT, trials=1, trial_seconds=1.0)
        assert not any(bus.torque().values())
        assert [e for e in bus.instructions("sync_write") if e["address"] != 64] == []


def test_the_operator_marks_the_drop_and_counts_revolutions() -> None:
    read_fd, write_fd = os.pipe()
    stdin = os.fdopen(read_fd, "r")
    writer = os.fdopen(write_fd, "w")
    shown = Shown()
    monitor = OperatorMonitor(stdin, shown)
    reading = HandReading(0.0, np.zeros(15), np.zeros(15), np.zeros(5, dtype=bool))
    monitor.begin(0)
    assert monitor.update(reading) is False
    writer.write("\nthree\n3\n")
    writer.flush()
    assert monitor.update(reading) is True
    result = monitor.finish(0, steps=12, seconds=1.1)
    assert result.revolutions == 3 and result.dropped and math.isnan(result.rotation)
    assert result.speed == pytest.approx(6 * math.pi / 1.1)
    assert "'three' is not a whole number" in shown


def test_evaluate_on_the_real_hand_target_through_the_cli(
    smoke_run: Path, joint_map: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    """The operator's keys (place, drop, 0 revolutions) come down a pipe as from a terminal."""
    from rxr_bench.cli import main

    read_fd, write_fd = os.pipe()
    with os.fdopen(write_fd, "w") as keys:
        keys.write("\n\n0\n")
    monkeypatch.setattr("sys.stdin", os.fdopen(read_fd, "r"))
    with EmulatedBus(IDS, velocity_limit=6.0) as bus:
        code = main(
            ["evaluate", str(smoke_run), "--target", "dynamixel",
             "--target-option", f"port={bus.port}", "--target-option", f"joint_map={joint_map}",
             "--target-option", "homing_speed=6", "--trials", "1", "--trial-seconds", "1"]
        )  # fmt: skip
        assert _torque_off(bus)
    assert code == 0
    out = capsys.readouterr().out
    assert "place the cube between the open fingers" in out and "torque off" in out
    assert "revolutions on dynamixel: fi / gait / cube" in out
    stored = json.loads((smoke_run / "targets" / "dynamixel-revolutions.json").read_text())
    assert stored["complete"] and stored["target"]["servo_ids"] == IDS
    assert stored["trials"][0]["rotation"] is None and stored["trials"][0]["revolutions"] == 0

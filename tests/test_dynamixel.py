"""The real hand's target, its set-up commands and the XM430 bus emulator, all through the
unmodified dynamixel-sdk (the emulator runs in a process of its own, on a pseudo-terminal)."""

from __future__ import annotations

import io
import json
import math
import os
import signal
import time
import tomllib
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from rxr_bench.envs import load_task
from rxr_bench.errors import HardwareError, UsageError
from rxr_bench.hardware import (
    HandReading,
    ObjectTracker,
    SafetyStop,
    TargetContext,
    TouchSource,
    TrackedObject,
    TrialMonitor,
    TrialResult,
    run_trials,
)
from rxr_bench_plugins.hardware.dynamixel.bus import Bus, BusError
from rxr_bench_plugins.hardware.dynamixel.control_table import (
    CENTRE,
    FIELDS,
    STEPS_PER_RAD,
)
from rxr_bench_plugins.hardware.dynamixel.emulator import (
    EmulatedBus,
    crc16,
    packet,
    stuff,
    unstuff,
)
from rxr_bench_plugins.hardware.dynamixel.joint_map import (
    JointServo,
    example_joint_map,
    load_joint_map,
    parse_joint_map,
)
from rxr_bench_plugins.hardware.dynamixel.operator import OperatorMonitor
from rxr_bench_plugins.hardware.dynamixel.setup_commands import main as hardware_main
from rxr_bench_plugins.hardware.dynamixel.target import DynamixelHand

pytestmark = pytest.mark.serial  # timed against the wall clock: alone on the machine

GAIT = load_task("gait")
IDS = list(range(1, 16))
FAST = {"homing_speed": 6.0, "reply_wait_ms": 200.0}
"""Homing at 6 rad/s, so the tests do not wait for the real 0.3 rad/s, and 0.2 s more
for each status packet: the emulator is a process of its own, and on a busy 2-core CI
machine it was descheduled for longer than the SDK's 34 ms (lost replies, December 21)."""


# -- helpers -------------------------------------------------------------------------------
@pytest.fixture
def joint_map(tmp_path: Path) -> Path:
    path = tmp_path / "joint_map.toml"
    path.write_text(example_joint_map())
    return path


class Shown(io.StringIO):
    """What the target printed for the operator; ``on_line`` sees each line as printed."""

    def __init__(self) -> None:
        super().__init__()
        self.on_line = None

    def write(self, text: str) -> int:
        written = super().write(text)
        if self.on_line is not None and text.strip():
            self.on_line(text)
        return written

    def __contains__(self, text: object) -> bool:
        return str(text) in self.getvalue()


class Keyboard:
    """The operator's keys, down a pipe as from a terminal."""

    def __init__(self) -> None:
        read_fd, write_fd = os.pipe()
        self.stdin = os.fdopen(read_fd, "r")
        self.writer = os.fdopen(write_fd, "w")

    def type(self, text: str) -> None:
        self.writer.write(text)
        self.writer.flush()


class StepsTracker(TrialMonitor):
    """A tracker for the tests: the object 'drops' after 8 steps, one revolution."""

    def begin(self, trial: int) -> None:
        self.steps = 0

    def update(self, reading: HandReading) -> bool:
        self.steps += 1
        return self.steps >= 8

    def finish(self, trial: int, steps: int, seconds: float) -> TrialResult:
        return TrialResult(1, 2 * math.pi, seconds, True, steps)


class ScriptedObject(ObjectTracker):
    """An object tracker's stand-in (a camera, an encoder): the object turns 0.5 rad per
    control tick and leaves the hand at the 16th."""

    def begin(self, trial: int) -> None:
        self.ticks = 0

    def read(self) -> TrackedObject:
        self.ticks += 1
        return TrackedObject(0.5 * self.ticks, held=self.ticks < 16)


class HalfTouch(TouchSource):
    def read(self) -> np.ndarray:
        return np.array([0.5, 1.5, 0.0, 2.0, 0.9])


def _torque_off(bus: EmulatedBus) -> bool:
    """Whether every servo's torque is off, once the bus has taken the last packet."""
    deadline = time.monotonic() + 2.0
    while any(bus.torque().values()) and time.monotonic() < deadline:
        time.sleep(0.01)
    return not any(bus.torque().values())


def _hand(
    port: str, joint_map: Path, tracker: str = "tests.test_dynamixel:StepsTracker", **options
) -> tuple[DynamixelHand, Shown, Keyboard]:
    keyboard = Keyboard()
    keyboard.type("\n" * 4)  # the operator presses Enter to place the object
    out = Shown()
    options = {**FAST, **options}
    hand = DynamixelHand(
        TargetContext("mujoco", "cube", "gait"), port=port, joint_map=str(joint_map),
        tracker=tracker, stdin=keyboard.stdin, stdout=out, **options,
    )  # fmt: skip
    return hand, out, keyboard


def _zeros(observation: np.ndarray) -> np.ndarray:
    return np.zeros((1, 15))


def _acting(on_call: int, event: Callable[[], object], action: float = 0.0):
    """A policy that sets every action to ``action`` and runs ``event`` at its
    ``on_call``-th call (a fault injected, a stall, a signal)."""
    calls = 0

    def policy(observation: np.ndarray) -> np.ndarray:
        nonlocal calls
        calls += 1
        if calls == on_call:
            event()
        return np.full((1, 15), action)

    return policy


# -- the emulator, through the SDK ---------------------------------------------------------
def test_protocol_packets_round_trip_with_stuffing_and_the_sdk_crc() -> None:
    from dynamixel_sdk import PacketHandler

    body = bytes([0x03, 0xFF, 0xFF, 0xFD, 0x01])
    assert stuff(body) == bytes([0x03, 0xFF, 0xFF, 0xFD, 0xFD, 0x01])
    assert unstuff(stuff(body)) == body
    frame = packet(1, 0x03, body[1:])
    sdk = PacketHandler(2.0)
    assert crc16(frame[:-2]) == sdk.updateCRC(0, list(frame[:-2]), len(frame) - 2)


def _sdk_port(port: str, baudrate: int = 1_000_000):
    import dynamixel_sdk as sdk

    handler = sdk.PortHandler(port)
    assert handler.openPort() and handler.setBaudRate(baudrate)
    return sdk, handler, sdk.PacketHandler(2.0)


def test_the_emulator_is_a_w350_that_enforces_its_control_table() -> None:
    with EmulatedBus([1, 2, 3]) as bus:
        sdk, port, ph = _sdk_port(bus.port)
        model, result, error = ph.ping(port, 2)
        assert (model, result, error) == (1020, sdk.COMM_SUCCESS, 0)
        assert sorted(ph.broadcastPing(port)[0]) == [1, 2, 3]
        # read-only: the model number; range: a goal beyond the position limits
        assert ph.write2ByteTxRx(port, 1, 0, 1030)[1] == 7  # access error
        ph.write4ByteTxRx(port, 1, 48, 3000)  # max position limit
        assert ph.write4ByteTxRx(port, 1, 116, 3500)[1] == 4  # data range error
        # the EEPROM locks while torque is on
        assert ph.write1ByteTxRx(port, 1, 64, 1)[1] == 0
        assert ph.write1ByteTxRx(port, 1, 11, 5)[1] == 7
        assert ph.write1ByteTxRx(port, 1, 64, 0)[1] == 0
        assert ph.write1ByteTxRx(port, 1, 11, 5)[1] == 0
        assert bus.value(1, "operating_mode") == 5
        # an instruction it does not implement: Instruction Error
        assert ph.factoryReset(port, 1, 0xFF) == (sdk.COMM_SUCCESS, 2)
        # bulk write and bulk read
        writer = sdk.GroupBulkWrite(port, ph)
        writer.addParam(2, 84, 2, [100, 0])
        writer.addParam(3, 9, 1, [0])
        assert writer.txPacket() == sdk.COMM_SUCCESS
        reader = sdk.GroupBulkRead(port, ph)
        reader.addParam(2, 84, 2)
        reader.addParam(3, 9, 1)
        assert reader.txRxPacket() == sdk.COMM_SUCCESS
        assert reader.getData(2, 84, 2) == 100 and reader.getData(3, 9, 1) == 0
        port.closePort()


def test_malformed_packets_never_stop_the_emulator() -> None:
    with EmulatedBus([1]) as bus:
        sdk, port, ph = _sdk_port(bus.port)
        garbage = [
            b"\xff\xff\xfd\x00\x01\x01\x00",  # length field 1
            b"\xff\xff\xfd\x00\x01\xff\xff\x02",  # length far beyond the protocol's
            packet(1, 0x02, b"\x84")[:-2] + b"\x00\x00",  # a bad CRC
            packet(1, 0x02, b"\x84"),  # a read whose parameters are cut short
            bytes(range(256)),
        ]
        for frame in garbage:
            port.writePort(frame)
            time.sleep(0.05)
            port.clearPort()
        model, result, _ = ph.ping(port, 1)
        assert (model, result) == (1020, sdk.COMM_SUCCESS)
        kinds = {e["instruction"] for e in bus.log}
        assert {"malformed", "bad_crc"} <= kinds
        port.closePort()


def test_bus_time_follows_the_return_delay_and_a_servo_at_another_baud_is_deaf() -> None:
    def sync_read_ms(return_delay: int) -> float:
        with EmulatedBus(IDS, return_delay=return_delay) as bus:
            sdk, port, ph = _sdk_port(bus.port)
            reader = sdk.GroupSyncRead(port, ph, 132, 4)
            for i in IDS:
                reader.addParam(i)
            times = []
            for _ in range(30):
                start = time.perf_counter()
                assert reader.txRxPacket() == sdk.COMM_SUCCESS
                times.append(time.perf_counter() - start)
            port.closePort()
        return min(times) * 1e3

    slow, fast = sync_read_ms(250), sync_read_ms(0)
    # 15 replies x 500 us of return delay: 7.5 ms more. The fastest of 30 reads each, judged
    # at 40 % of it: the reply loop overlaps part of the delay and a busy machine slows the
    # delay-free replies most (alone 12.1 against 5.2 ms; in CI 12.8 against 7.8 at five
    # reads; beside three training runs 12.7 against 8.3 at ten, which failed at 60 %). An
    # emulator that ignored the delay would give 0.
    assert slow - fast > 0.4 * 15 * 0.5, (slow, fast)
    with EmulatedBus([1], baudrate=57_600) as bus:
        sdk, port, ph = _sdk_port(bus.port, 1_000_000)
        assert ph.ping(port, 1)[1] != sdk.COMM_SUCCESS
        port.setBaudRate(57_600)
        assert ph.ping(port, 1)[:2] == (1020, sdk.COMM_SUCCESS)
        port.closePort()


def test_a_reply_later_than_the_sdk_waits_is_lost_unless_reply_wait_ms_covers_it() -> None:
    """A reply 80 ms late is lost to the SDK's own wait (about 34 ms), as on a real bus, and
    read with ``reply_wait_ms`` 200, the emulator tests' allowance for a busy machine."""
    with EmulatedBus([3]) as emulated:
        for wait, answers in ((0.0, False), (200.0, True)):
            bus = Bus(emulated.port, 1_000_000, {3: "f1_roll"}, reply_wait_ms=wait)
            bus.open()
            try:
                bus.read(3, FIELDS["present_position"])  # on time either way
                emulated.inject("late_reply", 3)
                if answers:
                    assert bus.read(3, FIELDS["present_position"])[0] > 0
                else:
                    with pytest.raises(BusError, match=r"lost reply from servo 3 \(f1_roll\)"):
                        bus.read(3, FIELDS["present_position"])
            finally:
                bus.close()
            time.sleep(0.1)  # the late reply of the first pass arrives before the second


# -- connecting: configure, verify, start slowly -------------------------------------------
def test_connect_configures_every_servo_and_reads_it_back(joint_map: Path) -> None:
    with EmulatedBus(IDS) as bus:
        hand, _, _ = _hand(bus.port, joint_map)
        hand.connect()
        try:
            # W350 at 0.5 N·m: 0.28 A = 104 units; 0.3 rad/s homing profile = 13 units
            expected = {
                "operating_mode": 5, "current_limit": 104, "goal_current": 104,
                "profile_velocity": 250, "position_p_gain": 800, "bus_watchdog": 15,
            }  # fmt: skip
            for field, value in expected.items():
                assert bus.value(4, field) == value, field
            low, high = load_joint_map(joint_map).servos[3].step_limits()
            assert (bus.value(4, "min_position_limit"), bus.value(4, "max_position_limit")) == (
                low,
                high,
            )
            assert all(bus.torque().values())
        finally:
            hand.stop()
        assert _torque_off(bus)


def test_a_setting_that_does_not_read_back_refuses_to_start(joint_map: Path) -> None:
    with EmulatedBus(IDS) as bus:
        bus.inject("ignore_writes", 4, count=FIELDS["current_limit"].address)
        hand, _, _ = _hand(bus.port, joint_map)
        with pytest.raises(HardwareError, match=r"servo 4 \(f1_roll\) current_limit reads 1193 "):
            run_trials(hand, _zeros, GAIT, trials=1, trial_seconds=1.0)
        assert not any(bus.torque().values())
        assert [e for e in bus.instructions("sync_write") if e["address"] == 116] == []


def test_the_wrong_servo_model_or_a_missing_servo_is_refused_before_torque(
    joint_map: Path,
) -> None:
    joint_map.write_text(
        joint_map.read_text().replace('model = "XM430-W350"', 'model = "XM430-W210"', 1)
    )
    with EmulatedBus(IDS) as bus:
        hand, _, _ = _hand(bus.port, joint_map)
        with pytest.raises(
            HardwareError, match=r"servo 1 \(f0_roll\) is model 1020 \(XM430-W350\)"
        ):
            run_trials(hand, _zeros, GAIT, trials=1, trial_seconds=1.0)
    with EmulatedBus([i for i in IDS if i != 9]) as bus:
        hand, _, _ = _hand(bus.port, _write(joint_map.parent / "ok.toml", example_joint_map()))
        with pytest.raises(HardwareError, match=r"servo 9 \(f2_flex2\) does not answer a ping"):
            run_trials(hand, _zeros, GAIT, trials=1, trial_seconds=1.0)
        assert not any(bus.torque().values())
        # nothing but torque off was ever sent (and servo 9 is named as unconfirmed)
        assert {e["address"] for e in bus.instructions("sync_write")} == {64}
        assert hand.unconfirmed == [9]


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_a_joint_outside_its_range_returns_slowly_at_connect(joint_map: Path) -> None:
    servo = load_joint_map(joint_map).servos[0]  # f0_roll, range +-0.47 rad (servo 1)
    with EmulatedBus(IDS, initial={1: servo.high + 0.5}) as bus:
        hand, _, _ = _hand(bus.port, joint_map, homing_speed=0.3)
        hand.connect()
        try:
            start = bus.angles()[1]
            for _ in range(5):  # the host keeps reading (feeding the bus watchdog)
                time.sleep(0.1)
                hand._read_state()
            moved = start - bus.angles()[1]
            for _ in range(15):
                time.sleep(0.1)
                hand._read_state()
            end = bus.angles()[1]
        finally:
            hand.stop()
    assert 0.05 < moved < 0.3 * 0.5 + 0.1  # at the homing speed, not a jump
    assert end == pytest.approx(servo.high, abs=0.01)  # it stops at the range's end


# -- a trial: timing, health, goals --------------------------------------------------------
def test_a_trial_reads_one_period_after_its_goals_and_reports_bus_time(
    joint_map: Path, tmp_path: Path
) -> None:
    log = tmp_path / "bus.jsonl"
    with EmulatedBus(IDS, log_path=log) as bus:
        hand, out, _ = _hand(bus.port, joint_map, touch="tests.test_dynamixel:HalfTouch")
        seen: list[np.ndarray] = []

        def policy(observation: np.ndarray) -> np.ndarray:
            seen.append(observation)
            return np.full((1, 15), 0.5)

        [result] = run_trials(hand, policy, GAIT, trials=1, trial_seconds=5.0)
        assert _torque_off(bus)
    assert (result.revolutions, result.dropped, result.steps) == (1, True, 8)
    assert result.seconds == pytest.approx(0.7)
    assert result.late_periods == 0 and 0 < result.bus_ms_mean <= result.bus_ms_max < 60
    assert "torque off (confirmed by every servo)" in out
    entries = [json.loads(line) for line in log.read_text().splitlines()]
    goals = [e for e in entries if e["instruction"] == "sync_write" and e["address"] == 116]
    reads = [e for e in entries if e["instruction"] == "sync_read" and e["address"] == 126]
    assert all(e["ids"] == IDS for e in goals + reads)
    trial_goals = [e["time"] for e in goals][-9:-1]  # the 8 steps (the last: holding at stop)
    assert np.all(np.diff(trial_goals) > 0.08) and np.all(np.diff(trial_goals) < 0.2)
    # the observation of each step is read at the next period's start, not right after its
    # goals (a read then would see servos that have not moved yet); the lower bound leaves
    # room for goals written late in their period on a loaded machine (measured: 0.068 s
    # with three CPU-bound jobs beside the suite on 2 cores)
    for sent in trial_goals:
        after = min(e["time"] for e in reads if e["time"] > sent)
        assert 0.04 < after - sent < 0.15
    assert np.array_equal(seen[0][0, 30:], [0, 1, 0, 1, 0])  # touch thresholded at 1 N
    # the setpoints moved no faster than the velocity limit: 0.5 x 0.15 rad asked, 0.06 given
    assert np.allclose(np.diff([s[0, 15:30] for s in seen], axis=0)[1:], 0.06, atol=1e-6)


def test_a_late_period_is_counted_and_skipped_never_replayed(joint_map: Path, tmp_path) -> None:
    log = tmp_path / "bus.jsonl"
    with EmulatedBus(IDS, log_path=log) as bus:
        hand, out, _ = _hand(bus.port, joint_map, tracker="tests.test_dynamixel:ScriptedObject")
        # the loop runs late by half a period (watchdog: 3 periods)
        policy = _acting(4, lambda: time.sleep(0.15))
        [result] = run_trials(hand, policy, GAIT, trials=1, trial_seconds=5.0)
    assert result.late_periods == 1 and "1 period skipped" in out
    entries = [json.loads(line) for line in log.read_text().splitlines()]
    reads = [e["time"] for e in entries if e["instruction"] == "sync_read" and e["address"] == 126]
    gaps = np.diff(reads[-16:-2])  # the trial's period boundaries (its last read: the stop's)
    assert np.all(gaps > 0.08), gaps  # no burst of catch-up periods after the stall
    assert np.sum(gaps > 0.15) == 1 and gaps.max() < 0.25  # one period skipped, not replayed


@pytest.mark.parametrize(
    ("fault", "options", "message"),
    [
        ("overheat", {}, r"servo 5 \(f1_flex1\) reports overheating"),
        ("undervoltage", {}, r"servo 5 \(f1_flex1\) reports input voltage error"),
        (None, {"min_voltage": 12.5}, r"servo 1 \(f0_roll\) input voltage 12.0 V outside 12.5"),
        ("stall", {}, r"servo 5 \(f1_flex1\) reports overload"),
        (None, {"max_temperature": 30.0}, r"servo 1 \(f0_roll\) is at 35 °C \(limit 30 °C\)"),
    ],
)
def test_a_servo_fault_stops_the_trial_holds_and_turns_the_torque_off(
    fault, options, message: str, joint_map: Path
) -> None:
    with EmulatedBus(IDS) as bus:
        hand, _, _ = _hand(bus.port, joint_map, tracker="tests.test_dynamixel:ScriptedObject",
                           **options)  # fmt: skip
        recorded: list[TrialResult] = []
        # moving: a stall saturates only a joint asked to move
        inject = (lambda: bus.inject(fault, 5)) if fault is not None else (lambda: None)
        policy = _acting(2, inject, action=0.3)

        with pytest.raises(SafetyStop, match=message) as stop:
            run_trials(hand, policy, GAIT, trials=2, trial_seconds=3.0, on_trial=recorded.append)
        assert _torque_off(bus)
    assert "goals held, torque off, trial stopped" in str(stop.value)
    [result] = recorded  # the stopped trial is recorded, and no second trial ran
    assert result.stopped == str(stop.value) and result.revolutions == 0


def test_a_goal_outside_the_range_or_not_finite_stops_before_it_is_sent(joint_map: Path) -> None:
    with EmulatedBus(IDS) as bus:
        hand, _, _ = _hand(bus.port, joint_map)
        hand.connect()
        try:
            sent = len(bus.instructions("sync_write"))
            for goal, message in [
                (np.full(15, np.nan), r"goal for servo 1 \(f0_roll\) is not finite"),
                (np.full(15, 5.0), r"goal for servo 1 \(f0_roll\) is 5.000 rad, outside its range"),
            ]:
                with pytest.raises(SafetyStop, match=message):
                    hand._send(goal)
            writes = bus.instructions("sync_write")[sent:]
            assert all(e["address"] != 116 or e["ids"] == IDS for e in writes)
            assert not any(bus.torque().values())
        finally:
            hand.stop()


def test_a_goal_at_the_end_of_its_range_is_sent_for_any_calibrated_zero() -> None:
    """A range end that falls between two encoder steps rounds to the step inside the
    servo's position limits (rounded half of such zeros one step past them, so a setpoint
    clipped to its range stopped the trial, and the servo refused it)."""
    for offset in np.linspace(-0.5, 0.5, 101):
        servo = JointServo("f0_roll", 1, float(offset), 1, -0.6, 0.6)
        first, last = servo.step_limits()
        assert (servo.steps(servo.low), servo.steps(servo.high)) == (first, last)


def test_a_joint_map_whose_range_leaves_the_servo_steps_is_refused(joint_map: Path) -> None:
    text = joint_map.read_text().replace("offset = 0.0000", "offset = 3.0000", 1)
    with pytest.raises(UsageError, match=r"joints.f0_roll: the range .* outside 0..4095"):
        parse_joint_map(tomllib.loads(text))


# -- stopping ------------------------------------------------------------------------------
@pytest.mark.parametrize("fault", ["drop_reply", "corrupt_checksum"])
def test_a_lost_or_corrupt_reply_stops_the_trial_and_the_torque_off_is_confirmed(
    fault: str, joint_map: Path
) -> None:
    with EmulatedBus(IDS) as bus:
        hand, _out, _ = _hand(bus.port, joint_map)
        with pytest.raises(SafetyStop) as error:
            run_trials(hand, _acting(3, lambda: bus.inject(fault, 7)), GAIT, trials=1,
                       trial_seconds=5.0)  # fmt: skip
        assert _torque_off(bus)
    kind = "lost reply" if fault == "drop_reply" else "corrupt reply"
    assert f"{kind} from servo 7 (f2_roll)" in str(error.value)
    assert "torque off, trial stopped" in str(error.value)


def test_torque_off_is_retried_and_a_silent_servo_is_named(joint_map: Path) -> None:
    with EmulatedBus(IDS) as bus:
        hand, out, _ = _hand(bus.port, joint_map)
        hand.connect()
        bus.inject("drop_reply", 3, count=2)  # the first two read-backs are lost
        hand.stop()
        assert "torque off (confirmed by every servo)" in out and _torque_off(bus)
        hand, out, _ = _hand(bus.port, joint_map)
        hand.connect()
        bus.inject("silent", 11)
        hand.stop()
    assert "servo 11 (f3_flex1) did not confirm torque off after 3 tries: cut the" in out
    assert hand.unconfirmed == [11]


def test_a_second_ctrl_c_while_stopping_cannot_leave_the_torque_on(joint_map: Path) -> None:
    with EmulatedBus(IDS) as bus:
        hand, out, _ = _hand(bus.port, joint_map, open_on_stop=True)
        original = hand._torque_off
        stopping = False

        def interrupted_torque_off() -> bool:
            if stopping:
                os.kill(os.getpid(), signal.SIGINT)  # the operator presses Ctrl-C again
            return original()

        hand._torque_off = interrupted_torque_off  # type: ignore[method-assign]

        def policy(observation: np.ndarray) -> np.ndarray:
            nonlocal stopping
            stopping = True
            os.kill(os.getpid(), signal.SIGTERM)  # the first stop: SIGTERM, as Ctrl-C
            return np.zeros((1, 15))

        with pytest.raises(KeyboardInterrupt):
            run_trials(hand, policy, GAIT, trials=1, trial_seconds=5.0)
        assert _torque_off(bus)
        opened = bus.angles()
    assert "SIGINT while stopping: ignored until torque off" in out
    # open_on_stop: the hand opened before the torque went off (example map: servo = joint)
    q_open = np.clip(hand.grasp.q_open, hand.low, hand.high)
    assert np.allclose([opened[i] for i in IDS], q_open, atol=0.02)


# -- the operator and trackers -------------------------------------------------------------
def test_a_double_enter_never_marks_a_drop_and_the_operator_counts(joint_map: Path) -> None:
    with EmulatedBus(IDS) as bus:
        hand, out, keyboard = _hand(bus.port, joint_map, tracker="operator")
        # "\n" x 4 were typed before the trial: the placement's Enter and three strays
        out.on_line = lambda text: keyboard.type("2\n") if "revolutions completed" in text else None
        [result] = run_trials(hand, _zeros, GAIT, trials=1, trial_seconds=1.0)
    assert not result.dropped and result.steps == 10  # ran its whole second
    assert result.revolutions == 2 and math.isnan(result.rotation)


def test_the_operator_marks_the_drop_during_the_trial() -> None:
    keyboard = Keyboard()
    shown = Shown()
    monitor = OperatorMonitor(keyboard.stdin, shown)
    reading = HandReading(0.0, np.zeros(15), np.zeros(15), np.zeros(5, dtype=bool))
    keyboard.type("\n")  # before the trial: discarded
    monitor.begin(0)
    assert monitor.update(reading) is False
    keyboard.type("\n")
    assert monitor.update(reading) is True
    keyboard.type("three\n\n3\n")
    result = monitor.finish(0, steps=12, seconds=1.1)
    assert result.revolutions == 3 and result.dropped and math.isnan(result.rotation)
    assert result.speed == pytest.approx(6 * math.pi / 1.1)
    assert "'three' is not a whole number" in shown


def test_an_object_tracker_counts_revolutions_and_sees_the_drop(joint_map: Path) -> None:
    with EmulatedBus(IDS) as bus:
        hand, _, _ = _hand(bus.port, joint_map, tracker="tests.test_dynamixel:ScriptedObject")
        [result] = run_trials(hand, _zeros, GAIT, trials=1, trial_seconds=5.0)
    # 15 ticks held at 0.5 rad each: 7.5 rad, one whole revolution; dropped at tick 16
    assert result.dropped and result.steps == 16 and result.rotation == pytest.approx(7.5)
    assert result.revolutions == 1 and result.seconds == pytest.approx(1.5)


# -- set-up commands -----------------------------------------------------------------------
def test_scan_and_setup_take_a_factory_servo_to_its_joint_id(
    capsys: pytest.CaptureFixture[str],
) -> None:
    with EmulatedBus([1], baudrate=57_600) as bus:
        assert hardware_main(["scan", "--port", bus.port]) == 0
        out = capsys.readouterr().out
        assert "  1     57600  XM430-W350" in out
        code = hardware_main(
            ["setup", "--port", bus.port, "--id", "1", "--new-id", "7",
             "--new-baudrate", "1000000", "--return-delay-us", "0"]
        )  # fmt: skip
        assert code == 0
        assert "now ID 7 at 1000000 baud, return delay 0 us (confirmed" in capsys.readouterr().out
        assert hardware_main(["scan", "--port", bus.port, "--json"]) == 0
        [row] = json.loads(capsys.readouterr().out)
        assert (row["id"], row["baudrate"], row["return_delay_time"]) == (7, 1_000_000, 0)
    with EmulatedBus([1, 2], baudrate=57_600) as bus:
        assert hardware_main(["setup", "--port", bus.port, "--id", "1", "--new-id", "2"]) == 2
        assert "ID 2 is already taken" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["scan", "--port", "/dev/null", "--baudrates", "12345"], "12345 is not an XM430 baud"),
        (["setup", "--port", "/dev/null", "--new-id", "300"], "--new-id must be within 0..252"),
        (["calibrate", "--port", "/dev/null", "--out", "x.toml", "--ids", "1-3"],
         "--ids must name 15 servos"),
        (["reboot", "--port", "/dev/null", "--ids", "a"], "IDs must look like 1-15"),
        (["frobnicate"], "invalid choice: 'frobnicate'"),
    ],
)  # fmt: skip
def test_set_up_usage_errors_are_one_line(argv, message, capsys) -> None:
    from rxr_bench.cli import main

    assert main(["hardware", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err


def test_calibrate_records_zeros_and_directions_into_a_joint_map(tmp_path: Path) -> None:
    zero = {i: 0.1 * ((i % 5) - 2) for i in IDS}  # how each horn happens to sit at joint 0
    signs = {i: -1 if i % 3 == 0 else 1 for i in IDS}  # servos mounted either way round
    out_path = tmp_path / "my_hand.toml"
    with EmulatedBus(IDS, initial=zero) as bus:
        keyboard = Keyboard()
        shown = Shown()
        names = {s.joint: s.servo_id for s in parse_joint_map(
            tomllib.loads(example_joint_map())).servos}  # fmt: skip

        def operator(text: str) -> None:
            if "zero pose" in text:
                keyboard.type("\n")
            elif "calibration: turn " in text:
                joint = text.split("calibration: turn ")[1].split()[0]
                servo_id = names[joint]
                bus.place(servo_id, zero[servo_id] + 0.2 * signs[servo_id])
                keyboard.type("\n")

        shown.on_line = operator
        code = hardware_main(
            ["calibrate", "--port", bus.port, "--out", str(out_path)], stdin=keyboard.stdin,
            stdout=shown,
        )  # fmt: skip
    assert code == 0, shown.getvalue()
    made = load_joint_map(out_path)
    for servo in made.servos:
        assert servo.offset == pytest.approx(zero[servo.servo_id], abs=2 / STEPS_PER_RAD)
        assert servo.direction == signs[servo.servo_id]
    assert made.servos[0].steps(0.0) == pytest.approx(CENTRE + zero[1] * STEPS_PER_RAD, abs=1)


def test_scan_shows_a_hardware_error_and_reboot_clears_it(
    capsys: pytest.CaptureFixture[str],
) -> None:
    with EmulatedBus([1, 2]) as bus:
        bus.inject("overheat", 2)
        time.sleep(0.05)
        assert bus.value(2, "hardware_error_status") == 0x04
        assert hardware_main(["scan", "--port", bus.port, "--baudrates", "1000000"]) == 0
        assert "overheating" in capsys.readouterr().out
        # still hot: the reboot clears the error, which comes straight back
        assert hardware_main(["reboot", "--port", bus.port, "--ids", "2"]) == 1
        assert "servo 2 still reports overheating after a reboot" in capsys.readouterr().err
        bus.inject("undervoltage", 1)
        time.sleep(0.05)
        assert bus.value(1, "hardware_error_status") == 0x01


# -- the whole path, from the command line -------------------------------------------------
def test_evaluate_on_the_real_hand_target_through_the_cli(
    smoke_run: Path, joint_map: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    import shutil

    from rxr_bench.cli import main

    smoke_run = Path(shutil.copytree(smoke_run, tmp_path / "run"))  # the session's run stays

    keyboard = Keyboard()
    keyboard.type("\n")  # place the object
    monkeypatch.setattr("sys.stdin", keyboard.stdin)
    with EmulatedBus(IDS) as bus:
        code = main(
            ["evaluate", str(smoke_run), "--target", "dynamixel",
             "--target-option", f"port={bus.port}", "--target-option", f"joint_map={joint_map}",
             "--target-option", "homing_speed=6", "--target-option", "reply_wait_ms=200",
             "--target-option", "tracker=tests.test_dynamixel:ScriptedObject",
             "--trials", "1", "--trial-seconds", "1"]
        )  # fmt: skip
        assert _torque_off(bus)
    assert code == 0
    out = capsys.readouterr().out
    assert "place the cube between the open fingers" in out and "torque off" in out
    assert "revolutions on dynamixel: fi / gait / cube" in out and "bus ms (mean/max)" in out
    stored = json.loads((smoke_run / "targets" / "dynamixel-revolutions.json").read_text())
    assert stored["complete"] and stored["target"]["servo_ids"] == IDS
    [trial] = stored["trials"]
    assert trial["late_periods"] == 0 and trial["bus_ms_mean"] > 0 and trial["stopped"] == ""


def test_the_shipped_joint_map_template_is_the_generated_one_and_valid() -> None:
    shipped = Path(__file__).resolve().parent.parent / "docs" / "hardware"
    path = shipped / "joint_map.example.toml"
    assert path.read_text() == example_joint_map()
    assert load_joint_map(path).ids == IDS


def _rename_joint(text: str) -> str:
    return text.replace("[joints.f3_flex2]", "[joints.f3_flex9]")


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda t: t.replace("id = 5\n", "id = 4\n"), "servo id 4 is used twice"),
        (_rename_joint, "unknown joint 'f3_flex9'"),
        (lambda t: t.split("[joints.f4_flex2]")[0], "joint 'f4_flex2' is missing"),
        (lambda t: t.replace("direction = 1", "direction = 2", 1), "direction must be 1 or -1"),
        (lambda t: t.replace("min = -0.", "min = -3.", 1), "within the hand model's"),
        (lambda t: t.replace('"XM430-W350"', '"XL320"', 1), "model 'XL320' unknown"),
    ],
)
def test_a_bad_joint_map_is_refused_before_anything_moves(
    edit, message: str, joint_map: Path
) -> None:
    joint_map.write_text(edit(joint_map.read_text()))
    with EmulatedBus(IDS) as bus:
        with pytest.raises(UsageError, match=message):
            _hand(bus.port, joint_map)
        assert bus.log == []  # not one byte reached the bus


def test_the_bus_watchdog_stops_a_servo_whose_host_goes_silent(joint_map: Path) -> None:
    with EmulatedBus(IDS) as bus:
        hand, _, _ = _hand(bus.port, joint_map, tracker="tests.test_dynamixel:ScriptedObject")

        def hang() -> None:
            time.sleep(0.5)  # the host hangs for longer than the 0.3-s watchdog
            watchdog = bus.value(1, "bus_watchdog")
            assert watchdog == -1 and all(bus.torque().values())  # stopped, holding

        policy = _acting(3, hang)
        with pytest.raises(SafetyStop, match=r"stalled 0\.[5-9]\d s, past the bus watchdog"):
            run_trials(hand, policy, GAIT, trials=1, trial_seconds=5.0)
        assert _torque_off(bus)

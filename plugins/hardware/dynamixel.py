"""``dynamixel``: the real hand, 15 Dynamixel XM430 servos over protocol 2.0.

Talks to the servos through ``dynamixel-sdk`` (``pip install 'rxr-bench[hardware]'``): one
``GroupSyncWrite`` of the goal positions (address 116, 4 bytes) and one ``GroupSyncRead`` of
the present positions (address 132, 4 bytes) for all 15 joints per control step, torque
enable at address 64.

Safety layer, in this order on every step: setpoints are clamped to the hand's joint ranges,
then to ``velocity_limit`` (rad/s) times the control period from the previous setpoint. The
torque goes off (one sync write of torque enable = 0, which needs no reply, so it works with a
failing bus) when the target stops for any reason: the end of the protocol, an exception, a
Ctrl-C or SIGTERM, and a lost or corrupt reply, which stops the run with a message naming the
servo. The joint map (:mod:`.joint_map`) is validated before the port is opened, and every
servo must answer a ping with an XM430 model number before any torque is enabled.

Touch comes from a :class:`~rxr_bench.hardware.TouchSource` (``touch`` option: ``none``, or a
``module:attribute`` factory of your sensors), thresholded at 1 N. Revolutions and drops come
from the operator (``tracker=operator``: press Enter when the object drops, then type the
whole revolutions completed) or from a tracker plugin (``tracker=module:attribute``, a
factory returning a :class:`~rxr_bench.hardware.TrialMonitor`).
"""

from __future__ import annotations

import importlib
import math
import select
import signal
import sys
import threading
import time
from collections.abc import Callable
from typing import IO, Any

import numpy as np

from rxr_bench.errors import HardwareError, UsageError
from rxr_bench.grasp import design_grasp
from rxr_bench.hardware import (
    TOUCH_THRESHOLD,
    HandReading,
    HardwareTarget,
    TargetContext,
    TouchSource,
    TrialMonitor,
    TrialResult,
)
from rxr_bench.plugins import get_registry
from rxr_bench_plugins.hardware.joint_map import JointMap, load_joint_map

ADDR_TORQUE_ENABLE = 64
ADDR_GOAL_POSITION = 116
ADDR_PRESENT_POSITION = 132
POSITION_BYTES = 4
XM430_MODELS = {1020: "XM430-W350", 1030: "XM430-W210"}
STEPS_PER_RAD = 4096 / (2 * math.pi)
CENTRE = 2048


def _sdk():
    try:
        return importlib.import_module("dynamixel_sdk")
    except ImportError:
        raise UsageError(
            "the dynamixel target needs dynamixel-sdk: pip install 'rxr-bench[hardware]'"
        ) from None


def _load_factory(reference: str, what: str) -> Callable[..., Any]:
    module_name, sep, attribute = reference.partition(":")
    if not sep:
        raise UsageError(f"{what} {reference!r} must be 'module:attribute'")
    try:
        return getattr(importlib.import_module(module_name), attribute)
    except (ImportError, AttributeError) as exc:
        raise UsageError(f"{what} {reference!r} cannot be loaded: {exc}") from None


class NoTouch(TouchSource):
    """No touch sensors: every fingertip reads 0 N (the policy sees no contact)."""

    def read(self) -> np.ndarray:
        return np.zeros(5)


class OperatorMonitor(TrialMonitor):
    """The operator watches: Enter during a trial marks the drop; after the trial they type
    the whole revolutions completed (the paper counted them by eye)."""

    def __init__(self, stdin: IO[str] | None = None, stdout: IO[str] | None = None) -> None:
        self.stdin = stdin or sys.stdin
        self.stdout = stdout or sys.stdout
        self.fell = False

    def say(self, text: str) -> None:
        print(text, file=self.stdout, flush=True)

    def begin(self, trial: int) -> None:
        self.fell = False
        self.say(f"trial {trial + 1}: running; press Enter when the object drops")

    def update(self, reading: HandReading) -> bool:
        ready, _, _ = select.select([self.stdin], [], [], 0)
        if ready:
            self.stdin.readline()
            self.fell = True
        return self.fell

    def finish(self, trial: int, steps: int, seconds: float) -> TrialResult:
        for _ in range(3):
            self.say(f"trial {trial + 1}: whole revolutions completed before the drop?")
            text = self.stdin.readline().strip()
            if text.isdigit():
                return TrialResult(int(text), math.nan, seconds, self.fell, steps)
            self.say(f"  {text!r} is not a whole number of revolutions (0, 1, 2, ...)")
        raise UsageError(f"trial {trial + 1}: no valid revolution count from the operator")


class DynamixelHand(HardwareTarget):
    """The real hand behind the hardware-target lifecycle."""

    name = "dynamixel"
    realtime = True

    def __init__(
        self,
        context: TargetContext,
        port: str = "",
        baudrate: int = 1_000_000,
        joint_map: str = "joint_map.toml",
        velocity_limit: float = 0.6,
        homing_speed: float = 0.3,
        touch: str = "none",
        tracker: str = "operator",
        stdin: IO[str] | None = None,
        stdout: IO[str] | None = None,
    ) -> None:
        super().__init__(context.hand)
        if not port:
            raise UsageError("the dynamixel target needs --target-option port=/dev/ttyUSB0")
        if not velocity_limit > 0 or not homing_speed > 0:
            raise UsageError("velocity_limit and homing_speed must be positive (rad/s)")
        self.context = context
        self.map: JointMap = load_joint_map(joint_map, self.hand)  # before anything moves
        self.port_name, self.baudrate = port, baudrate
        self.velocity_limit, self.homing_speed = velocity_limit, homing_speed
        self.stdin, self.stdout = stdin or sys.stdin, stdout or sys.stdout
        self.touch: TouchSource = NoTouch() if touch == "none" else self._touch(touch)
        self.tracker = tracker
        self.grasp = design_grasp(
            get_registry().get("object", context.object).load_factory()(), self.hand
        )
        self.port = None
        self.setpoint = np.zeros(self.hand.n_joints)
        self.time = 0.0
        self._previous_sigterm: Any = None

    @staticmethod
    def _touch(reference: str) -> TouchSource:
        source = _load_factory(reference, "touch source")()
        if not isinstance(source, TouchSource):
            raise UsageError(f"touch source {reference!r} is not a TouchSource")
        return source

    def describe(self) -> dict[str, object]:
        return {
            "name": self.name,
            "port": self.port_name,
            "baudrate": self.baudrate,
            "servo_ids": self.map.ids,
            "velocity_limit": self.velocity_limit,
            "touch": type(self.touch).__name__,
            "tracker": self.tracker,
            "object": self.context.object,
        }

    def monitor(self) -> TrialMonitor:
        if self.tracker == "operator":
            return OperatorMonitor(self.stdin, self.stdout)
        monitor = _load_factory(self.tracker, "tracker")()
        if not isinstance(monitor, TrialMonitor):
            raise UsageError(f"tracker {self.tracker!r} is not a TrialMonitor")
        return monitor

    # -- lifecycle -------------------------------------------------------------------------
    def connect(self) -> None:
        sdk = _sdk()
        self.sdk = sdk
        port = sdk.PortHandler(self.port_name)
        try:
            opened = port.openPort() and port.setBaudRate(self.baudrate)
        except Exception as exc:  # pyserial raises its own SerialException
            raise HardwareError(f"dynamixel: cannot open {self.port_name}: {exc}") from None
        if not opened:
            raise HardwareError(f"dynamixel: cannot open {self.port_name} at {self.baudrate} baud")
        self.port = port
        self.packets = sdk.PacketHandler(2.0)
        for servo in self.map.servos:
            model, result, _ = self.packets.ping(port, servo.servo_id)
            if result != sdk.COMM_SUCCESS:
                raise HardwareError(
                    f"dynamixel: servo {servo.servo_id} ({servo.joint}) does not answer a "
                    f"ping: {self.packets.getTxRxResult(result)}"
                )
            if model not in XM430_MODELS:
                raise HardwareError(
                    f"dynamixel: servo {servo.servo_id} ({servo.joint}) is model {model}, "
                    f"not an XM430 ({', '.join(map(str, XM430_MODELS))})"
                )
        self.writer = sdk.GroupSyncWrite(port, self.packets, ADDR_GOAL_POSITION, POSITION_BYTES)
        self.reader = sdk.GroupSyncRead(port, self.packets, ADDR_PRESENT_POSITION, POSITION_BYTES)
        for servo_id in self.map.ids:
            self.reader.addParam(servo_id)
        if threading.current_thread() is threading.main_thread():
            self._previous_sigterm = signal.signal(signal.SIGTERM, _sigterm_as_interrupt)
        q = self._read_positions()
        self.setpoint = self.hand.clip_to_ranges(q)
        self._write_positions(self.setpoint)  # hold where the joints are, then torque on
        self._set_torque(True)

    def home(self, trial: int) -> HandReading:
        self._move_to(self.grasp.q_open)
        self._say(
            f"trial {trial + 1}: place the {self.context.object} between the open fingers, "
            "then press Enter"
        )
        self.stdin.readline()
        self._move_to(self.grasp.q_close)
        self.time = 0.0
        return self._reading(self._read_positions())

    def advance(self, setpoint: np.ndarray) -> HandReading:
        step = self.velocity_limit * self.hand.control_dt
        wanted = self.hand.clip_to_ranges(np.asarray(setpoint, dtype=float))
        self.setpoint = np.clip(wanted, self.setpoint - step, self.setpoint + step)
        self._write_positions(self.setpoint)
        self.time += self.hand.control_dt
        return self._reading(self._read_positions())

    def stop(self) -> None:
        if self.port is None:
            return
        try:
            self._set_torque(False)
            self._say("dynamixel: torque off")
        finally:
            self.port.closePort()
            self.port = None
            if self._previous_sigterm is not None:
                signal.signal(signal.SIGTERM, self._previous_sigterm)
                self._previous_sigterm = None

    # -- the bus ---------------------------------------------------------------------------
    def _say(self, text: str) -> None:
        print(text, file=self.stdout, flush=True)

    def _move_to(self, goal: np.ndarray) -> None:
        """Ramp every joint to ``goal`` at the homing speed, one sync write per period."""
        goal = self.hand.clip_to_ranges(np.asarray(goal, dtype=float))
        step = self.homing_speed * self.hand.control_dt
        periods = max(1, math.ceil(np.abs(goal - self.setpoint).max() / step))
        start = self.setpoint.copy()
        for k in range(1, periods + 1):
            self.setpoint = start + (goal - start) * k / periods
            self._write_positions(self.setpoint)
            time.sleep(self.hand.control_dt)
            self._read_positions()  # every period, so a failing bus stops the homing too

    def _write_positions(self, q: np.ndarray) -> None:
        self.writer.clearParam()
        for servo, angle in zip(self.map.servos, self.map.servo_angles(list(q)), strict=True):
            raw = round(CENTRE + angle * STEPS_PER_RAD)
            self.writer.addParam(servo.servo_id, list(raw.to_bytes(4, "little", signed=True)))
        result = self.writer.txPacket()
        if result != self.sdk.COMM_SUCCESS:
            raise HardwareError(
                f"dynamixel: sync write failed: {self.packets.getTxRxResult(result)}; "
                "torque off, stopped"
            )

    def _read_positions(self) -> np.ndarray:
        result = self.reader.txRxPacket()
        if result != self.sdk.COMM_SUCCESS:
            culprit = next(
                (
                    s
                    for s in self.map.servos
                    if len(self.reader.data_dict.get(s.servo_id) or []) < POSITION_BYTES
                ),
                self.map.servos[0],
            )
            kind = "corrupt reply" if result == self.sdk.COMM_RX_CORRUPT else "lost reply"
            raise HardwareError(
                f"dynamixel: {kind} from servo {culprit.servo_id} ({culprit.joint}): "
                f"{self.packets.getTxRxResult(result)}; torque off, stopped"
            )
        angles = []
        for servo_id in self.map.ids:
            raw = self.reader.getData(servo_id, ADDR_PRESENT_POSITION, POSITION_BYTES)
            raw = raw - (1 << 32) if raw & (1 << 31) else raw
            angles.append((raw - CENTRE) / STEPS_PER_RAD)
        return np.asarray(self.map.joint_angles(angles))

    def _set_torque(self, on: bool) -> None:
        writer = self.sdk.GroupSyncWrite(self.port, self.packets, ADDR_TORQUE_ENABLE, 1)
        for servo_id in self.map.ids:
            writer.addParam(servo_id, [int(on)])
        result = writer.txPacket()
        if result != self.sdk.COMM_SUCCESS:
            raise HardwareError(
                f"dynamixel: torque {'on' if on else 'off'} failed: "
                f"{self.packets.getTxRxResult(result)}"
            )

    def _reading(self, q: np.ndarray) -> HandReading:
        forces = np.asarray(self.touch.read(), dtype=float).reshape(-1)
        if forces.shape != (self.hand.n_fingers,):
            raise HardwareError(
                f"touch source gave {forces.shape[0]} forces; the hand has "
                f"{self.hand.n_fingers} fingertips"
            )
        return HandReading(self.time, q, self.setpoint.copy(), forces > TOUCH_THRESHOLD)


def _sigterm_as_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def dynamixel(context: TargetContext, **options: Any) -> DynamixelHand:
    return DynamixelHand(context, **options)

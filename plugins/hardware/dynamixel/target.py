"""``dynamixel``: the real hand, 15 Dynamixel XM430-W350 servos over protocol 2.0.

Talks to the servos through ``dynamixel-sdk`` (``pip install 'rxr-bench[hardware]'``), in
this order:

1. **Connect.** The joint map (:mod:`.joint_map`) is validated before the port is opened.
   Every servo must answer a ping with its map's model number and no hardware error. The
   torque goes off (confirmed), then every servo is configured and read back
   (:mod:`.settings`): current-based position mode with the current limit of the trained
   torque limit, profile velocity and acceleration of the velocity limit, the position
   gains, position limits from the joint's range, the bus watchdog. A value that does not
   read back refuses to start, naming the servo and the field. The goals are set to where
   the joints are (clipped into range), the torque goes on, and every move until the trial
   starts is a ramp at ``homing_speed`` that the servos' own profile velocity also bounds,
   so a joint found outside its range returns slowly.
2. **Every period** (:class:`~rxr_bench.loop_clock.PeriodClock`, 10 Hz): the goals are
   checked (finite, within the joint's range and 0..4095, else the trial stops) and sent in
   one sync write; the loop sleeps to the next period boundary and then reads every servo's
   position, current, input voltage and temperature in one sync read, so an observation is
   one period after its goals, as the sim-to-real stand-in models. A reply's Alert bit (a
   hardware error), a temperature at ``max_temperature``, an input voltage outside
   ``min_voltage..max_voltage`` or a current beyond the limit stops the trial: goals set to
   the present positions, torque off, one line naming the servo and the reason, and the
   trial recorded as stopped. Late periods are counted, logged and skipped, never replayed;
   a gap longer than the bus watchdog stops the trial too (the servos will have stopped).
   Bus time per period is measured and stored with each trial.
3. **Stop.** Optionally the hand opens (``open_on_stop``), then the goals are held and the
   torque goes off, confirmed by reading it back from every servo with retries; a second
   Ctrl-C or a SIGTERM while stopping is noted and ignored until it is done. A servo that
   never confirms is named with the advice to cut the power.

Touch comes from a :class:`~rxr_bench.hardware.TouchSource` (``touch`` option: ``none``, or a
``module:attribute`` factory of your sensors), thresholded at 1 N. Revolutions and drops come
from the operator (``tracker=operator``: Enter when the object drops, then the whole
revolutions completed) or from a tracker plugin (``tracker=module:attribute``: a factory of an
:class:`~rxr_bench.hardware.ObjectTracker` such as a camera or an encoder on the object, or of
a whole :class:`~rxr_bench.hardware.TrialMonitor`).
"""

from __future__ import annotations

import importlib
import math
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import IO, Any

import numpy as np

from rxr_bench.envs.transfer import SimToRealLimits
from rxr_bench.errors import HardwareError, UsageError
from rxr_bench.grasp import design_grasp
from rxr_bench.hardware import (
    TOUCH_THRESHOLD,
    HandReading,
    HardwareTarget,
    ObjectTracker,
    SafetyStop,
    TargetContext,
    TouchSource,
    TrackerMonitor,
    TrialMonitor,
)
from rxr_bench.interrupts import raise_interrupt
from rxr_bench.loop_clock import PeriodClock
from rxr_bench.plugins import get_registry
from rxr_bench_plugins.hardware.dynamixel.bus import Bus, BusError
from rxr_bench_plugins.hardware.dynamixel.control_table import (
    ALERT,
    CENTRE,
    CURRENT_UNIT,
    FIELDS,
    MAX_STEP,
    MODEL_NUMBERS,
    MODELS,
    STATE_LENGTH,
    STATE_START,
    STEPS_PER_RAD,
    VOLTAGE_UNIT,
    describe_hardware_error,
)
from rxr_bench_plugins.hardware.dynamixel.joint_map import JointMap, load_joint_map
from rxr_bench_plugins.hardware.dynamixel.operator import OperatorMonitor, keys
from rxr_bench_plugins.hardware.dynamixel.settings import DriveLimits, servo_settings

TORQUE_OFF_TRIES = 3
CURRENT_MARGIN = 1.5
"""A present current beyond this times the configured limit is a fault (a servo in current-
based position mode never exceeds its goal current)."""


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


@contextmanager
def signals_deferred(say: Callable[[str], None]) -> Iterator[None]:
    """Within the block, Ctrl-C and SIGTERM are noted, not raised (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def note(signum: int, frame: object) -> None:
        say(f"dynamixel: {signal.Signals(signum).name} while stopping: ignored until torque off")

    previous = {s: signal.signal(s, note) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


class DynamixelHand(HardwareTarget):
    """The real hand behind the hardware-target lifecycle."""

    name = "dynamixel"

    def __init__(
        self,
        context: TargetContext,
        port: str = "",
        baudrate: int = 1_000_000,
        joint_map: str = "joint_map.toml",
        velocity_limit: float = SimToRealLimits.velocity_limit,
        torque_limit: float = SimToRealLimits.torque_limit,
        acceleration: float = 6.0,
        homing_speed: float = 0.3,
        position_p_gain: int = 800,
        position_i_gain: int = 0,
        position_d_gain: int = 0,
        watchdog: float = 0.3,
        max_temperature: float = 70.0,
        min_voltage: float = 10.0,
        max_voltage: float = 14.8,
        open_on_stop: bool = False,
        touch: str = "none",
        tracker: str = "operator",
        reply_wait_ms: float = 0.0,
        stdin: IO[str] | None = None,
        stdout: IO[str] | None = None,
    ) -> None:
        super().__init__(context.hand)
        if not 0 <= reply_wait_ms <= 1000:
            raise UsageError(f"reply_wait_ms must be within 0..1000 ms, got {reply_wait_ms}")
        self.reply_wait_ms = float(reply_wait_ms)
        if not port:
            raise UsageError("the dynamixel target needs --target-option port=/dev/ttyUSB0")
        self.limits = DriveLimits(
            velocity_limit=velocity_limit,
            torque_limit=torque_limit,
            acceleration=acceleration,
            homing_speed=homing_speed,
            position_p_gain=position_p_gain,
            position_i_gain=position_i_gain,
            position_d_gain=position_d_gain,
            watchdog=watchdog,
        )
        if not 0 < max_temperature <= 80 or not 0 < min_voltage < max_voltage:
            raise UsageError(
                "max_temperature must be within 0..80 °C (the XM430's own limit) and "
                "min_voltage below max_voltage"
            )
        self.max_temperature = max_temperature
        self.min_voltage, self.max_voltage = min_voltage, max_voltage
        self.open_on_stop = open_on_stop
        self.context = context
        self.map: JointMap = load_joint_map(joint_map, self.hand)  # before anything moves
        self.low = np.array([s.low for s in self.map.servos])
        self.high = np.array([s.high for s in self.map.servos])
        self.port_name, self.baudrate = port, baudrate
        self.stdin, self.stdout = stdin or sys.stdin, stdout or sys.stdout
        self.touch: TouchSource = NoTouch() if touch == "none" else self._touch(touch)
        self.tracker = tracker
        self.grasp = design_grasp(
            get_registry().get("object", context.object).load_factory()(), self.hand
        )
        self.bus: Bus | None = None
        self.torque_on = False
        self.setpoint = np.zeros(self.hand.n_joints)
        self.time = 0.0
        self.clock = PeriodClock(self.hand.control_dt, on_late=self._late)
        self.bus_times: list[float] = []
        self.unconfirmed: list[int] = []
        """Servos that did not confirm torque off at the last stop."""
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
            "models": sorted({s.model for s in self.map.servos}),
            "velocity_limit": self.limits.velocity_limit,
            "torque_limit": self.limits.torque_limit,
            "watchdog": self.limits.watchdog,
            "reply_wait_ms": self.reply_wait_ms,
            "touch": type(self.touch).__name__,
            "tracker": self.tracker,
            "object": self.context.object,
        }

    def monitor(self) -> TrialMonitor:
        if self.tracker == "operator":
            return OperatorMonitor(self.stdin, self.stdout)
        made = _load_factory(self.tracker, "tracker")()
        if isinstance(made, ObjectTracker):
            return TrackerMonitor(made)
        if not isinstance(made, TrialMonitor):
            raise UsageError(
                f"tracker {self.tracker!r} is neither an ObjectTracker nor a TrialMonitor"
            )
        return made

    # -- lifecycle -------------------------------------------------------------------------
    def connect(self) -> None:
        self.bus = bus = Bus(self.port_name, self.baudrate, self.map.names, self.reply_wait_ms)
        bus.open()
        for servo in self.map.servos:
            model, error = bus.ping(servo.servo_id)
            expected = MODELS[servo.model]
            if model != expected.number:
                found = MODEL_NUMBERS.get(model)
                raise HardwareError(
                    f"dynamixel: {bus.label(servo.servo_id)} is model {model}"
                    f"{f' ({found.name})' if found else ''}, the joint map says "
                    f"{expected.name} ({expected.number}); fix the map's model or the servo"
                )
            if error & ALERT:
                bits, _ = bus.read(servo.servo_id, FIELDS["hardware_error_status"])
                raise HardwareError(
                    f"dynamixel: {bus.label(servo.servo_id)} reports a hardware error "
                    f"({describe_hardware_error(bits)}); find the cause, then power-cycle it "
                    "(or 'rxr-bench hardware reboot') before a trial"
                )
        if threading.current_thread() is threading.main_thread():
            self._previous_sigterm = signal.signal(signal.SIGTERM, raise_interrupt)
        if not self._torque_off():
            raise HardwareError(
                f"dynamixel: {self._labels(self.unconfirmed)} did not confirm torque off, so "
                "cannot be configured"
            )
        settings = {
            s.servo_id: servo_settings(s, self.limits, homing=True) for s in self.map.servos
        }
        for servo_id, fields in settings.items():
            bus.write(servo_id, FIELDS["bus_watchdog"], 0)  # clears a watchdog error
            for field, value in fields:
                bus.write(servo_id, FIELDS[field], value)
        for servo_id, fields in settings.items():
            for field, value in fields:
                read, _ = bus.read(servo_id, FIELDS[field])
                if read != value:
                    raise HardwareError(
                        f"dynamixel: {bus.label(servo_id)} {field} reads {read} after "
                        f"writing {value}; refusing to start"
                    )
        q = self._read_state(check=False)
        self.setpoint = np.clip(q, self.low, self.high)
        self._send(self.setpoint)  # hold where the joints are (clipped into range) ...
        bus.sync_write(FIELDS["torque_enable"], {i: 1 for i in self.map.ids})
        self.torque_on = True  # ... then torque on: an out-of-range joint returns at homing speed
        state = bus.read_all(FIELDS["torque_enable"], self.map.ids)
        off = [i for i, (value, _) in state.items() if value != 1]
        if off:
            raise HardwareError(f"dynamixel: {self._labels(off)} did not take torque on")

    def home(self, trial: int) -> HandReading:
        self._rearm_watchdog()  # the operator's count may have left the bus idle
        self._set_profile_velocity(self.limits.homing_speed)
        self._move_to(self.grasp.q_open)
        self._say(
            f"trial {trial + 1}: place the {self.context.object} between the open fingers, "
            "then press Enter"
        )
        self._hold_until_enter()
        self._move_to(self.grasp.q_close)
        self._set_profile_velocity(self.limits.velocity_limit)
        keys(self.stdin).discard()  # a second Enter pressed while closing is not a drop
        self.time = 0.0
        self.bus_times = []
        self.clock.start()
        self._assert_bus().take_busy()
        return self._reading(self._read_state())

    def advance(self, setpoint: np.ndarray) -> HandReading:
        step = self.limits.velocity_limit * self.hand.control_dt
        wanted = np.clip(np.asarray(setpoint, dtype=float), self.low, self.high)
        self.setpoint = np.clip(wanted, self.setpoint - step, self.setpoint + step)
        self._send(self.setpoint)
        self.clock.wait()  # observations one period after their goals
        if self.clock.gap > self.limits.watchdog:
            self._safety_stop(
                f"the loop stalled {self.clock.gap:.2f} s, past the bus watchdog "
                f"({self.limits.watchdog:g} s): the servos have stopped"
            )
        self.time += self.hand.control_dt
        q = self._read_state()
        self.bus_times.append(self._assert_bus().take_busy())
        return self._reading(q)

    def trial_timing(self) -> dict[str, float]:
        times = np.array(self.bus_times) * 1e3
        return {
            "late_periods": int(self.clock.late),
            "bus_ms_mean": float(times.mean()) if len(times) else math.nan,
            "bus_ms_max": float(times.max()) if len(times) else math.nan,
        }

    def stop(self) -> None:
        if self.bus is None or not self.bus.is_open:
            return
        with signals_deferred(self._say):
            try:
                if self.open_on_stop and self.torque_on:
                    try:
                        self._set_profile_velocity(self.limits.homing_speed)
                        self._move_to(self.grasp.q_open, check=False)
                    except HardwareError as exc:
                        self._say(f"dynamixel: could not open the hand before stopping: {exc}")
                self._hold_goals()
                if self._torque_off():
                    self._say("dynamixel: torque off (confirmed by every servo)")
                else:
                    message = (
                        f"dynamixel: WARNING: {self._labels(self.unconfirmed)} did not confirm "
                        f"torque off after {TORQUE_OFF_TRIES} tries: cut the hand's power"
                    )
                    self._say(message)
                    print(message, file=sys.stderr, flush=True)
            finally:
                self.bus.close()
                if self._previous_sigterm is not None:
                    signal.signal(signal.SIGTERM, self._previous_sigterm)
                    self._previous_sigterm = None

    # -- safety ----------------------------------------------------------------------------
    def _assert_bus(self) -> Bus:
        if self.bus is None or not self.bus.is_open:
            raise HardwareError("dynamixel: the bus is not open (connect first)")
        return self.bus

    def _labels(self, ids: list[int]) -> str:
        return ", ".join(self._assert_bus().label(i) for i in ids)

    def _late(self, index: int, skipped: int, seconds: float) -> None:
        self._say(
            f"dynamixel: period {index} ran {seconds * 1e3:.0f} ms late; {skipped} period"
            f"{'s' if skipped > 1 else ''} skipped"
        )

    def _safety_stop(self, reason: str) -> None:
        """Goals to hold, torque off, then raise: the trial is recorded as stopped."""
        self._hold_goals()
        confirmed = self._torque_off()
        tail = "torque off" if confirmed else "TORQUE OFF NOT CONFIRMED: cut the hand's power"
        raise SafetyStop(f"dynamixel: {reason}; goals held, {tail}, trial stopped")

    def _hold_goals(self) -> None:
        """Best effort: each goal to its joint's present position, within range."""
        if not self.torque_on:
            return
        try:
            q = self._read_state(check=False)
            self._send(np.clip(q, self.low, self.high), check=False)
        except HardwareError:
            pass

    def _torque_off(self) -> bool:
        """Torque off on every servo, confirmed by reading it back; retried."""
        bus = self._assert_bus()
        pending = list(self.map.ids)
        for attempt in range(TORQUE_OFF_TRIES):
            try:
                bus.sync_write(FIELDS["torque_enable"], {i: 0 for i in pending})
            except BusError:
                pass
            still = []
            for servo_id in pending:
                try:
                    value, _ = bus.read(servo_id, FIELDS["torque_enable"])
                except BusError:
                    value = None
                if value != 0:
                    still.append(servo_id)
            pending = still
            if not pending:
                break
            time.sleep(0.02 * (attempt + 1))
        self.unconfirmed = pending
        self.torque_on = bool(pending)
        return not pending

    def _goal_steps(self, q: np.ndarray) -> dict[int, int]:
        """Goal positions, every one checked against its joint's range and 0..4095."""
        goals = {}
        for servo, angle in zip(self.map.servos, q, strict=True):
            label = self._assert_bus().label(servo.servo_id)
            if not math.isfinite(angle):
                self._safety_stop(f"the goal for {label} is not finite ({angle})")
            if not servo.low - 1e-9 <= angle <= servo.high + 1e-9:
                self._safety_stop(
                    f"the goal for {label} is {angle:.3f} rad, outside its range "
                    f"{servo.low:.3f}..{servo.high:.3f}"
                )
            steps = servo.steps(angle)  # within the servo's position limits
            if not 0 <= steps <= MAX_STEP:
                self._safety_stop(f"the goal for {label} is {steps} steps, outside 0..{MAX_STEP}")
            goals[servo.servo_id] = steps
        return goals

    def _send(self, q: np.ndarray, check: bool = True) -> None:
        if check:
            goals = self._goal_steps(q)
        else:  # holding after a fault: clamp, never refuse
            goals = {
                s.servo_id: s.steps(a)
                for s, a in zip(self.map.servos, np.nan_to_num(q), strict=True)
            }
        self._assert_bus().sync_write(FIELDS["goal_position"], goals)

    def _read_state(self, check: bool = True) -> np.ndarray:
        """Joint positions from one sync read of every servo's state; with ``check``, its
        health too (a fault stops the trial)."""
        bus = self._assert_bus()
        try:
            replies = bus.sync_read(STATE_START, STATE_LENGTH, self.map.ids)
        except BusError as exc:
            if check:
                self._safety_stop(str(exc).removeprefix("dynamixel: "))
            raise
        angles = []
        for servo in self.map.servos:
            data, error = replies[servo.servo_id]
            value = {
                name: FIELDS[name].decode(data[FIELDS[name].address - STATE_START :])
                for name in ("present_position", "present_current",
                             "present_input_voltage", "present_temperature")
            }  # fmt: skip
            if check:
                self._check_health(servo.servo_id, servo.model, error, value)
            angles.append((value["present_position"] - CENTRE) / STEPS_PER_RAD)
        return np.asarray(self.map.joint_angles(angles))

    def _check_health(self, servo_id: int, model: str, error: int, value: dict) -> None:
        bus = self._assert_bus()
        label = bus.label(servo_id)
        if error & ALERT:
            try:
                bits, _ = bus.read(servo_id, FIELDS["hardware_error_status"])
                what = describe_hardware_error(bits)
            except BusError:
                what = "hardware error (its status could not be read)"
            self._safety_stop(f"{label} reports {what}")
        temperature = value["present_temperature"]
        if temperature >= self.max_temperature:
            self._safety_stop(f"{label} is at {temperature} °C (limit {self.max_temperature:g} °C)")
        voltage = value["present_input_voltage"] * VOLTAGE_UNIT
        if not self.min_voltage <= voltage <= self.max_voltage:
            self._safety_stop(
                f"{label} input voltage {voltage:.1f} V outside {self.min_voltage:g}.."
                f"{self.max_voltage:g} V"
            )
        current = abs(value["present_current"]) * CURRENT_UNIT
        allowed = MODELS[model].current_for(self.limits.torque_limit) * CURRENT_MARGIN
        if current > allowed:
            self._safety_stop(
                f"{label} draws {current:.2f} A, above {allowed:.2f} A ({CURRENT_MARGIN:g} x "
                "the trained torque limit's current)"
            )

    # -- moving ----------------------------------------------------------------------------
    def _say(self, text: str) -> None:
        print(text, file=self.stdout, flush=True)

    def _set_profile_velocity(self, speed: float) -> None:
        bus = self._assert_bus()
        units = self.limits.profile_units(speed)
        for servo_id in self.map.ids:
            bus.write(servo_id, FIELDS["profile_velocity"], units)

    def _move_to(self, goal: np.ndarray, check: bool = True) -> None:
        """Ramp every joint to ``goal`` at the homing speed, one period at a time, the
        servos' health read every period."""
        goal = np.clip(np.asarray(goal, dtype=float), self.low, self.high)
        step = self.limits.homing_speed * self.hand.control_dt
        periods = max(1, math.ceil(np.abs(goal - self.setpoint).max() / step))
        start = self.setpoint.copy()
        clock = PeriodClock(self.hand.control_dt)
        for k in range(1, periods + 1):
            self.setpoint = start + (goal - start) * k / periods
            self._send(self.setpoint, check=check)
            clock.wait()
            self._read_state(check=check)

    def _hold_until_enter(self) -> None:
        """Wait for the operator's Enter, reading the servos every period meanwhile (their
        health, and the traffic that keeps the bus watchdog fed)."""
        reader = keys(self.stdin)
        clock = PeriodClock(self.hand.control_dt)
        while reader.line(0.0) is None:
            if reader.ended:
                raise UsageError("the operator's input ended before the object was placed")
            clock.wait()
            self._read_state()

    def _rearm_watchdog(self) -> None:
        """Clear a bus watchdog error (0) and set the watchdog again, on every servo."""
        bus = self._assert_bus()
        for servo_id in self.map.ids:
            bus.write(servo_id, FIELDS["bus_watchdog"], 0)
            bus.write(servo_id, FIELDS["bus_watchdog"], self.limits.watchdog_units)

    def _reading(self, q: np.ndarray) -> HandReading:
        forces = np.asarray(self.touch.read(), dtype=float).reshape(-1)
        if forces.shape != (self.hand.n_fingers,):
            raise HardwareError(
                f"touch source gave {forces.shape[0]} forces; the hand has "
                f"{self.hand.n_fingers} fingertips"
            )
        return HandReading(self.time, q, self.setpoint.copy(), forces > TOUCH_THRESHOLD)

"""A bus-level emulator of Dynamixel XM430-W350 servos speaking protocol 2.0 on a pty.

The unmodified ``dynamixel-sdk`` talks to it through an ordinary serial port (the pty's
slave end, ``emulator.port``), so the real target code is tested without a hand. Written from
the protocol 2.0 specification and the XM430-W350 e-manual, independently of the SDK's packet
code and of the driver's own control table (:mod:`.control_table`): header ``FF FF FD 00``,
ID, 2-byte length, instruction, parameters, CRC-16 (polynomial 0x8005), byte stuffing
(``FF FF FD`` -> ``FF FF FD FD``) after the header.

What it models:

- **the control table** with its factory defaults (model number 1020, ID 1, 57600 baud unless
  told otherwise, return delay 250 x 2 us, position mode, current limit 1193, gains 800/0/0,
  position limits 0..4095, shutdown on overheating, electrical shock and overload),
  read-only fields, and the EEPROM area (addresses below 64) locked while torque is on;
- **instructions**: ping (also broadcast, every servo answering in ID order), read, write,
  sync read and write, bulk read and write, reboot; anything else is answered with an
  Instruction Error (0x02). A write is refused with an Access Error (0x07) on a read-only
  field or a locked EEPROM field, with a Data Range Error (0x04) on a value the field does
  not take (a goal outside the position limits, a goal current above the current limit, an
  unknown operating mode or baud code); sync and bulk writes apply what is valid and, having
  no reply, report nothing, as on a real bus;
- **status errors**: the Alert bit (0x80) in every reply while the Hardware Error Status (70)
  has a bit set (input voltage 0x01, overheating 0x04, electrical shock 0x10, overload 0x20);
  the errors in the Shutdown mask (63) turn the torque off, which cannot come back on until a
  reboot (Result Fail, 0x01);
- **motion**: with torque on, the joint follows its goal at the profile velocity (or the
  velocity limit, the lower of the two when both are set) in wall-clock time; the present
  current is the load needed to follow, saturating at the goal current (current-based position
  mode) or the current limit; the Bus Watchdog (98, x 20 ms) stops a servo that has heard no
  instruction for that long (goal set to the present position, the watchdog reads -1, goals
  are refused until it is cleared to 0);
- **bus timing**: a servo answers after its return delay plus the reply's bytes at the bus's
  baud rate (10 bits a byte); a servo set to another baud rate than the host's port does not
  hear the host at all (the host's rate is read from the pty's terminal settings);
- **faults by option** (:meth:`XM430Emulator.inject`): lost, corrupt or late replies, a servo gone
  silent, overheating or a sagging supply after N seconds, a stalled joint (it stops moving,
  its current saturates, and after N seconds saturated it raises the overload error);
- malformed packets (a length field below 3, a length beyond the protocol's, a bad checksum,
  parameters cut short) never crash it: they are logged and answered where the protocol says.

Every instruction received is kept in :attr:`XM430Emulator.log` (and appended to ``log_path``
as JSON lines when given). The tests run it in a process of its own through
:class:`EmulatedBus`, as a real bus would be. Run alone (to try the target by hand):
``python -m rxr_bench_plugins.hardware.dynamixel.emulator --ids 1-15`` prints the port to pass
as ``--target-option port=...``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import select
import termios
import threading
import time
import tty
from dataclasses import dataclass, field
from pathlib import Path

HEADER = b"\xff\xff\xfd\x00"
BROADCAST_ID = 0xFE
MAX_ID = 252
MAX_LENGTH = 1024
"""Longest length field taken as a packet; a longer one is a corrupt header."""

INST_PING, INST_READ, INST_WRITE, INST_REBOOT = 0x01, 0x02, 0x03, 0x08
INST_STATUS, INST_SYNC_READ, INST_SYNC_WRITE = 0x55, 0x82, 0x83
INST_BULK_READ, INST_BULK_WRITE = 0x92, 0x93
INSTRUCTION_NAMES = {
    INST_PING: "ping",
    INST_READ: "read",
    INST_WRITE: "write",
    INST_REBOOT: "reboot",
    INST_SYNC_READ: "sync_read",
    INST_SYNC_WRITE: "sync_write",
    INST_BULK_READ: "bulk_read",
    INST_BULK_WRITE: "bulk_write",
}
ERROR_RESULT_FAIL, ERROR_INSTRUCTION, ERROR_CRC = 0x01, 0x02, 0x03
ERROR_DATA_RANGE, ERROR_DATA_LENGTH, ERROR_ACCESS = 0x04, 0x05, 0x07
ALERT = 0x80
HW_INPUT_VOLTAGE, HW_OVERHEATING, HW_ELECTRICAL_SHOCK, HW_OVERLOAD = 0x01, 0x04, 0x10, 0x20

XM430_W350_MODEL = 1020
FIRMWARE_VERSION = 52
TABLE_SIZE = 256
EEPROM_END = 64
"""Addresses below this are EEPROM: written only while torque is off."""
STEPS_PER_RAD = 4096 / (2 * math.pi)
CENTRE = 2048
RPM_UNIT = 0.229
"""rpm per unit of velocity (limit, profile, present)."""
RAD_S_PER_UNIT = RPM_UNIT * 2 * math.pi / 60
NO_LOAD_SPEED = 46 * 2 * math.pi / 60
"""The W350's no-load speed at 12 V (rad/s): how fast a joint moves with no limit set."""
BAUD_CODES = {0: 9600, 1: 57_600, 2: 115_200, 3: 1_000_000, 4: 2_000_000, 5: 3_000_000,
              6: 4_000_000, 7: 4_500_000}  # fmt: skip
OPERATING_MODES = {0, 1, 3, 4, 5, 16}
CURRENT_BASED_POSITION = 5
CURRENT_PER_STEP = 2.0
"""Present current units per encoder step of following error (a stiff position loop)."""
IDLE_CURRENT = 4
"""Present current (units of 2.69 mA) of a joint holding still, unloaded."""
OVERLOAD_SECONDS = 1.0
"""Seconds at the saturated current before the overload error."""
"""Present current (units of 2.69 mA) of a joint holding still, unloaded."""

# The control table: name -> (address, size, read-only, factory default, signed).
TABLE: dict[str, tuple[int, int, bool, int, bool]] = {
    "model_number": (0, 2, True, XM430_W350_MODEL, False),
    "firmware_version": (6, 1, True, FIRMWARE_VERSION, False),
    "id": (7, 1, False, 1, False),
    "baud_rate": (8, 1, False, 1, False),
    "return_delay_time": (9, 1, False, 250, False),
    "drive_mode": (10, 1, False, 0, False),
    "operating_mode": (11, 1, False, 3, False),
    "protocol_type": (13, 1, False, 2, False),
    "homing_offset": (20, 4, False, 0, True),
    "temperature_limit": (31, 1, False, 80, False),
    "max_voltage_limit": (32, 2, False, 160, False),
    "min_voltage_limit": (34, 2, False, 95, False),
    "pwm_limit": (36, 2, False, 885, False),
    "current_limit": (38, 2, False, 1193, False),
    "velocity_limit": (44, 4, False, 200, False),
    "max_position_limit": (48, 4, False, 4095, False),
    "min_position_limit": (52, 4, False, 0, False),
    "shutdown": (63, 1, False, HW_OVERHEATING | HW_ELECTRICAL_SHOCK | HW_OVERLOAD, False),
    "torque_enable": (64, 1, False, 0, False),
    "led": (65, 1, False, 0, False),
    "status_return_level": (68, 1, False, 2, False),
    "hardware_error_status": (70, 1, True, 0, False),
    "position_d_gain": (80, 2, False, 0, False),
    "position_i_gain": (82, 2, False, 0, False),
    "position_p_gain": (84, 2, False, 800, False),
    "bus_watchdog": (98, 1, False, 0, True),
    "goal_current": (102, 2, False, 1193, True),
    "goal_velocity": (104, 4, False, 0, True),
    "profile_acceleration": (108, 4, False, 0, False),
    "profile_velocity": (112, 4, False, 0, False),
    "goal_position": (116, 4, False, CENTRE, True),
    "moving": (122, 1, True, 0, False),
    "present_current": (126, 2, True, 0, True),
    "present_velocity": (128, 4, True, 0, True),
    "present_position": (132, 4, True, CENTRE, True),
    "present_input_voltage": (144, 2, True, 120, False),
    "present_temperature": (146, 1, True, 35, False),
}
READ_ONLY = {
    address + k for address, size, read_only, _, _ in TABLE.values() if read_only
    for k in range(size)
}  # fmt: skip
RAM_DEFAULTS = [name for name, (address, *_rest) in TABLE.items() if address >= EEPROM_END]
FAULTS = ("drop_reply", "corrupt_checksum", "late_reply", "silent", "overheat", "undervoltage",
          "stall", "ignore_writes")  # fmt: skip
LATE_REPLY_SECONDS = 0.08
"""How late a ``late_reply`` fault sends a reply: past the SDK's own wait (about 34 ms),
within the test suite's longer one (``reply_wait_ms`` 200)."""


def crc16(data: bytes) -> int:
    """Protocol 2.0's CRC-16 (polynomial 0x8005, initial 0, no reflection)."""
    crc = 0
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


def stuff(body: bytes) -> bytes:
    """Insert FD after every FF FF FD in the instruction and parameter bytes."""
    out = bytearray()
    for byte in body:
        out.append(byte)
        if byte == 0xFD and out[-3:-1] == b"\xff\xff":
            out.append(0xFD)
    return bytes(out)


def unstuff(body: bytes) -> bytes:
    out = bytearray()
    i = 0
    while i < len(body):
        out.append(body[i])
        if body[i] == 0xFD and out[-3:-1] == b"\xff\xff" and i + 1 < len(body):
            if body[i + 1] == 0xFD:
                i += 1
        i += 1
    return bytes(out)


def packet(servo_id: int, instruction: int, params: bytes) -> bytes:
    """A complete packet (stuffed, with CRC)."""
    body = stuff(bytes([instruction]) + params)
    head = HEADER + bytes([servo_id]) + (len(body) + 2).to_bytes(2, "little")
    frame = head + body
    return frame + crc16(frame).to_bytes(2, "little")


def status_packet(servo_id: int, error: int, params: bytes = b"") -> bytes:
    return packet(servo_id, INST_STATUS, bytes([error]) + params)


def _u16(data: bytes, at: int) -> int:
    if at + 2 > len(data):
        raise ValueError("parameters cut short")
    return int.from_bytes(data[at : at + 2], "little")


@dataclass
class Fault:
    kind: str
    count: int = 1
    at: float = 0.0
    """Wall-clock time (monotonic) the fault starts acting."""


@dataclass
class Servo:
    """One XM430-W350: its control table, motion and faults."""

    servo_id: int
    baud_code: int = 3
    return_delay: int = 250
    table: bytearray = field(default_factory=lambda: bytearray(TABLE_SIZE))
    trajectory: float = CENTRE
    """Where the profile has the joint (steps); the position lags it only when stalled."""
    position: float = CENTRE
    updated: float = field(default_factory=time.monotonic)
    heard: float = field(default_factory=time.monotonic)
    """When the servo last heard an instruction (the bus watchdog's clock)."""
    saturated_since: float | None = None
    faults: list[Fault] = field(default_factory=list)

    def __post_init__(self) -> None:
        for name, (_, _, _, default, _) in TABLE.items():
            self.set(name, default)
        self.set("id", self.servo_id)
        self.set("baud_rate", self.baud_code)
        self.set("return_delay_time", self.return_delay)

    # -- the table -------------------------------------------------------------------------
    def get(self, name: str) -> int:
        address, size, _, _, signed = TABLE[name]
        return int.from_bytes(self.table[address : address + size], "little", signed=signed)

    def set(self, name: str, value: int) -> None:
        address, size, _, _, signed = TABLE[name]
        if not signed:
            value &= (1 << (8 * size)) - 1
        self.table[address : address + size] = int(value).to_bytes(size, "little", signed=signed)

    def reset_ram(self) -> None:
        """A reboot: RAM to its defaults (torque off, errors cleared), the goal where it is."""
        self.advance()
        for name in RAM_DEFAULTS:
            if name not in {"present_position", "present_input_voltage", "present_temperature"}:
                self.set(name, TABLE[name][3])
        self.trajectory = self.position
        self.set("goal_position", round(self.position))
        self.saturated_since = None
        self.advance()

    @property
    def torque_on(self) -> bool:
        return bool(self.table[TABLE["torque_enable"][0]])

    def fault(self, kind: str, now: float) -> Fault | None:
        return next((f for f in self.faults if f.kind == kind and f.at <= now), None)

    # -- physics ---------------------------------------------------------------------------
    def speed_limit(self) -> float:
        """Steps per second the profile moves at."""
        limits = [self.get(n) for n in ("profile_velocity", "velocity_limit") if self.get(n) > 0]
        return (min(limits) * RAD_S_PER_UNIT if limits else NO_LOAD_SPEED) * STEPS_PER_RAD

    def advance(self) -> None:
        """Move, heat and watch up to now."""
        now = time.monotonic()
        dt, self.updated = max(0.0, now - self.updated), now
        errors = self.get("hardware_error_status")
        temperature = 35
        overheat = self.fault("overheat", now)
        if overheat is not None:
            temperature = self.get("temperature_limit") + 1
        self.set("present_temperature", temperature)
        if temperature > self.get("temperature_limit"):
            errors |= HW_OVERHEATING
        voltage = 90 if self.fault("undervoltage", now) else 120
        self.set("present_input_voltage", voltage)
        if not self.get("min_voltage_limit") <= voltage <= self.get("max_voltage_limit"):
            errors |= HW_INPUT_VOLTAGE
        watchdog = self.get("bus_watchdog")
        if self.torque_on and watchdog > 0 and now - self.heard > watchdog * 0.020:
            self.set("bus_watchdog", -1)  # the watchdog error: stop where it is
            self.set("goal_position", round(self.position))
            self.trajectory = self.position
        speed = 0.0
        current = 0
        if self.torque_on:
            goal = self.get("goal_position")
            room = self.speed_limit() * dt
            step = max(-room, min(room, goal - self.trajectory))
            self.trajectory += step
            stalled = self.fault("stall", now) is not None
            if not stalled:
                speed = (self.trajectory - self.position) / STEPS_PER_RAD / dt if dt > 0 else 0
                self.position = self.trajectory
            follow = self.trajectory - self.position
            limit = self.get("current_limit")
            if self.get("operating_mode") == CURRENT_BASED_POSITION:
                limit = min(limit, abs(self.get("goal_current")))
            wanted = IDLE_CURRENT + CURRENT_PER_STEP * abs(follow)
            current = round(math.copysign(min(limit, wanted), follow or 1.0))
            if wanted >= limit:
                self.saturated_since = self.saturated_since or now
                if now - self.saturated_since >= OVERLOAD_SECONDS:
                    errors |= HW_OVERLOAD
            else:
                self.saturated_since = None
        self.set("present_position", round(self.position))
        self.set("present_velocity", round(speed / RAD_S_PER_UNIT))
        self.set("present_current", current)
        self.set("moving", int(abs(self.get("goal_position") - self.position) > 1))
        self.set("hardware_error_status", errors)
        if errors & self.get("shutdown"):
            self.set("torque_enable", 0)

    @property
    def angle(self) -> float:
        """Present position as an angle from the centre (rad)."""
        return (self.position - CENTRE) / STEPS_PER_RAD

    # -- instructions ----------------------------------------------------------------------
    def read(self, address: int, length: int) -> tuple[int, bytes]:
        self.advance()
        if length < 1 or address + length > TABLE_SIZE:
            return ERROR_DATA_LENGTH, b""
        return 0, bytes(self.table[address : address + length])

    def write(self, address: int, data: bytes) -> int:
        """Apply a write; the status error (0 = done, nothing applied otherwise)."""
        self.advance()
        end = address + len(data)
        if not data or end > TABLE_SIZE:
            return ERROR_DATA_LENGTH
        if any(a in READ_ONLY for a in range(address, end)):
            return ERROR_ACCESS
        if address < EEPROM_END and self.torque_on:
            return ERROR_ACCESS
        if any(f.kind == "ignore_writes" and f.count == address for f in self.faults):
            return 0  # acknowledged, never applied (a faulty firmware, a second master)
        staged = bytearray(self.table)
        staged[address:end] = data
        error = self._check(staged, address, end)
        if error:
            return error
        goal_fields = ("goal_position", "goal_current", "goal_velocity")
        touches_goal = any(address < TABLE[n][0] + TABLE[n][1] and TABLE[n][0] < end
                           for n in goal_fields)  # fmt: skip
        if touches_goal and self.get("bus_watchdog") == -1:
            return ERROR_RESULT_FAIL
        torque_address = TABLE["torque_enable"][0]
        if address <= torque_address < end and staged[torque_address] and not self.torque_on:
            if self.get("hardware_error_status") & self.get("shutdown"):
                return ERROR_RESULT_FAIL  # a shut-down servo needs a reboot first
        self.table[:] = staged
        if address <= TABLE["goal_position"][0] < end or address <= torque_address < end:
            if not self.torque_on:
                self.trajectory = self.position
        return 0

    def _check(self, staged: bytearray, start: int, end: int) -> int:
        """Data Range Error for a value its field does not take."""

        def value(name: str) -> int:
            address, size, _, _, signed = TABLE[name]
            return int.from_bytes(staged[address : address + size], "little", signed=signed)

        def written(name: str) -> bool:
            address, size = TABLE[name][:2]
            return address < end and start < address + size

        if written("operating_mode") and value("operating_mode") not in OPERATING_MODES:
            return ERROR_DATA_RANGE
        if written("baud_rate") and value("baud_rate") not in BAUD_CODES:
            return ERROR_DATA_RANGE
        if written("id") and value("id") > MAX_ID:
            return ERROR_DATA_RANGE
        if written("current_limit") and value("current_limit") > TABLE["current_limit"][3]:
            return ERROR_DATA_RANGE
        if written("goal_current") and abs(value("goal_current")) > value("current_limit"):
            return ERROR_DATA_RANGE
        limited = value("operating_mode") in (3, CURRENT_BASED_POSITION)
        if (
            written("goal_position")
            and limited
            and not (
                value("min_position_limit") <= value("goal_position") <= value("max_position_limit")
            )
        ):
            return ERROR_DATA_RANGE
        if written("bus_watchdog") and not 0 <= value("bus_watchdog") <= 127:
            return ERROR_DATA_RANGE
        return 0

    def status_error(self) -> int:
        return ALERT if self.get("hardware_error_status") else 0


class XM430Emulator:
    """Emulated servos on a pty; use as a context manager or call start() and close()."""

    def __init__(
        self,
        ids: list[int],
        log_path: Path | None = None,
        initial: dict[int, float] | None = None,
        baudrate: int = 1_000_000,
        return_delay: int = 250,
    ) -> None:
        if len(set(ids)) != len(ids):
            raise ValueError(f"servo ids must be unique: {ids}")
        codes = {rate: code for code, rate in BAUD_CODES.items()}
        if baudrate not in codes:
            raise ValueError(f"baud rate {baudrate} is not an XM430 rate: {sorted(codes)}")
        self.servos = {i: Servo(i, codes[baudrate], return_delay) for i in ids}
        for servo_id, angle in (initial or {}).items():
            self._place(self.servos[servo_id], angle)
        self.log: list[dict] = []
        self.log_path = log_path
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.port = os.ttyname(self.slave)
        self._speeds = {
            getattr(termios, f"B{rate}"): rate
            for rate in BAUD_CODES.values()
            if hasattr(termios, f"B{rate}")
        }
        self._thread = threading.Thread(target=self._serve, name="xm430-emulator", daemon=True)

    # -- control ---------------------------------------------------------------------------
    def start(self) -> XM430Emulator:
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2)
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass

    def __enter__(self) -> XM430Emulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def inject(self, fault: str, servo_id: int, count: int = 1, after: float = 0.0) -> None:
        """Faults, each on one servo: ``drop_reply`` / ``corrupt_checksum`` / ``late_reply``
        (its next ``count`` replies lost / sent with a wrong CRC / sent LATE_REPLY_SECONDS
        late), ``silent`` (it never answers again), ``overheat`` / ``undervoltage`` (its
        temperature passes its limit / its supply sags to 9 V, ``after`` seconds from
        now), ``stall`` (the joint stops moving ``after`` seconds from now;
        OVERLOAD_SECONDS with its current saturated raise the overload error),
        ``ignore_writes`` (writes to address ``count`` are acknowledged and
        never applied). Servos are named by their present ID."""
        if fault not in FAULTS:
            raise ValueError(f"unknown fault {fault!r}; valid: {', '.join(FAULTS)}")
        with self._lock:
            servo = self._servo(servo_id)
            servo.advance()
            servo.faults.append(Fault(fault, count, time.monotonic() + after))

    @staticmethod
    def _place(servo: Servo, angle: float) -> None:
        servo.position = servo.trajectory = CENTRE + angle * STEPS_PER_RAD
        servo.set("goal_position", round(servo.position))
        servo.advance()

    def place(self, servo_id: int, angle: float) -> None:
        """Turn a limp joint by hand to ``angle`` (rad from the centre); refused with torque on."""
        with self._lock:
            servo = self._servo(servo_id)
            if servo.torque_on:
                raise ValueError(f"servo {servo_id} has torque on: it cannot be turned by hand")
            self._place(servo, angle)

    def angles(self) -> dict[int, float]:
        with self._lock:
            for servo in self.servos.values():
                servo.advance()
            return {s.get("id"): s.angle for s in self.servos.values()}

    def torque(self) -> dict[int, bool]:
        with self._lock:
            for servo in self.servos.values():
                servo.advance()
            return {s.get("id"): s.torque_on for s in self.servos.values()}

    def value(self, servo_id: int, name: str) -> int:
        """A control-table field of a servo, by name (``TABLE``)."""
        if name not in TABLE:
            raise ValueError(f"unknown field {name!r}; valid: {', '.join(TABLE)}")
        with self._lock:
            servo = self._servo(servo_id)
            servo.advance()
            return servo.get(name)

    def _servo(self, servo_id: int) -> Servo:
        for servo in self.servos.values():
            if servo.get("id") == servo_id:
                return servo
        raise ValueError(f"no servo with ID {servo_id}")

    def instructions(self, name: str) -> list[dict]:
        with self._lock:
            return [entry for entry in self.log if entry["instruction"] == name]

    # -- the bus ---------------------------------------------------------------------------
    def host_baudrate(self) -> int | None:
        """The baud rate the host set on its end of the pty (None: not one the XM430 knows)."""
        try:
            speed = termios.tcgetattr(self.slave)[4]
        except termios.error:
            return None
        return self._speeds.get(speed)

    def _serve(self) -> None:
        buffer = bytearray()
        while not self._stop.is_set():
            ready, _, _ = select.select([self.master], [], [], 0.01)
            with self._lock:
                for servo in self.servos.values():
                    servo.advance()  # the watchdog and the faults run without traffic too
            if not ready:
                continue
            try:
                chunk = os.read(self.master, 4096)
            except OSError:
                return
            buffer.extend(chunk)
            while True:
                frame = self._take_packet(buffer)
                if frame is None:
                    break
                try:
                    replies = self._handle(frame)
                except Exception as exc:  # a malformed packet never stops the bus
                    with self._lock:
                        self._record({"instruction": "malformed", "reason": str(exc)})
                    replies = []
                for delay, reply in replies:
                    time.sleep(delay)
                    try:
                        os.write(self.master, reply)
                    except OSError:
                        return

    def _take_packet(self, buffer: bytearray) -> bytes | None:
        while True:
            start = buffer.find(HEADER)
            if start < 0:
                del buffer[: max(0, len(buffer) - 3)]
                return None
            del buffer[:start]
            if len(buffer) < 7:
                return None
            length = int.from_bytes(buffer[5:7], "little")
            if 3 <= length <= MAX_LENGTH:
                break
            with self._lock:
                self._record({"instruction": "malformed", "reason": f"length field {length}"})
            del buffer[:1]  # not a packet: look for the next header
        total = 7 + length
        if len(buffer) < total:
            return None
        frame = bytes(buffer[:total])
        del buffer[:total]
        return frame

    def _record(self, entry: dict) -> None:
        entry["time"] = time.monotonic()
        self.log.append(entry)
        if self.log_path is not None:
            with open(self.log_path, "a") as log:
                log.write(json.dumps(entry) + "\n")

    def _listening(self) -> list[Servo]:
        """The servos that hear the host: those set to its baud rate, in ID order."""
        rate = self.host_baudrate()
        return sorted(
            (s for s in self.servos.values() if BAUD_CODES[s.baud_code] == rate),
            key=lambda s: s.get("id"),
        )

    def _by_id(self, listening: list[Servo], servo_id: int) -> Servo | None:
        return next((s for s in listening if s.get("id") == servo_id), None)

    def _reply(
        self, servo: Servo, params: bytes = b"", error: int = 0, as_id: int | None = None
    ) -> tuple[float, bytes]:
        """(delay, bytes) of a status packet (from ``as_id``: the ID a write of the ID was
        addressed to); empty bytes when the reply is lost."""
        now = time.monotonic()
        rate = BAUD_CODES[servo.baud_code]
        sender = servo.get("id") if as_id is None else as_id
        frame = status_packet(sender, error | servo.status_error(), params)
        delay = servo.get("return_delay_time") * 2e-6 + len(frame) * 10 / rate
        lost = next((f for f in servo.faults if f.kind == "drop_reply" and f.count > 0), None)
        if servo.fault("silent", now) is not None or lost is not None:
            if lost is not None:
                lost.count -= 1
            self._record({"instruction": "fault", "fault": "drop_reply", "id": servo.get("id")})
            return delay, b""
        late = next((f for f in servo.faults if f.kind == "late_reply" and f.count > 0), None)
        if late is not None:
            late.count -= 1
            self._record({"instruction": "fault", "fault": "late_reply", "id": servo.get("id")})
            delay += LATE_REPLY_SECONDS
        bad = next((f for f in servo.faults if f.kind == "corrupt_checksum" and f.count > 0), None)
        if bad is not None:
            bad.count -= 1
            self._record(
                {"instruction": "fault", "fault": "corrupt_checksum", "id": servo.get("id")}
            )
            frame = frame[:-2] + bytes([frame[-2] ^ 0xFF, frame[-1]])
        return delay, frame

    def _handle(self, frame: bytes) -> list[tuple[float, bytes]]:
        servo_id = frame[4]
        with self._lock:
            listening = self._listening()
            for servo in listening:
                servo.heard = time.monotonic()
            if crc16(frame[:-2]) != int.from_bytes(frame[-2:], "little"):
                self._record({"instruction": "bad_crc", "id": servo_id})
                servo = self._by_id(listening, servo_id)
                return [self._reply(servo, error=ERROR_CRC)] if servo else []
            body = unstuff(frame[7:-2])
            instruction, params = body[0], body[1:]
            name = INSTRUCTION_NAMES.get(instruction, f"0x{instruction:02x}")
            if instruction in (INST_SYNC_WRITE, INST_SYNC_READ):
                return self._sync(instruction, name, params, listening)
            if instruction in (INST_BULK_WRITE, INST_BULK_READ):
                return self._bulk(instruction, name, params, listening)
            self._record({"instruction": name, "id": servo_id, "params": params.hex()})
            if servo_id == BROADCAST_ID and instruction == INST_PING:
                return [self._ping(servo) for servo in listening]
            servo = self._by_id(listening, servo_id)
            if servo is None:
                return []
            if instruction == INST_PING:
                return [self._ping(servo)]
            if instruction == INST_READ:
                error, data = servo.read(_u16(params, 0), _u16(params, 2))
                return [self._reply(servo, data, error)]
            if instruction == INST_WRITE:
                error = servo.write(_u16(params, 0), params[2:])
                reply = self._reply(servo, error=error, as_id=servo_id)
                self._apply_identity(servo)
                return [reply]
            if instruction == INST_REBOOT:
                reply = self._reply(servo)
                servo.reset_ram()
                return [reply]
            return [self._reply(servo, error=ERROR_INSTRUCTION)]

    def _ping(self, servo: Servo) -> tuple[float, bytes]:
        return self._reply(servo, servo.read(0, 2)[1] + bytes([servo.get("firmware_version")]))

    def _apply_identity(self, servo: Servo) -> None:
        """A written ID or baud rate takes effect after the reply, as on the servo."""
        servo.baud_code = servo.get("baud_rate")

    def _sync(
        self, instruction: int, name: str, params: bytes, listening: list[Servo]
    ) -> list[tuple[float, bytes]]:
        address, length = _u16(params, 0), _u16(params, 2)
        if instruction == INST_SYNC_WRITE:
            ids = []
            for k in range(4, len(params), 1 + length):
                chunk = params[k + 1 : k + 1 + length]
                if len(chunk) < length:
                    raise ValueError("sync write cut short")
                ids.append(params[k])
                target = self._by_id(listening, params[k])
                if target is not None:
                    target.write(address, chunk)  # no reply: an invalid value is dropped
                    self._apply_identity(target)
            self._record({"instruction": name, "address": address, "ids": ids})
            return []
        ids = list(params[4:])
        self._record({"instruction": name, "address": address, "ids": ids})
        replies = []
        for target_id in ids:
            target = self._by_id(listening, target_id)
            if target is not None:
                error, data = target.read(address, length)
                replies.append(self._reply(target, data, error))
        return replies

    def _bulk(
        self, instruction: int, name: str, params: bytes, listening: list[Servo]
    ) -> list[tuple[float, bytes]]:
        entries = []
        k = 0
        while k < len(params):
            target_id, address, length = params[k], _u16(params, k + 1), _u16(params, k + 3)
            data = params[k + 5 : k + 5 + length] if instruction == INST_BULK_WRITE else b""
            if instruction == INST_BULK_WRITE and len(data) < length:
                raise ValueError("bulk write cut short")
            entries.append((target_id, address, length, data))
            k += 5 + (length if instruction == INST_BULK_WRITE else 0)
        self._record({"instruction": name, "entries": [[i, a, n] for i, a, n, _ in entries]})
        replies = []
        for target_id, address, length, data in entries:
            target = self._by_id(listening, target_id)
            if target is None:
                continue
            if instruction == INST_BULK_WRITE:
                target.write(address, data)
                self._apply_identity(target)
            else:
                error, read = target.read(address, length)
                replies.append(self._reply(target, read, error))
        return replies


class EmulatedBus:
    """The emulator in a process of its own (its own interpreter lock, so a busy caller
    cannot delay its replies past the SDK's timeouts), driven over a JSON-lines pipe. Same
    inspection API as :class:`XM430Emulator`; the log is read from its JSON-lines file."""

    def __init__(
        self,
        ids: list[int],
        log_path: Path | None = None,
        baudrate: int = 1_000_000,
        return_delay: int = 250,
        initial: dict[int, float] | None = None,
    ) -> None:
        import subprocess
        import sys
        import tempfile

        if log_path is None:
            handle, name = tempfile.mkstemp(prefix="xm430-", suffix=".jsonl")
            os.close(handle)
            log_path = Path(name)
        log_path.touch()
        self.log_path = log_path
        command = [
            sys.executable, "-m", "rxr_bench_plugins.hardware.dynamixel.emulator", "--control",
            "--ids", ",".join(map(str, ids)), "--log", str(log_path),
            "--baudrate", str(baudrate), "--return-delay", str(return_delay),
        ]  # fmt: skip
        if initial:
            command += ["--initial", json.dumps({str(k): v for k, v in initial.items()})]
        self.process = subprocess.Popen(
            command, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
        )
        hello = self.process.stdout.readline() if self.process.stdout else ""
        if not hello:
            self.process.wait(timeout=5)
            raise RuntimeError(f"the XM430 emulator did not start (exit {self.process.returncode})")
        self.port = json.loads(hello)["port"]

    def _ask(self, **command: object) -> dict:
        assert self.process.stdin is not None and self.process.stdout is not None
        self.process.stdin.write(json.dumps(command) + "\n")
        self.process.stdin.flush()
        answer = json.loads(self.process.stdout.readline())
        if "error" in answer:
            raise ValueError(answer["error"])
        return answer

    def inject(self, fault: str, servo_id: int, count: int = 1, after: float = 0.0) -> None:
        self._ask(cmd="inject", fault=fault, id=servo_id, count=count, after=after)

    def place(self, servo_id: int, angle: float) -> None:
        self._ask(cmd="place", id=servo_id, angle=angle)

    def torque(self) -> dict[int, bool]:
        return {int(k): v for k, v in self._ask(cmd="torque")["torque"].items()}

    def angles(self) -> dict[int, float]:
        return {int(k): v for k, v in self._ask(cmd="angles")["angles"].items()}

    def value(self, servo_id: int, name: str) -> int:
        return int(self._ask(cmd="value", id=servo_id, name=name)["value"])

    @property
    def log(self) -> list[dict]:
        lines = self.log_path.read_text().split("\n")[:-1]  # complete lines only
        return [json.loads(line) for line in lines]

    def instructions(self, name: str) -> list[dict]:
        return [entry for entry in self.log if entry["instruction"] == name]

    def close(self) -> None:
        if self.process.poll() is None:
            assert self.process.stdin is not None
            self.process.stdin.close()  # end of commands: the emulator exits
            try:
                self.process.wait(timeout=5)
            except Exception:
                self.process.kill()
                self.process.wait()
        if self.process.stdout is not None:
            self.process.stdout.close()

    def __enter__(self) -> EmulatedBus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _control_loop(emulator: XM430Emulator) -> None:
    """Answer one JSON command per line on stdin until it closes."""
    import sys

    print(json.dumps({"port": emulator.port}), flush=True)
    for line in sys.stdin:
        command = json.loads(line)
        try:
            if command["cmd"] == "inject":
                emulator.inject(
                    command["fault"], command["id"], command.get("count", 1),
                    command.get("after", 0.0),
                )  # fmt: skip
                answer: dict = {"ok": True}
            elif command["cmd"] == "place":
                emulator.place(command["id"], command["angle"])
                answer = {"ok": True}
            elif command["cmd"] == "torque":
                answer = {"torque": emulator.torque()}
            elif command["cmd"] == "angles":
                answer = {"angles": emulator.angles()}
            elif command["cmd"] == "value":
                answer = {"value": emulator.value(command["id"], command["name"])}
            else:
                answer = {"error": f"unknown command {command['cmd']!r}"}
        except (KeyError, ValueError, StopIteration) as exc:
            answer = {"error": f"{type(exc).__name__}: {exc}"}
        print(json.dumps(answer), flush=True)


def parse_ids(text: str) -> list[int]:
    ids: list[int] = []
    for part in text.split(","):
        low, _, high = part.partition("-")
        ids.extend(range(int(low), int(high or low) + 1))
    return ids


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ids", default="1-15", help="servo ids, e.g. 1-15 (default)")
    parser.add_argument(
        "--baudrate", type=int, default=1_000_000, help="the servos' baud rate (default 1M)"
    )
    parser.add_argument(
        "--return-delay", type=int, default=250, help="return delay, x 2 us (factory: 250)"
    )
    parser.add_argument("--initial", help="JSON {id: angle} of the joints at power-up (rad)")
    parser.add_argument("--log", type=Path, help="append every instruction here (JSON lines)")
    parser.add_argument(
        "--control", action="store_true", help="take JSON commands on stdin (EmulatedBus)"
    )
    args = parser.parse_args()
    initial = {int(k): float(v) for k, v in json.loads(args.initial or "{}").items()}
    emulator = XM430Emulator(
        parse_ids(args.ids), args.log, initial, args.baudrate, args.return_delay
    )
    with emulator:
        if args.control:
            _control_loop(emulator)
            return
        print(f"XM430 emulator on {emulator.port} (ids {args.ids}); Ctrl-C to stop", flush=True)
        try:
            while True:
                time.sleep(1)
        except KeyboardInterrupt:
            pass


if __name__ == "__main__":
    main()

"""The XM430's control table as the driver uses it: addresses, sizes, units and models.

From the ROBOTIS e-manual for the XM430-W350 and -W210 (protocol 2.0). Addresses below 64 are
EEPROM, written only while torque is off; the rest is RAM, reset at power-up or reboot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Field:
    name: str
    address: int
    size: int
    signed: bool = False

    @property
    def eeprom(self) -> bool:
        return self.address < 64

    def encode(self, value: int) -> list[int]:
        return list(int(value).to_bytes(self.size, "little", signed=self.signed))

    def decode(self, data: bytes | list[int]) -> int:
        return int.from_bytes(bytes(data[: self.size]), "little", signed=self.signed)


def _fields(*rows: tuple[str, int, int] | tuple[str, int, int, bool]) -> dict[str, Field]:
    return {row[0]: Field(*row) for row in rows}


FIELDS = _fields(
    ("model_number", 0, 2),
    ("firmware_version", 6, 1),
    ("id", 7, 1),
    ("baud_rate", 8, 1),
    ("return_delay_time", 9, 1),
    ("operating_mode", 11, 1),
    ("temperature_limit", 31, 1),
    ("current_limit", 38, 2),
    ("velocity_limit", 44, 4),
    ("max_position_limit", 48, 4),
    ("min_position_limit", 52, 4),
    ("shutdown", 63, 1),
    ("torque_enable", 64, 1),
    ("hardware_error_status", 70, 1),
    ("position_d_gain", 80, 2),
    ("position_i_gain", 82, 2),
    ("position_p_gain", 84, 2),
    ("bus_watchdog", 98, 1, True),
    ("goal_current", 102, 2, True),
    ("profile_acceleration", 108, 4),
    ("profile_velocity", 112, 4),
    ("goal_position", 116, 4, True),
    ("present_current", 126, 2, True),
    ("present_velocity", 128, 4, True),
    ("present_position", 132, 4, True),
    ("present_input_voltage", 144, 2),
    ("present_temperature", 146, 1),
)

STATE_START = FIELDS["present_current"].address
STATE_LENGTH = FIELDS["present_temperature"].address + 1 - STATE_START
"""One sync read per period covers present current .. present temperature (21 bytes):
position, current, input voltage and temperature together."""

STEPS_PER_TURN = 4096
STEPS_PER_RAD = STEPS_PER_TURN / (2 * math.pi)
CENTRE = 2048
MAX_STEP = STEPS_PER_TURN - 1
CURRENT_UNIT = 2.69e-3
"""A of one unit of current (limit, goal, present)."""
VELOCITY_UNIT = 0.229 * 2 * math.pi / 60
"""rad/s of one unit of velocity (limit, profile, present): 0.229 rpm."""
ACCELERATION_UNIT = 214.577 * 2 * math.pi / 3600
"""rad/s^2 of one unit of profile acceleration: 214.577 rev/min^2."""
VOLTAGE_UNIT = 0.1
WATCHDOG_UNIT = 0.020
"""s of one unit of the bus watchdog."""
RETURN_DELAY_UNIT = 2e-6
"""s of one unit of return delay time."""
OPERATING_MODE_CURRENT_BASED_POSITION = 5
"""Position control with the current (so the torque) bounded by the goal current."""

BAUD_CODES = {9600: 0, 57_600: 1, 115_200: 2, 1_000_000: 3, 2_000_000: 4, 3_000_000: 5,
              4_000_000: 6, 4_500_000: 7}  # fmt: skip
FACTORY_BAUD = 57_600
FACTORY_ID = 1

HARDWARE_ERRORS = {
    0x01: "input voltage error",
    0x04: "overheating",
    0x08: "motor encoder error",
    0x10: "electrical shock",
    0x20: "overload",
}
ALERT = 0x80
STATUS_ERRORS = {
    1: "result fail",
    2: "instruction error",
    3: "CRC error",
    4: "data range error",
    5: "data length error",
    6: "data limit error",
    7: "access error",
}


@dataclass(frozen=True)
class ServoModel:
    name: str
    number: int
    stall_torque: float
    """N·m at 12 V."""
    stall_current: float
    """A at 12 V."""

    def current_for(self, torque: float) -> float:
        """A for a torque (N·m): the datasheet's stall point, taken as linear through zero."""
        return torque * self.stall_current / self.stall_torque


MODELS = {
    "XM430-W350": ServoModel("XM430-W350", 1020, 4.1, 2.3),
    "XM430-W210": ServoModel("XM430-W210", 1030, 3.0, 2.3),
}
MODEL_NUMBERS = {model.number: model for model in MODELS.values()}
DEFAULT_MODEL = "XM430-W350"
"""The paper's hand (sec. 6.2)."""


def describe_hardware_error(bits: int) -> str:
    names = [name for bit, name in HARDWARE_ERRORS.items() if bits & bit]
    return ", ".join(names) or f"unknown hardware error 0x{bits:02x}"


def describe_status_error(error: int) -> str:
    """The status packet's error byte in words (the Alert bit aside)."""
    number = error & ~ALERT
    return STATUS_ERRORS.get(number, f"error {number}")

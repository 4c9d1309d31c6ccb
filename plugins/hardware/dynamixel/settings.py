"""What every servo is set to before a trial, from the joint map and the drive limits.

The policy trained under the sim-to-real limits (0.5 N·m, 0.6 rad/s: paper sec. 6.2), so the
servos are held to the same: current-based position mode (11 = 5), whose goal current (and
the current limit) is the current of the trained torque limit at the model's torque
constant, so a W350 cannot push its ~4 N·m stall torque against the object; a profile
velocity of the velocity limit (and a profile acceleration), so a goal step is executed as a
slew at that speed, as sim2real models it, not as a jump at full speed; the position gains
given (factory: P 800, I 0, D 0), so a servo tuned by someone else is reset; position limits
from the joint's range in the map; a bus watchdog, so a servo whose host has gone silent
stops where it is.
"""

from __future__ import annotations

from dataclasses import dataclass

from rxr_bench.errors import UsageError
from rxr_bench_plugins.hardware.dynamixel.control_table import (
    ACCELERATION_UNIT,
    CURRENT_UNIT,
    MODELS,
    OPERATING_MODE_CURRENT_BASED_POSITION,
    VELOCITY_UNIT,
    WATCHDOG_UNIT,
)
from rxr_bench_plugins.hardware.dynamixel.joint_map import JointServo

MAX_CURRENT_LIMIT = 1193
"""The XM430's largest current limit (3.2 A)."""
MAX_WATCHDOG = 127


@dataclass(frozen=True)
class DriveLimits:
    velocity_limit: float
    """rad/s: the trained limit (paper: 0.6)."""
    torque_limit: float
    """N·m: the trained limit (paper: 0.5)."""
    acceleration: float
    """rad/s^2 of the servos' velocity profile."""
    homing_speed: float
    """rad/s while homing, opening and closing."""
    position_p_gain: int = 800
    position_i_gain: int = 0
    position_d_gain: int = 0
    watchdog: float = 0.3
    """s without an instruction after which a servo stops (x 20 ms on the servo)."""

    def __post_init__(self) -> None:
        for name in ("velocity_limit", "torque_limit", "acceleration", "homing_speed"):
            if not getattr(self, name) > 0:
                raise UsageError(f"dynamixel {name} must be positive, got {getattr(self, name)}")
        for name in ("position_p_gain", "position_i_gain", "position_d_gain"):
            if not 0 <= getattr(self, name) <= 16383:
                raise UsageError(f"dynamixel {name} must be within 0..16383")
        if not 2 * WATCHDOG_UNIT <= self.watchdog <= MAX_WATCHDOG * WATCHDOG_UNIT:
            raise UsageError(
                f"dynamixel watchdog must be within {2 * WATCHDOG_UNIT:g}.."
                f"{MAX_WATCHDOG * WATCHDOG_UNIT:g} s, got {self.watchdog}"
            )
        for model in MODELS.values():
            if self.current_units(model.name) > MAX_CURRENT_LIMIT:
                raise UsageError(
                    f"dynamixel torque_limit {self.torque_limit} N·m needs more current than "
                    f"an {model.name} allows"
                )

    @staticmethod
    def profile_units(speed: float) -> int:
        return max(1, round(speed / VELOCITY_UNIT))

    def current_units(self, model: str) -> int:
        return max(1, round(MODELS[model].current_for(self.torque_limit) / CURRENT_UNIT))

    @property
    def acceleration_units(self) -> int:
        return max(1, round(self.acceleration / ACCELERATION_UNIT))

    @property
    def watchdog_units(self) -> int:
        return round(self.watchdog / WATCHDOG_UNIT)


def servo_settings(
    servo: JointServo, limits: DriveLimits, homing: bool = False
) -> list[tuple[str, int]]:
    """(field, value) pairs in writing order: EEPROM first (torque must be off), then RAM.
    ``homing``: the profile velocity of the homing speed instead of the velocity limit."""
    current = limits.current_units(servo.model)
    low, high = servo.step_limits()
    fastest = max(limits.velocity_limit, limits.homing_speed)
    speed = limits.homing_speed if homing else limits.velocity_limit
    return [
        ("operating_mode", OPERATING_MODE_CURRENT_BASED_POSITION),
        ("current_limit", current),
        ("velocity_limit", limits.profile_units(fastest)),
        ("max_position_limit", high),
        ("min_position_limit", low),
        ("position_p_gain", limits.position_p_gain),
        ("position_i_gain", limits.position_i_gain),
        ("position_d_gain", limits.position_d_gain),
        ("goal_current", current),
        ("profile_acceleration", limits.acceleration_units),
        ("profile_velocity", limits.profile_units(speed)),
        ("bus_watchdog", limits.watchdog_units),
    ]

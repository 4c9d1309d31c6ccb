"""Built-in hardware targets: the real hand, its simulated stand-in, and plain simulation."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import fields

from rxr_bench import hookimpl
from rxr_bench.envs.transfer import SimToRealLimits
from rxr_bench.specs import HardwareTargetSpec, Option

SIM2REAL_HELP = {
    "latency": "actuation latency (s), paper: 0.05",
    "velocity_limit": "joint velocity limit (rad/s; 0 = none), paper: 0.6",
    "torque_limit": "joint torque limit (N·m; 0 = the hand's), paper: 0.5",
    "touch_threshold": "touch ignored below this force (N), paper: 1",
    "joint_offset": "joint origin error drawn from +-this per trial (rad), paper: 0.1",
    "friction_range": "friction scaled by U(1-r, 1+r) per trial",
    "perturbation_force": "random push on the object (N), paper: 1",
    "perturbation_prob": "chance of a push in each control period",
    "seed": "seed of the per-trial random draws",
}
SIM2REAL_OPTIONS = tuple(
    Option(f.name, type(f.default), f.default, SIM2REAL_HELP[f.name])
    for f in fields(SimToRealLimits)
)
"""The stand-in's options: the fields of SimToRealLimits, with their defaults."""

DYNAMIXEL_OPTIONS = (
    Option("port", str, "", "serial port of the servo bus, e.g. /dev/ttyUSB0 (required)"),
    Option("baudrate", int, 1_000_000, "bus baud rate (set by 'rxr-bench hardware setup')"),
    Option("joint_map", str, "joint_map.toml", "joint map file ('rxr-bench hardware calibrate')"),
    Option("velocity_limit", float, 0.6, "joint speed limit, software and servo profile (rad/s)"),
    Option("torque_limit", float, 0.5, "torque limit, as the servos' current limit (N·m)"),
    Option("acceleration", float, 6.0, "servo profile acceleration (rad/s^2)"),
    Option("homing_speed", float, 0.3, "joint speed while homing, opening, closing (rad/s)"),
    Option("position_p_gain", int, 800, "servo position P gain (factory 800)"),
    Option("position_i_gain", int, 0, "servo position I gain (factory 0)"),
    Option("position_d_gain", int, 0, "servo position D gain (factory 0)"),
    Option("watchdog", float, 0.3, "servos stop after this long without an instruction (s)"),
    Option("max_temperature", float, 70.0, "stop the trial at this servo temperature (°C)"),
    Option("min_voltage", float, 10.0, "stop the trial below this input voltage (V)"),
    Option("max_voltage", float, 14.8, "stop the trial above this input voltage (V)"),
    Option("open_on_stop", bool, False, "open the hand slowly before the torque goes off"),
    Option("reply_wait_ms", float, 0.0, "extra wait for a status packet (ms; 0 on a real bus)"),
    Option("touch", str, "none", "touch source: none, or a module:attribute factory"),
    Option("tracker", str, "operator", "revolutions: operator, or module:attribute (a tracker)"),
)


@hookimpl
def register_hardware_targets(register: Callable[[HardwareTargetSpec], None]) -> None:
    register(
        HardwareTargetSpec(
            name="sim",
            description="Plain simulation through the hardware loop: no sim-to-real limits",
            factory="rxr_bench_plugins.hardware.sim2real:plain_sim",
            version="2",
        )
    )
    register(
        HardwareTargetSpec(
            name="sim2real",
            description="Simulated stand-in with the real hand's latency, speed and torque limits",
            factory="rxr_bench_plugins.hardware.sim2real:sim2real",
            version="2",
            options=SIM2REAL_OPTIONS,
        )
    )
    register(
        HardwareTargetSpec(
            name="dynamixel",
            description="The real hand: 15 Dynamixel XM430 servos over protocol 2.0",
            factory="rxr_bench_plugins.hardware.dynamixel:dynamixel",
            options=DYNAMIXEL_OPTIONS,
            version="2",
            setup="rxr_bench_plugins.hardware.dynamixel:hardware_commands",
        )
    )

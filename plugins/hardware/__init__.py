"""Built-in hardware targets: the real hand, its simulated stand-in, and plain simulation."""

from __future__ import annotations

from collections.abc import Callable

from rxr_bench import hookimpl
from rxr_bench.specs import HardwareTargetSpec, Option

SIM2REAL_OPTIONS = (
    Option("latency", float, 0.05, "actuation latency (s), paper: 0.05"),
    Option("velocity_limit", float, 0.6, "joint velocity limit (rad/s; 0 = none), paper: 0.6"),
    Option("torque_limit", float, 0.5, "joint torque limit (N·m; 0 = the hand's), paper: 0.5"),
    Option("touch_threshold", float, 1.0, "touch ignored below this force (N), paper: 1"),
    Option("joint_offset", float, 0.1, "joint origin error drawn from +-this (rad), paper: 0.1"),
    Option("friction_range", float, 0.4, "friction scaled by U(1-r, 1+r) per trial"),
    Option("perturbation_force", float, 1.0, "random push on the object (N), paper: 1"),
    Option("perturbation_prob", float, 0.1, "chance of a push in each control period"),
    Option("seed", int, 0, "seed of the per-trial random draws"),
)

DYNAMIXEL_OPTIONS = (
    Option("port", str, "", "serial port of the servo bus, e.g. /dev/ttyUSB0 (required)"),
    Option("baudrate", int, 1_000_000, "bus baud rate"),
    Option("joint_map", str, "joint_map.toml", "joint map file (docs/hardware/)"),
    Option("velocity_limit", float, 0.6, "largest joint speed commanded (rad/s), paper: 0.6"),
    Option("homing_speed", float, 0.3, "joint speed while homing to the start grasp (rad/s)"),
    Option("touch", str, "none", "touch source: none, or a module:attribute factory"),
    Option("tracker", str, "operator", "revolution counter: operator, or module:attribute"),
)


@hookimpl
def register_hardware_targets(register: Callable[[HardwareTargetSpec], None]) -> None:
    register(
        HardwareTargetSpec(
            name="sim",
            description="Plain simulation through the hardware loop: no sim-to-real limits",
            factory="rxr_bench_plugins.hardware.sim2real:plain_sim",
        )
    )
    register(
        HardwareTargetSpec(
            name="sim2real",
            description="Simulated stand-in with the real hand's latency, speed and torque limits",
            factory="rxr_bench_plugins.hardware.sim2real:sim2real",
            options=SIM2REAL_OPTIONS,
        )
    )
    register(
        HardwareTargetSpec(
            name="dynamixel",
            description="The real hand: 15 Dynamixel XM430 servos over protocol 2.0",
            factory="rxr_bench_plugins.hardware.dynamixel:dynamixel",
            options=DYNAMIXEL_OPTIONS,
        )
    )

"""Built-in hardware targets: a simulated stand-in for the real hand, and the real hand."""

from __future__ import annotations

from collections.abc import Callable

from rxr_bench import hookimpl
from rxr_bench.specs import HardwareTargetSpec


@hookimpl
def register_hardware_targets(register: Callable[[HardwareTargetSpec], None]) -> None:
    register(
        HardwareTargetSpec(
            name="sim2real",
            description="Simulated stand-in with the real hand's latency, speed and torque limits",
            factory=None,
        )
    )
    register(
        HardwareTargetSpec(
            name="dynamixel",
            description="The real hand: 15 Dynamixel XM430 servos over protocol 2.0",
            factory=None,
        )
    )

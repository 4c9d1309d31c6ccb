"""The real hand on Dynamixel XM430 servos: the target, its bus, servo settings, the joint map,
the operator's keys, the set-up commands and a bus emulator to test them all against.

``dynamixel`` is the hardware target's factory (loaded only when the target is used, so
``dynamixel-sdk`` stays optional)."""

from __future__ import annotations

from typing import Any


def dynamixel(context: Any, **options: Any) -> Any:
    from rxr_bench_plugins.hardware.dynamixel.target import DynamixelHand

    return DynamixelHand(context, **options)


def hardware_commands(argv: list[str], prog: str) -> int:
    from rxr_bench_plugins.hardware.dynamixel.setup_commands import main

    return main(argv, prog)

"""Built-in physics backends: MuJoCo and PyBullet."""

from __future__ import annotations

from collections.abc import Callable

from rxr_bench import hookimpl
from rxr_bench.specs import SimulatorSpec


@hookimpl
def register_simulators(register: Callable[[SimulatorSpec], None]) -> None:
    register(
        SimulatorSpec(
            name="mujoco",
            description="MuJoCo backend: exact state get/set, batched steps via mujoco.rollout",
            factory=None,
        )
    )
    register(
        SimulatorSpec(
            name="pybullet",
            description="PyBullet backend: one client per worker, exact state restore",
            factory=None,
        )
    )

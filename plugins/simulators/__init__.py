"""Built-in physics backends: MuJoCo and PyBullet."""

from __future__ import annotations

from collections.abc import Callable

from rxr_bench import hookimpl
from rxr_bench.specs import Option, SimulatorSpec


@hookimpl
def register_simulators(register: Callable[[SimulatorSpec], None]) -> None:
    register(
        SimulatorSpec(
            name="mujoco",
            description="MuJoCo backend: exact state get/set, batched steps via mujoco.rollout",
            factory="rxr_bench_plugins.simulators.mujoco_backend:MujocoSimulator",
            options=(Option("nthread", int, 2, "threads of the rollout pool (0 = caller's)"),),
        )
    )
    register(
        SimulatorSpec(
            name="pybullet",
            description="PyBullet backend: one client per worker, exact state restore",
            factory="rxr_bench_plugins.simulators.pybullet_backend:PybulletSimulator",
            options=(Option("nworkers", int, 0, "worker processes, one client each (0 = inline)"),),
        )
    )

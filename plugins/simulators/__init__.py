"""Built-in physics backends: MuJoCo, MuJoCo Warp (GPU; the ``gpu`` extra) and PyBullet."""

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
            name="mujoco_warp",
            description="MuJoCo Warp backend: the same MJCF batched on a GPU (or Warp's CPU)",
            factory="rxr_bench_plugins.simulators.mujoco_warp_backend:MujocoWarpSimulator",
            options=(
                Option("device", str, "auto", "Warp device: auto (a GPU if any), cpu, cuda:N"),
                Option("nconmax", int, 32, "contacts allocated per world"),
                Option("njmax", int, 128, "constraint rows allocated per world"),
            ),
            requires=("warp", "mujoco_warp"),
            extra="rxr-bench[gpu]",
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

"""Built-in tasks: finger-gaiting, go-to-root and arbitrary reorientation (paper sec. 5.1).

One module each; the factory of each is its :class:`rxr_bench.task.Task` subclass.
"""

from __future__ import annotations

from collections.abc import Callable

from rxr_bench import hookimpl
from rxr_bench.specs import Option, TaskSpec


@hookimpl
def register_tasks(register: Callable[[TaskSpec], None]) -> None:
    register(
        TaskSpec(
            name="gait",
            description="Finger-gaiting: rotate the object about the hand's z axis",
            factory="rxr_bench_plugins.tasks.gait:Gait",
            version="4",
            options=(
                Option("target_speed", float, 0.0, "rad/s the reward tracks (0 = maximise)"),
                Option("transfer", bool, False, "train with the real hand's limits (curriculum)"),
                Option("setpoints", bool, False, "observe the absolute joint setpoints too"),
            ),
        )
    )
    register(
        TaskSpec(
            name="g2r",
            description="Go-to-root: reorient the object to the tree's root orientation",
            factory="rxr_bench_plugins.tasks.g2r:GoToRoot",
            goal_conditioned=True,
        )
    )
    register(
        TaskSpec(
            name="reorient",
            description="Arbitrary reorientation to a goal orientation given at reset",
            factory="rxr_bench_plugins.tasks.reorient:Reorient",
            goal_conditioned=True,
        )
    )

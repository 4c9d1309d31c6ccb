"""Hook specifications: one ``register_*`` hook per kind of component.

A plugin implements any of these with :data:`hookimpl` and calls ``register(spec)`` once per
component, in the style of ``llm``'s ``register_models``::

    from rxr_bench import hookimpl
    from rxr_bench.specs import ResetSourceSpec

    @hookimpl
    def register_reset_sources(register):
        register(ResetSourceSpec(name="mine", description="...", factory="my_pkg.resets:Mine"))

``register`` checks the spec's type, so a simulator cannot be registered as a task.
"""

from __future__ import annotations

from collections.abc import Callable

import pluggy

from rxr_bench.specs import (
    HardwareTargetSpec,
    MethodSpec,
    ObjectSpec,
    PretrainingSpec,
    ProtocolSpec,
    ResetSourceSpec,
    SimulatorSpec,
    TaskSpec,
)

PROJECT_NAME = "rxr_bench"
"""The pluggy project name, which is also the entry-point group plugins are found under."""

hookspec = pluggy.HookspecMarker(PROJECT_NAME)
hookimpl = pluggy.HookimplMarker(PROJECT_NAME)


@hookspec
def register_simulators(register: Callable[[SimulatorSpec], None]) -> None:
    """Register physics backends (MuJoCo, PyBullet, ...)."""


@hookspec
def register_reset_sources(register: Callable[[ResetSourceSpec], None]) -> None:
    """Register reset sources (rxr_tree, sgs, er, fi, gc, ...)."""


@hookspec
def register_pretraining(register: Callable[[PretrainingSpec], None]) -> None:
    """Register pretraining schemes (ipt, ...)."""


@hookspec
def register_hardware_targets(register: Callable[[HardwareTargetSpec], None]) -> None:
    """Register hardware targets (a real hand, a simulated stand-in, ...)."""


@hookspec
def register_tasks(register: Callable[[TaskSpec], None]) -> None:
    """Register tasks (gait, g2r, reorient, ...)."""


@hookspec
def register_objects(register: Callable[[ObjectSpec], None]) -> None:
    """Register manipulated objects (sphere, cube, ..., U)."""


@hookspec
def register_methods(register: Callable[[MethodSpec], None]) -> None:
    """Register methods: named combinations of a reset source and a pretraining scheme."""


@hookspec
def register_protocols(register: Callable[[ProtocolSpec], None]) -> None:
    """Register evaluation protocols (returns, success_rate, revolutions, ...)."""


HOOK_KINDS: dict[str, str] = {
    "register_simulators": "simulator",
    "register_reset_sources": "reset_source",
    "register_pretraining": "pretraining",
    "register_hardware_targets": "hardware_target",
    "register_tasks": "task",
    "register_objects": "object",
    "register_methods": "method",
    "register_protocols": "protocol",
}
"""Hook name -> kind key of :data:`rxr_bench.specs.SPEC_TYPES`."""

from __future__ import annotations

import pytest

from rxr_bench.errors import PluginError, UsageError
from rxr_bench.registry import PluginOrigin, Registry
from rxr_bench.resolve import RunRequest, resolve_run
from rxr_bench.specs import MethodSpec, ObjectSpec, ResetSourceSpec, SimulatorSpec, TaskSpec

ORIGIN = PluginOrigin("pkg", "1.0", "pkg.mod", "pkg")


def _registry(method: MethodSpec) -> Registry:
    registry = Registry()
    for spec in (
        method,
        ResetSourceSpec(name="fi", description="x", factory="builtins:dict", tasks=("gait",)),
        TaskSpec(name="gait", description="x", factory="builtins:dict"),
        TaskSpec(name="g2r", description="x", factory="builtins:dict"),
        ObjectSpec(name="cube", description="x", factory="builtins:dict", category="easy"),
        SimulatorSpec(name="mujoco", description="x", factory=None),
    ):
        registry.add(spec, ORIGIN)
    return registry


def test_a_method_naming_an_unregistered_component_is_that_plugins_fault() -> None:
    registry = _registry(MethodSpec(name="m", description="x", reset_source="fi", pretraining="bc"))
    with pytest.raises(PluginError, match=r"method 'm' from pkg 1.0 \(pkg.mod\) is broken"):
        resolve_run(registry, RunRequest(method="m", task="gait", object="cube"))


def test_task_outside_the_reset_sources_tasks_is_refused() -> None:
    registry = _registry(MethodSpec(name="m", description="x", reset_source="fi"))
    with pytest.raises(UsageError, match="serves only gait"):
        resolve_run(registry, RunRequest(method="m", task="g2r", object="cube"))


def test_not_built_lists_only_what_is_missing() -> None:
    registry = _registry(MethodSpec(name="m", description="x", reset_source="fi"))
    resolved = resolve_run(registry, RunRequest(method="m", task="gait", object="cube"))
    assert resolved.not_built() == ["simulator 'mujoco'"]
    assert set(resolved.components()) == {"method", "reset_source", "task", "object", "simulator"}

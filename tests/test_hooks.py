"""One test per hook spec: each hook's registrations reach the registry under its kind.

``test_every_hookspec_has_a_test`` keeps this file complete, as datasette does for its hooks.
"""

from __future__ import annotations

import inspect
import sys

from rxr_bench import hookimpl, hookspecs
from rxr_bench.plugins import build_registry
from rxr_bench.registry import Registry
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
from tests.conftest import plugin_module


def _load(hook_name: str, spec: object) -> Registry:
    def hook(register):
        register(spec)

    hook.__name__ = hook_name
    registry = build_registry(
        [], modules=[plugin_module("hooktest", **{hook_name: hookimpl(hook)})], strict=True
    )
    return registry


def test_hook_register_simulators() -> None:
    spec = SimulatorSpec(name="toy_sim", description="x", factory="math:sqrt")
    registry = _load("register_simulators", spec)
    assert registry.get("simulator", "toy_sim") is spec
    assert registry.get("simulator", "toy_sim").load_factory()(9.0) == 3.0


def test_hook_register_reset_sources() -> None:
    spec = ResetSourceSpec(name="toy_resets", description="x", factory=None, tasks=("gait",))
    assert _load("register_reset_sources", spec).get("reset_source", "toy_resets").tasks == (
        "gait",
    )


def test_hook_register_pretraining() -> None:
    spec = PretrainingSpec(name="toy_pt", description="x", factory=None, needs_tree=True)
    assert _load("register_pretraining", spec).get("pretraining", "toy_pt").needs_tree


def test_hook_register_hardware_targets() -> None:
    spec = HardwareTargetSpec(name="toy_hand", description="x", factory=None)
    assert _load("register_hardware_targets", spec).get("hardware_target", "toy_hand") is spec


def test_hook_register_tasks() -> None:
    spec = TaskSpec(name="toy_task", description="x", factory=None, goal_conditioned=True)
    assert _load("register_tasks", spec).get("task", "toy_task").goal_conditioned


def test_hook_register_objects() -> None:
    spec = ObjectSpec(name="toy_obj", description="x", factory=None, category="hard")
    assert _load("register_objects", spec).get("object", "toy_obj").category == "hard"


def test_hook_register_methods() -> None:
    spec = MethodSpec(name="toy_method", description="x", reset_source="fi", pretraining="ipt")
    got = _load("register_methods", spec).get("method", "toy_method")
    assert (got.reset_source, got.pretraining) == ("fi", "ipt")


def test_hook_register_protocols() -> None:
    spec = ProtocolSpec(name="toy_protocol", description="x", factory=None, tasks=("gait",))
    assert _load("register_protocols", spec).get("protocol", "toy_protocol").tasks == ("gait",)


def test_every_hookspec_has_a_test() -> None:
    specs = {
        name
        for name, function in inspect.getmembers(hookspecs, inspect.isfunction)
        if hasattr(function, "rxr_bench_spec")
    }
    assert specs == set(hookspecs.HOOK_KINDS)
    tests = {name for name in dir(sys.modules[__name__]) if name.startswith("test_hook_")}
    assert {f"test_hook_{name}" for name in specs} == tests

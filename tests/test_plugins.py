"""Plugin discovery and failure isolation, with real entry points and in-memory modules."""

from __future__ import annotations

import io
from importlib.metadata import EntryPoint, entry_points

import pytest

from rxr_bench import hookimpl
from rxr_bench.errors import DuplicateComponentError, PluginError
from rxr_bench.plugins import ENTRY_POINT_GROUP, build_registry
from rxr_bench.specs import ResetSourceSpec, SimulatorSpec, TaskSpec
from tests.conftest import plugin_module

BUILTIN_NAMES = {
    "simulator": ["mujoco", "mujoco_warp", "pybullet"],
    "reset_source": ["er", "fi", "gc", "rxr_tree", "sgs"],
    "pretraining": ["ipt"],
    "hardware_target": ["dynamixel", "sim", "sim2real"],
    "task": ["g2r", "gait", "reorient"],
    "object": ["L", "U", "cube", "cuboid", "cuboid_long", "cylinder", "sphere"],
    "method": ["er", "fi", "fi_ipt", "gc", "hold", "random", "rxr", "rxr_ipt", "sgs"],
    "protocol": ["returns", "revolutions", "success_rate"],
}


def test_builtins_load_through_the_public_entry_point_group() -> None:
    eps = [ep for ep in entry_points(group=ENTRY_POINT_GROUP) if ep.dist.name == "rxr-bench"]
    assert {ep.value.split(".")[0] for ep in eps} == {"rxr_bench_plugins"}
    registry = build_registry(eps, strict=True)
    for kind, names in BUILTIN_NAMES.items():
        assert registry.names(kind) == names, kind
        for entry in registry.entries(kind):
            assert entry.origin.distribution == "rxr-bench"
    assert all(status.status == "loaded" for status in registry.plugins)


def test_core_imports_no_builtin_plugin_or_physics_engine() -> None:
    import subprocess
    import sys

    code = (
        "import sys, rxr_bench.cli, rxr_bench.plugins, rxr_bench.resolve;"
        "bad = [m for m in sys.modules if m.split('.')[0] in "
        "('rxr_bench_plugins', 'mujoco', 'pybullet', 'torch')];"
        "print(bad); sys.exit(1 if bad else 0)"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


def _good_plugin():
    @hookimpl
    def register_simulators(register):
        register(SimulatorSpec(name="good_sim", description="works", factory=None))

    return plugin_module("good", register_simulators=register_simulators)


def test_a_plugin_that_fails_to_import_is_reported_once_and_others_still_work() -> None:
    broken = EntryPoint(name="broken", value="no_such_module_xyz", group=ENTRY_POINT_GROUP)
    stderr = io.StringIO()
    registry = build_registry([broken], modules=[_good_plugin()], strict=False, stderr=stderr)
    assert registry.names("simulator") == ["good_sim"]
    failed = registry.failed_plugins()
    assert len(failed) == 1
    assert failed[0].origin.module == "no_such_module_xyz"
    assert "ModuleNotFoundError" in failed[0].error
    assert len(stderr.getvalue().splitlines()) == 1


def test_strict_mode_turns_a_broken_plugin_into_an_error() -> None:
    broken = EntryPoint(name="broken", value="no_such_module_xyz", group=ENTRY_POINT_GROUP)
    with pytest.raises(PluginError, match=r"no_such_module_xyz.*RXR_BENCH_STRICT_PLUGINS=1"):
        build_registry([broken], modules=[_good_plugin()], strict=True)


def test_strict_mode_is_read_from_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    broken = EntryPoint(name="broken", value="no_such_module_xyz", group=ENTRY_POINT_GROUP)
    monkeypatch.setenv("RXR_BENCH_STRICT_PLUGINS", "1")
    with pytest.raises(PluginError):
        build_registry([broken])


def test_a_plugin_that_raises_in_a_hook_loses_all_its_components_only() -> None:
    @hookimpl
    def register_tasks(register):
        register(
            TaskSpec(name="half_done", description="registered before the crash", factory=None)
        )

    @hookimpl
    def register_simulators(register):
        raise RuntimeError("simulator licence not found")

    flaky = plugin_module(
        "flaky", register_tasks=register_tasks, register_simulators=register_simulators
    )
    stderr = io.StringIO()
    registry = build_registry([], modules=[flaky, _good_plugin()], strict=False, stderr=stderr)
    assert registry.names("task") == []
    assert registry.names("simulator") == ["good_sim"]
    (failed,) = registry.failed_plugins()
    assert (
        failed.error == "raised in register_simulators: RuntimeError: simulator licence not found"
    )
    assert "flaky-dist 9.9" in stderr.getvalue()


def test_registering_the_wrong_spec_type_fails_that_plugin() -> None:
    @hookimpl
    def register_tasks(register):
        register(SimulatorSpec(name="oops", description="wrong kind", factory=None))

    registry = build_registry(
        [], modules=[plugin_module("wrong", register_tasks=register_tasks)], stderr=io.StringIO()
    )
    (failed,) = registry.failed_plugins()
    assert "register_tasks got SimulatorSpec; expected TaskSpec" in failed.error


def test_a_misspelt_hook_is_rejected_with_a_suggestion() -> None:
    @hookimpl
    def register_simulator(register):  # missing the final "s"
        pass

    registry = build_registry(
        [],
        modules=[plugin_module("typo", register_simulator=register_simulator)],
        stderr=io.StringIO(),
    )
    (failed,) = registry.failed_plugins()
    assert "unknown hook 'register_simulator'; did you mean 'register_simulators'?" in failed.error


def test_a_name_clash_between_plugins_names_both() -> None:
    def make(name: str):
        @hookimpl
        def register_reset_sources(register):
            register(ResetSourceSpec(name="sgs", description=f"from {name}", factory=None))

        return plugin_module(name, register_reset_sources=register_reset_sources)

    with pytest.raises(DuplicateComponentError) as info:
        build_registry([], modules=[make("first"), make("second")])
    assert "first-dist 9.9 (first)" in str(info.value)
    assert "second-dist 9.9 (second)" in str(info.value)


def test_a_hook_may_omit_the_register_argument() -> None:
    calls = []

    @hookimpl
    def register_objects():
        calls.append(True)

    registry = build_registry(
        [], modules=[plugin_module("quiet", register_objects=register_objects)]
    )
    assert calls == [True]
    assert registry.failed_plugins() == []

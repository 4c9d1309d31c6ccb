from __future__ import annotations

import pytest

from rxr_bench.errors import DuplicateComponentError, UnknownComponentError
from rxr_bench.registry import PluginOrigin, Registry, unknown_name_message
from rxr_bench.specs import ResetSourceSpec

ORIGIN_A = PluginOrigin("pkg-a", "1.0", "pkg_a.plugin", "a")
ORIGIN_B = PluginOrigin("pkg-b", "0.2", "pkg_b.plugin", "b")


def _registry_with(*names: str) -> Registry:
    registry = Registry()
    for name in names:
        registry.add(ResetSourceSpec(name=name, description="x", factory=None), ORIGIN_A)
    return registry


def test_unknown_name_gets_did_you_mean_and_the_valid_names() -> None:
    registry = _registry_with("rxr_tree", "sgs", "er", "fi", "gc")
    with pytest.raises(UnknownComponentError) as info:
        registry.get("reset_source", "sgz")
    assert str(info.value) == (
        "unknown reset source 'sgz'; did you mean 'sgs'? valid: er, fi, gc, rxr_tree, sgs"
    )
    assert info.value.exit_code == 2


def test_suggestion_is_case_insensitive_and_absent_when_nothing_is_close() -> None:
    assert "did you mean 'U'?" in unknown_name_message("object", "u", ["L", "U", "cube"])
    message = unknown_name_message("object", "teapot", ["L", "U", "cube"])
    assert message == "unknown object 'teapot'; valid: L, U, cube"


def test_duplicate_name_names_both_plugins() -> None:
    registry = Registry()
    registry.add(ResetSourceSpec(name="mine", description="x", factory=None), ORIGIN_A)
    with pytest.raises(DuplicateComponentError) as info:
        registry.add(ResetSourceSpec(name="mine", description="y", factory=None), ORIGIN_B)
    message = str(info.value)
    assert "pkg-a 1.0 (pkg_a.plugin)" in message
    assert "pkg-b 0.2 (pkg_b.plugin)" in message


def test_same_name_in_different_kinds_is_allowed() -> None:
    from rxr_bench.specs import MethodSpec

    registry = _registry_with("sgs")
    registry.add(MethodSpec(name="sgs", description="x", reset_source="sgs"), ORIGIN_A)
    assert registry.get("method", "sgs").kind == "method"
    assert registry.get("reset_source", "sgs").kind == "reset source"

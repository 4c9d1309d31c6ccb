from __future__ import annotations

import pytest

from rxr_bench.errors import NotBuiltError, PluginError
from rxr_bench.specs import MethodSpec, ObjectSpec, Option, ResetSourceSpec, SimulatorSpec


def test_option_parses_each_type_and_rejects_bad_values() -> None:
    assert Option("k", int, 16, "K_max").parse("4") == 4
    assert Option("alpha", float, 0.15, "noise").parse("0.3") == pytest.approx(0.3)
    assert Option("strict", bool, False, "stricter check").parse("yes") is True
    assert Option("strict", bool, False, "stricter check").parse("off") is False
    with pytest.raises(ValueError, match="option 'k' expects int, got 'four'"):
        Option("k", int, 16, "K_max").parse("four")
    with pytest.raises(ValueError, match="valid: up, down"):
        Option("palm", str, "down", "palm orientation", choices=("up", "down")).parse("left")


def test_option_rejects_unsupported_type_and_default_outside_choices() -> None:
    with pytest.raises(PluginError, match="valid: bool, int, float, str"):
        Option("x", list, [], "a list")
    with pytest.raises(PluginError, match="default 'sideways' not in"):
        Option("palm", str, "sideways", "palm", choices=("up", "down"))


@pytest.mark.parametrize("bad", ["", "1abc", "has space", "dash-name"])
def test_spec_names_must_be_identifiers(bad: str) -> None:
    with pytest.raises(PluginError, match="must match"):
        SimulatorSpec(name=bad, description="x", factory=None)


def test_spec_needs_one_line_description_and_well_formed_lazy_factory() -> None:
    with pytest.raises(PluginError, match="one-line description"):
        SimulatorSpec(name="sim", description="two\nlines", factory=None)
    with pytest.raises(PluginError, match="must be 'module:attribute'"):
        SimulatorSpec(name="sim", description="ok", factory="just_a_module")


def test_duplicate_option_names_are_rejected() -> None:
    options = (Option("a", int, 1, "a"), Option("a", int, 2, "again"))
    with pytest.raises(PluginError, match="declares an option twice"):
        SimulatorSpec(name="sim", description="ok", factory=None, options=options)


def test_object_category_is_checked() -> None:
    with pytest.raises(PluginError, match="valid: easy, medium, hard"):
        ObjectSpec(name="blob", description="x", factory=None, category="impossible")


def test_lazy_factory_imports_on_first_use() -> None:
    spec = ResetSourceSpec(name="r", description="x", factory="collections:OrderedDict")
    import collections

    assert spec.load_factory() is collections.OrderedDict
    missing = ResetSourceSpec(name="r", description="x", factory="collections:NoSuchThing")
    with pytest.raises(PluginError, match="does not exist"):
        missing.load_factory()


def test_unbuilt_component_fails_clearly() -> None:
    spec = SimulatorSpec(name="future", description="x", factory=None)
    assert not spec.built
    with pytest.raises(NotBuiltError, match="simulator 'future' is registered but not built yet"):
        spec.load_factory()


def test_method_is_built_by_composition_and_options_have_defaults() -> None:
    method = MethodSpec(name="m", description="x", reset_source="fi")
    assert method.built
    spec = SimulatorSpec(
        name="s", description="x", factory=None, options=(Option("dt", float, 0.002, "step"),)
    )
    assert spec.defaults() == {"dt": 0.002}
    with pytest.raises(KeyError, match="valid: dt"):
        spec.option("gravity")

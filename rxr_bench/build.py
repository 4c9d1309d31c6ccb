"""Constructing components from the registry: objects and simulators by name."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from rxr_bench.errors import PluginError, UsageError
from rxr_bench.geometry import ObjectGeometry
from rxr_bench.registry import Registry
from rxr_bench.simulator import PhysicsParams, Simulator
from rxr_bench.specs import ComponentSpec


def load_object(registry: Registry, name: str) -> ObjectGeometry:
    spec = registry.get("object", name)
    geometry = spec.load_factory()()
    if not isinstance(geometry, ObjectGeometry):
        raise PluginError(
            f"object '{name}': factory returned {type(geometry).__name__}, not ObjectGeometry"
        )
    return geometry


def parse_options(spec: ComponentSpec, pairs: list[str]) -> dict[str, Any]:
    """``["nthread=4", ...]`` into typed option values, defaults filled in."""
    values = spec.defaults()
    for pair in pairs:
        key, sep, text = pair.partition("=")
        if not sep:
            raise UsageError(f"option {pair!r} must be KEY=VALUE")
        try:
            values[key] = spec.option(key).parse(text)
        except (KeyError, ValueError) as exc:
            raise UsageError(str(exc).strip("'\"")) from None
    return values


def build_simulator(
    registry: Registry,
    simulator: str,
    object_name: str,
    params: PhysicsParams | None = None,
    options: Mapping[str, Any] | None = None,
) -> Simulator:
    spec = registry.get("simulator", simulator)
    geometry = load_object(registry, object_name)
    values = spec.defaults()
    values.update(options or {})
    sim = spec.load_factory()(geometry, params=params, **values)
    if not isinstance(sim, Simulator):
        raise PluginError(f"simulator '{simulator}': factory returned {type(sim).__name__}")
    return sim

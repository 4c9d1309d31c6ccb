"""A planted failure: a method whose reset source raises when a run builds it."""

from __future__ import annotations

from collections.abc import Callable

from rxr_bench import hookimpl
from rxr_bench.specs import MethodSpec, ResetSourceSpec


def crash(*args: object, **kwargs: object) -> None:
    raise RuntimeError("planted crash in the crashing plugin's reset source")


@hookimpl
def register_reset_sources(register: Callable[[ResetSourceSpec], None]) -> None:
    register(ResetSourceSpec(name="crash_resets", description="Raises when built", factory=crash))


@hookimpl
def register_methods(register: Callable[[MethodSpec], None]) -> None:
    register(MethodSpec(name="crashing", description="Crashes", reset_source="crash_resets"))

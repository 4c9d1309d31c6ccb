"""A minimal third-party plugin: a reset source, and a method that uses it."""

from __future__ import annotations

from collections.abc import Callable

from rxr_bench import hookimpl
from rxr_bench.specs import MethodSpec, Option, ResetSourceSpec


@hookimpl
def register_reset_sources(register: Callable[[ResetSourceSpec], None]) -> None:
    register(
        ResetSourceSpec(
            name="jittered_fi",
            description="The fixed initial grasp with its joints jittered by Gaussian noise",
            # A lazy reference: the module is imported only when the source is used.
            factory="rxr_bench_example_plugin.resets:JitteredFixedInit",
            options=(Option("sigma", float, 0.05, "joint noise standard deviation (rad)"),),
            tasks=("gait",),
        )
    )


@hookimpl
def register_methods(register: Callable[[MethodSpec], None]) -> None:
    register(
        MethodSpec(
            name="jittered",
            description="Jittered fixed initialisation, no pretraining",
            reset_source="jittered_fi",
        )
    )

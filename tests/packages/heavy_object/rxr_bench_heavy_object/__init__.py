"""A 5 cm cube of 20,000 kg/m³ (2.5 kg): far beyond what 0.5 N·m servos hold palm down."""

from __future__ import annotations

from collections.abc import Callable

from rxr_bench import hookimpl
from rxr_bench.geometry import Box, ObjectGeometry, centred
from rxr_bench.specs import ObjectSpec


def lead_cube() -> ObjectGeometry:
    return centred("lead_cube", (Box((0.025, 0.025, 0.025)),), 20_000.0)


@hookimpl
def register_objects(register: Callable[[ObjectSpec], None]) -> None:
    register(
        ObjectSpec(
            name="lead_cube",
            description="A cube forty times denser than the benchmark's objects",
            category="easy",
            factory="rxr_bench_heavy_object:lead_cube",
        )
    )

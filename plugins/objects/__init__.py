"""Built-in objects: easy (sphere, cube, cylinder), medium (cuboids), hard (L, U)."""

from __future__ import annotations

from collections.abc import Callable

from rxr_bench import hookimpl
from rxr_bench.specs import ObjectSpec

_OBJECTS = (
    ("sphere", "easy", "Sphere"),
    ("cube", "easy", "Cube"),
    ("cylinder", "easy", "Cylinder"),
    ("cuboid", "medium", "Cuboid with an elongated aspect ratio"),
    ("cuboid_long", "medium", "Cuboid with a more elongated aspect ratio"),
    ("L", "hard", "Concave L-shape built from boxes"),
    ("U", "hard", "Concave U-shape built from boxes"),
)


@hookimpl
def register_objects(register: Callable[[ObjectSpec], None]) -> None:
    for name, category, description in _OBJECTS:
        register(ObjectSpec(name=name, description=description, category=category, factory=None))

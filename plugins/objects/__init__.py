"""Built-in objects: easy (sphere, cube, cylinder), medium (cuboids), hard (L, U).

The factory of each returns its :class:`rxr_bench.geometry.ObjectGeometry`.
"""

from __future__ import annotations

from collections.abc import Callable

from rxr_bench import hookimpl
from rxr_bench.specs import ObjectSpec

_OBJECTS = (
    ("sphere", "easy", "Sphere, 6 cm across", "sphere"),
    ("cube", "easy", "Cube, 5 cm side", "cube"),
    ("cylinder", "easy", "Cylinder, 5 cm across and 6 cm tall, axis along z", "cylinder"),
    ("cuboid", "medium", "Cuboid 4 x 7 x 4 cm (aspect 1.75)", "cuboid"),
    ("cuboid_long", "medium", "Cuboid 3.5 x 10 x 3.5 cm (aspect 2.9)", "cuboid_long"),
    ("L", "hard", "Concave L-shape from two 2.5 cm bars, 7 x 7 cm", "l_shape"),
    ("U", "hard", "Concave U-shape from three 2.5 cm bars, 7 x 7 cm", "u_shape"),
)


@hookimpl
def register_objects(register: Callable[[ObjectSpec], None]) -> None:
    for name, category, description, function in _OBJECTS:
        register(
            ObjectSpec(
                name=name,
                description=description,
                category=category,
                factory=f"rxr_bench_plugins.objects.shapes:{function}",
            )
        )

"""The seven benchmark objects (paper Fig. "object set"), built from primitives.

Sizes are chosen for the hand in :mod:`rxr_bench.hand` (fingertips on a 6.5 cm circle): every
object spans 5–10 cm, so five fingertips can surround it in a precision grasp. The concave
L and U are unions of non-overlapping boxes 2.5 cm thick. All share one density, 500 kg/m³
(3D-printed PLA at about 40% infill), so masses are 30–70 g, well within what 0.5 N·m
servos hold palm down. Changing a shape changes the benchmark: bump its version.
"""

from __future__ import annotations

from rxr_bench.geometry import Box, Cylinder, ObjectGeometry, Sphere, centred

DENSITY = 500.0
THICK = 0.0125  # half-thickness of the L and U bars (2.5 cm bars)


def sphere() -> ObjectGeometry:
    return centred("sphere", (Sphere(0.03),), DENSITY)


def cube() -> ObjectGeometry:
    return centred("cube", (Box((0.025, 0.025, 0.025)),), DENSITY)


def cylinder() -> ObjectGeometry:
    """Axis along z, the gaiting axis: 5 cm across, 6 cm tall."""
    return centred("cylinder", (Cylinder(0.025, 0.03),), DENSITY)


def cuboid() -> ObjectGeometry:
    """4 x 7 x 4 cm: aspect ratio 1.75 in the grasp plane."""
    return centred("cuboid", (Box((0.02, 0.035, 0.02)),), DENSITY)


def cuboid_long() -> ObjectGeometry:
    """3.5 x 10 x 3.5 cm: aspect ratio 2.9 in the grasp plane."""
    return centred("cuboid_long", (Box((0.0175, 0.05, 0.0175)),), DENSITY)


def l_shape() -> ObjectGeometry:
    """Two 2.5 cm bars, 7 cm and 7 cm long overall, meeting at a right angle."""
    return centred(
        "L",
        (
            Box((0.035, THICK, THICK), (0.0, 0.0, 0.0)),
            Box((THICK, 0.0225, THICK), (-0.035 + THICK, THICK + 0.0225, 0.0)),
        ),
        DENSITY,
    )


def u_shape() -> ObjectGeometry:
    """A 7 cm base bar with two 4.5 cm arms: 7 x 7 cm overall, a 2 cm wide notch."""
    return centred(
        "U",
        (
            Box((0.035, THICK, THICK), (0.0, 0.0, 0.0)),
            Box((THICK, 0.0225, THICK), (-0.035 + THICK, THICK + 0.0225, 0.0)),
            Box((THICK, 0.0225, THICK), (0.035 - THICK, THICK + 0.0225, 0.0)),
        ),
        DENSITY,
    )

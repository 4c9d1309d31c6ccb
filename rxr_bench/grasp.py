"""The documented initial grasp of each object, designed from geometry alone.

Every backend builds its initial grasp state the same way (:class:`GraspDesign`):

1. the object is placed :data:`GRASP_DEPTH` below the palm, turned and shifted by the yaw
   (1° steps over one finger spacing) and the offset of its centre from the palm axis (5 mm
   steps within :data:`MAX_OFFSET`) that give the worst-placed fingertip the most room, so
   that every finger has a face of its own to press on, concave shapes included (the L needs
   an offset: through its centre of mass some finger always looks into the notch); ties go
   to the smallest offset, then the smallest yaw;
2. each finger starts open, its tip :data:`OPEN_CLEARANCE` outside the object's surface;
3. with gravity off, the setpoints move to a pose :data:`SQUEEZE` inside the surface, so
   each finger presses with about ``kp * SQUEEZE / link length`` of force, for
   :data:`CLOSE_TIME` seconds;
4. gravity is switched on and the hand holds for :data:`SETTLE_TIME` seconds.

The state at the end is the object's initial grasp ("fi" resets and the tree's root). A
prototype found that closing with gravity off and then switching it on held every object.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from rxr_bench.geometry import ObjectGeometry
from rxr_bench.hand import HAND, HandSpec, finger_ik

GRASP_VERSION = "1"
GRASP_DEPTH = 0.075
"""Object centre below the palm (m): the tallest object (6 cm) clears the palm by 4.5 cm."""
OPEN_CLEARANCE = 0.012
"""Fingertip clearance from the surface before closing (m)."""
SQUEEZE = 0.012
"""How far inside the surface the closing setpoint aims (m)."""
MAX_OFFSET = 0.02
"""Largest shift of the object's centre from the palm axis the grasp search considers (m)."""
OFFSET_STEP = 0.005
MIN_CONTACT_RADIUS = 0.012
"""A finger whose ray finds no surface aims no closer to the axis than this (m)."""
CLOSE_TIME = 0.4
SETTLE_TIME = 0.6
DROP_MARGIN = 0.04
"""The object counts as dropped once its centre is this far below its initial height (m)."""
PLACEMENT_SHIFT = 0.002
"""Largest placement error of a trial's object (m, along x and y; uniform): a person placing
an object into the open hand is off by a few millimetres, and 2 mm is a sixth of the
fingers' squeeze (``SQUEEZE``), so the hand still closes into the same kind of grasp."""
PLACEMENT_YAW = 0.05
"""Largest placement error of a trial's object about z (rad, ~3°; uniform): small beside
the 72° between fingers, so every finger still finds the face it was designed for."""
PLACEMENT_SEED = 60_000
"""Trial ``i``'s placement error is drawn from ``default_rng([PLACEMENT_SEED, i])``."""


@dataclass(frozen=True)
class GraspDesign:
    """The open and closing joint configurations and the object pose of a grasp."""

    object_pos: tuple[float, float, float]
    object_yaw: float
    q_open: np.ndarray
    q_close: np.ndarray

    @property
    def object_quat(self) -> tuple[float, float, float, float]:
        """(w, x, y, z) for a rotation of ``object_yaw`` about z."""
        return (math.cos(self.object_yaw / 2), 0.0, 0.0, math.sin(self.object_yaw / 2))

    @property
    def drop_height(self) -> float:
        return self.object_pos[2] - DROP_MARGIN


def ray_entries(
    geometry: ObjectGeometry, yaw: float, offset: np.ndarray, hand: HandSpec
) -> list[float]:
    """Distance from the palm axis to the surface along each finger's ray, with the object
    turned by ``yaw`` and its point ``offset`` (object frame) on the palm axis."""
    shifted = replace(geometry, parts=tuple(p.shifted(-offset) for p in geometry.parts))
    values = []
    for i in range(hand.n_fingers):
        hit = shifted.ray_entry(hand.finger_angle(i) - yaw)
        values.append(MIN_CONTACT_RADIUS if hit is None else max(hit, MIN_CONTACT_RADIUS))
    return values


@lru_cache(maxsize=64)
def best_placement(geometry: ObjectGeometry, hand: HandSpec = HAND) -> tuple[float, float, float]:
    """(yaw, offset x, offset y) maximising the smallest fingertip distance from the axis."""
    steps = round(360 / hand.n_fingers)
    n = round(MAX_OFFSET / OFFSET_STEP)
    grid = [k * OFFSET_STEP for k in range(-n, n + 1)]
    best: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    for ox in grid:
        for oy in grid:
            offset = np.array([ox, oy, 0.0])
            for degrees in range(steps):
                yaw = math.radians(degrees)
                score = (
                    round(min(ray_entries(geometry, yaw, offset, hand)), 9),
                    -round(math.hypot(ox, oy), 9),
                    -yaw,
                )
                if best is None or score > best[0]:
                    best = (score, (yaw, ox, oy))
    assert best is not None
    return best[1]


def placed(design: GraspDesign, trial: int) -> GraspDesign:
    """``design`` with trial ``trial``'s placement error: the object shifted by up to
    ``PLACEMENT_SHIFT`` and turned by up to ``PLACEMENT_YAW`` before the hand closes (as a
    person never places the object twice the same way); the fingers close as designed."""
    rng = np.random.default_rng([PLACEMENT_SEED, trial])
    dx, dy = rng.uniform(-PLACEMENT_SHIFT, PLACEMENT_SHIFT, size=2)
    dyaw = rng.uniform(-PLACEMENT_YAW, PLACEMENT_YAW)
    x, y, z = design.object_pos
    return replace(design, object_pos=(x + dx, y + dy, z), object_yaw=design.object_yaw + dyaw)


def design_grasp(geometry: ObjectGeometry, hand: HandSpec = HAND) -> GraspDesign:
    yaw, ox, oy = best_placement(geometry, hand)
    offset = np.array([ox, oy, 0.0])
    q_open = np.zeros(hand.n_joints)
    q_close = np.zeros(hand.n_joints)
    for i, entry in enumerate(ray_entries(geometry, yaw, offset, hand)):
        surface = entry + hand.tip_radius
        q_open[3 * i + 1 : 3 * i + 3] = finger_ik(surface + OPEN_CLEARANCE, GRASP_DEPTH, hand)
        q_close[3 * i + 1 : 3 * i + 3] = finger_ik(
            max(surface - SQUEEZE, hand.tip_radius), GRASP_DEPTH, hand
        )
    c, s = math.cos(yaw), math.sin(yaw)
    centre = (-(c * ox - s * oy), -(s * ox + c * oy), -GRASP_DEPTH)
    return GraspDesign(object_pos=centre, object_yaw=yaw, q_open=q_open, q_close=q_close)

"""Engine-independent object geometry: compounds of boxes, spheres and cylinders.

Objects are built from primitives (the concave L and U from boxes, never meshes), so both
engines collide them exactly and deterministically. Parts must not overlap: mass and inertia
are the sums over parts, as MuJoCo computes them from geoms. A geometry is always centred
on its centre of mass, so the object frame is the COM frame in every backend.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np


@dataclass(frozen=True)
class Box:
    half_extents: tuple[float, float, float]
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def volume(self) -> float:
        a, b, c = self.half_extents
        return 8.0 * a * b * c

    def inertia_per_mass(self) -> np.ndarray:
        a, b, c = self.half_extents
        return np.diag([b * b + c * c, a * a + c * c, a * a + b * b]) / 3.0

    def shifted(self, offset: np.ndarray) -> Box:
        return replace(self, pos=tuple(float(v) for v in np.add(self.pos, offset)))

    def ray_entry(self, direction: np.ndarray) -> float | None:
        """Distance from the origin along the horizontal ``direction`` at which a ray coming
        from far away first enters this part, or None if it misses."""
        return _slab_entry(np.asarray(self.pos), np.asarray(self.half_extents), direction)


@dataclass(frozen=True)
class Sphere:
    radius: float
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def volume(self) -> float:
        return 4.0 / 3.0 * math.pi * self.radius**3

    def inertia_per_mass(self) -> np.ndarray:
        return np.eye(3) * 0.4 * self.radius**2

    def shifted(self, offset: np.ndarray) -> Sphere:
        return replace(self, pos=tuple(float(v) for v in np.add(self.pos, offset)))

    def ray_entry(self, direction: np.ndarray) -> float | None:
        center = np.asarray(self.pos)[:2]
        along = float(center @ direction[:2])
        perp2 = float(center @ center) - along * along
        if perp2 > self.radius**2 or abs(self.pos[2]) > self.radius:
            return None
        return along + math.sqrt(self.radius**2 - perp2)


@dataclass(frozen=True)
class Cylinder:
    """A cylinder whose axis is the object's z axis."""

    radius: float
    half_height: float
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def volume(self) -> float:
        return math.pi * self.radius**2 * 2.0 * self.half_height

    def inertia_per_mass(self) -> np.ndarray:
        r2, h2 = self.radius**2, (2.0 * self.half_height) ** 2
        return np.diag([(3 * r2 + h2) / 12.0, (3 * r2 + h2) / 12.0, r2 / 2.0])

    def shifted(self, offset: np.ndarray) -> Cylinder:
        return replace(self, pos=tuple(float(v) for v in np.add(self.pos, offset)))

    def ray_entry(self, direction: np.ndarray) -> float | None:
        if abs(self.pos[2]) > self.half_height:
            return None
        return Sphere(self.radius, (self.pos[0], self.pos[1], 0.0)).ray_entry(direction)


Part = Box | Sphere | Cylinder


def _slab_entry(center: np.ndarray, half: np.ndarray, direction: np.ndarray) -> float | None:
    # Points p(t) = t * direction; the ray comes in from t = +inf, so it enters at the
    # largest t for which p(t) is inside the box.
    if abs(center[2]) > half[2]:
        return None
    t_lo, t_hi = -math.inf, math.inf
    for axis in range(2):
        d = direction[axis]
        lo, hi = center[axis] - half[axis], center[axis] + half[axis]
        if abs(d) < 1e-12:
            if not lo <= 0.0 <= hi:
                return None
            continue
        a, b = sorted((lo / d, hi / d))
        t_lo, t_hi = max(t_lo, a), min(t_hi, b)
    if t_lo > t_hi:
        return None
    return t_hi


@dataclass(frozen=True)
class ObjectGeometry:
    """An object: its parts, density, friction and version. Build with :func:`centred`."""

    name: str
    parts: tuple[Part, ...]
    density: float
    version: str = "1"
    rgba: tuple[float, float, float, float] = field(default=(0.85, 0.45, 0.15, 1.0))

    @property
    def mass(self) -> float:
        return self.density * sum(p.volume() for p in self.parts)

    def com(self) -> np.ndarray:
        masses = np.array([p.volume() for p in self.parts])
        positions = np.array([p.pos for p in self.parts])
        return masses @ positions / masses.sum()

    def inertia(self) -> np.ndarray:
        """3x3 inertia tensor about the centre of mass, in the object frame (kg·m²)."""
        com = self.com()
        total = np.zeros((3, 3))
        for part in self.parts:
            m = self.density * part.volume()
            r = np.asarray(part.pos) - com
            total += m * part.inertia_per_mass() + m * (float(r @ r) * np.eye(3) - np.outer(r, r))
        return total

    def half_height(self) -> float:
        heights = []
        for part in self.parts:
            if isinstance(part, Box):
                heights.append(abs(part.pos[2]) + part.half_extents[2])
            elif isinstance(part, Sphere):
                heights.append(abs(part.pos[2]) + part.radius)
            else:
                heights.append(abs(part.pos[2]) + part.half_height)
        return max(heights)

    def ray_entry(self, angle: float) -> float | None:
        """Distance from the z axis at which a horizontal ray coming in at ``angle`` first
        touches the object (in the plane z = 0), or None if it passes through."""
        direction = np.array([math.cos(angle), math.sin(angle), 0.0])
        hits = [h for h in (p.ray_entry(direction) for p in self.parts) if h is not None]
        return max(hits) if hits else None


def centred(
    name: str, parts: tuple[Part, ...], density: float, version: str = "1"
) -> ObjectGeometry:
    """An ObjectGeometry whose parts are shifted so the centre of mass is the origin."""
    raw = ObjectGeometry(name=name, parts=parts, density=density, version=version)
    offset = -raw.com()
    return replace(raw, parts=tuple(p.shifted(offset) for p in parts))

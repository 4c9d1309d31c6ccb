"""URDF for the hand and for an object, generated from the same definitions as the MJCF.

The hand is one fixed-base multibody whose links and joints mirror ``mjcf.py`` body for body
(knuckle, proximal, distal per finger, joints roll, flex1, flex2). The object is a free
single-link body; its inertia is written in its principal frame (the ``rpy`` of the
inertial origin), computed from the primitives by :meth:`ObjectGeometry.inertia`, which the
parity tests compare against MuJoCo's own computation from the geoms.
"""

from __future__ import annotations

import math

import numpy as np

from rxr_bench.geometry import Box, Cylinder, ObjectGeometry, Sphere
from rxr_bench.hand import HandSpec
from rxr_bench_plugins.simulators.mjcf import link_inertia


def _v(values: object) -> str:
    return " ".join(repr(float(v)) for v in np.ravel(values))


def _inertial(mass: float, diag: np.ndarray, xyz: tuple[float, ...], rpy=(0.0, 0.0, 0.0)) -> str:
    ixx, iyy, izz = (float(v) for v in diag)
    return (
        f'<inertial><origin xyz="{_v(xyz)}" rpy="{_v(rpy)}"/><mass value="{mass!r}"/>'
        f'<inertia ixx="{ixx!r}" ixy="0" ixz="0" iyy="{iyy!r}" iyz="0" izz="{izz!r}"/></inertial>'
    )


def _box(name: str, size: tuple[float, ...], xyz: tuple[float, ...]) -> str:
    return (
        f'<collision name="{name}"><origin xyz="{_v(xyz)}"/>'
        f'<geometry><box size="{_v(size)}"/></geometry></collision>'
    )


def build_hand_urdf(hand: HandSpec) -> str:
    links = ['<link name="palm">', _inertial(1.0, np.full(3, 1e-3), (0, 0, 0))]
    t = hand.palm_thickness
    links.append(
        f'<collision name="palm"><origin xyz="0 0 {t / 2!r}"/><geometry>'
        f'<cylinder radius="{hand.palm_radius!r}" length="{t!r}"/></geometry></collision></link>'
    )
    joints = []
    kn, px, ds = hand.knuckle, hand.proximal, hand.distal
    box_len = ds.length - 1.5 * hand.tip_radius
    for i in range(hand.n_fingers):
        phi = hand.finger_angle(i)
        base = (hand.base_radius * math.cos(phi), hand.base_radius * math.sin(phi), 0.0)
        chain = [
            ("knuckle", "roll", "palm", base, (0.0, 0.0, phi), "1 0 0", hand.roll_range, kn),
            ("proximal", "flex1", "knuckle", (0, 0, -kn.length), (0, 0, 0), "0 1 0",
             hand.flex1_range, px),
            ("distal", "flex2", "proximal", (0, 0, -px.length), (0, 0, 0), "0 1 0",
             hand.flex2_range, ds),
        ]  # fmt: skip
        for link, joint, parent, xyz, rpy, axis, rng, spec in chain:
            parent_name = parent if parent == "palm" else f"f{i}_{parent}"
            joints.append(
                f'<joint name="f{i}_{joint}" type="revolute"><parent link="{parent_name}"/>'
                f'<child link="f{i}_{link}"/><origin xyz="{_v(xyz)}" rpy="{_v(rpy)}"/>'
                f'<axis xyz="{axis}"/><limit lower="{rng[0]!r}" upper="{rng[1]!r}" '
                f'effort="{hand.torque_limit!r}" velocity="100"/></joint>'
            )
            body = [
                f'<link name="f{i}_{link}">',
                _inertial(
                    spec.mass, link_inertia(spec, hand.rotor_inertia), (0, 0, -spec.length / 2)
                ),
            ]
            if link == "proximal":
                body.append(
                    _box(f"f{i}_proximal", (px.width, px.width, px.length), (0, 0, -px.length / 2))
                )
            if link == "distal":
                body.append(
                    _box(f"f{i}_distal", (ds.width, ds.width, box_len), (0, 0, -box_len / 2))
                )
                body.append(
                    f'<collision name="f{i}_tip"><origin xyz="0 0 {-ds.length!r}"/>'
                    f'<geometry><sphere radius="{hand.tip_radius!r}"/></geometry></collision>'
                )
            body.append("</link>")
            links.extend(body)
    return (
        '<?xml version="1.0"?>\n<robot name="rxr_hand">\n'
        + "\n".join(links + joints)
        + "\n</robot>\n"
    )


def principal_frame(inertia: np.ndarray) -> tuple[np.ndarray, tuple[float, float, float]]:
    """Principal moments and the roll-pitch-yaw (URDF convention) of the principal axes."""
    moments, axes = np.linalg.eigh(inertia)
    if np.linalg.det(axes) < 0:
        axes[:, 0] = -axes[:, 0]
    r = axes
    pitch = math.asin(-max(-1.0, min(1.0, r[2, 0])))
    roll = math.atan2(r[2, 1], r[2, 2])
    yaw = math.atan2(r[1, 0], r[0, 0])
    return moments, (roll, pitch, yaw)


def build_object_urdf(geometry: ObjectGeometry, friction: float) -> str:
    moments, rpy = principal_frame(geometry.inertia())
    parts = []
    for k, part in enumerate(geometry.parts):
        origin = f'<origin xyz="{_v(part.pos)}"/>'
        if isinstance(part, Box):
            shape = f'<box size="{_v(2 * np.asarray(part.half_extents))}"/>'
        elif isinstance(part, Sphere):
            shape = f'<sphere radius="{part.radius!r}"/>'
        elif isinstance(part, Cylinder):
            shape = f'<cylinder radius="{part.radius!r}" length="{2 * part.half_height!r}"/>'
        else:  # pragma: no cover
            raise TypeError(part)
        parts.append(f'<collision name="part{k}">{origin}<geometry>{shape}</geometry></collision>')
    body = "\n".join(parts)
    inertial = _inertial(geometry.mass, moments, tuple(geometry.com()), rpy)
    return (
        f'<?xml version="1.0"?>\n<robot name="{geometry.name}">\n<link name="object">\n'
        f'<contact><lateral_friction value="{friction!r}"/></contact>\n'
        f"{inertial}\n{body}\n</link>\n</robot>\n"
    )

"""MJCF for the hand and an object, generated from :mod:`rxr_bench.hand` and the geometry.

The URDF of the PyBullet backend is generated from the same definitions (``urdf.py``); the
parity tests check that the two agree on kinematics, mass and inertia.

MuJoCo settings and why:
- elliptic friction cones with ``impratio`` 10: with the default pyramidal cones a prototype
  fingertip grasp crept and the U slid out; elliptic cones with impratio ~10 held;
- ``implicitfast`` integration: stable with the actuators' velocity gain at 2 ms;
- the constraint solver's warm start is not part of the exchanged state: the backend starts
  every control period from a zero warm start (see ``mujoco_backend.py``), so the state at a
  period boundary alone fixes the future bit for bit;
- hand geoms collide only with the object (contype/conaffinity), not with each other.
"""

from __future__ import annotations

import math
from xml.sax.saxutils import quoteattr

import numpy as np

from rxr_bench.geometry import Box, Cylinder, ObjectGeometry, Sphere
from rxr_bench.hand import HandSpec, LinkSpec

HAND_BITS = 'contype="1" conaffinity="2"'
OBJECT_BITS = 'contype="2" conaffinity="1"'


def _v(values: object) -> str:
    return " ".join(repr(float(v)) for v in np.ravel(values))


def link_inertia(link: LinkSpec, rotor_inertia: float) -> np.ndarray:
    """Diagonal inertia at the link's centre: a solid box along z, plus the servo's rotor
    inertia on every axis (added isotropically, so the tensor stays physical for any link)."""
    w, length, m = link.width, max(link.length, link.width), link.mass
    side = m * (w * w + length * length) / 12
    return np.array([side, side, m * w * w / 6]) + rotor_inertia


def part_geoms(geometry: ObjectGeometry, friction: float) -> list[str]:
    lines = []
    for k, part in enumerate(geometry.parts):
        name = f'name="object_part{k}"'
        common = f'{name} pos="{_v(part.pos)}" friction="{friction} 0.005 0.0001" {OBJECT_BITS}'
        common += f' density="{geometry.density}" rgba="{_v(geometry.rgba)}"'
        if isinstance(part, Box):
            lines.append(f'<geom type="box" size="{_v(part.half_extents)}" {common}/>')
        elif isinstance(part, Sphere):
            lines.append(f'<geom type="sphere" size="{part.radius!r}" {common}/>')
        elif isinstance(part, Cylinder):
            lines.append(
                f'<geom type="cylinder" size="{part.radius!r} {part.half_height!r}" {common}/>'
            )
        else:  # pragma: no cover - Part is a closed union
            raise TypeError(part)
    return lines


def finger_xml(hand: HandSpec, i: int) -> str:
    phi = hand.finger_angle(i)
    quat = f"{math.cos(phi / 2)!r} 0 0 {math.sin(phi / 2)!r}"
    base = (hand.base_radius * math.cos(phi), hand.base_radius * math.sin(phi), 0.0)
    kn, px, ds = hand.knuckle, hand.proximal, hand.distal
    mu = f'friction="{hand.friction} 0.005 0.0001"'
    ji = {
        "knuckle": link_inertia(kn, hand.rotor_inertia),
        "proximal": link_inertia(px, hand.rotor_inertia),
        "distal": link_inertia(ds, hand.rotor_inertia),
    }
    r, f1, f2 = hand.roll_range, hand.flex1_range, hand.flex2_range
    box_len = ds.length - 1.5 * hand.tip_radius
    return f"""
    <body name="f{i}_knuckle" pos="{_v(base)}" quat="{quat}">
      <joint name="f{i}_roll" axis="1 0 0" range="{r[0]!r} {r[1]!r}"/>
      <inertial pos="0 0 {-kn.length / 2!r}" mass="{kn.mass!r}" diaginertia="{_v(ji["knuckle"])}"/>
      <body name="f{i}_proximal" pos="0 0 {-kn.length!r}">
        <joint name="f{i}_flex1" axis="0 1 0" range="{f1[0]!r} {f1[1]!r}"/>
        <inertial pos="0 0 {-px.length / 2!r}" mass="{px.mass!r}" diaginertia="{_v(ji["proximal"])}"/>
        <geom name="f{i}_proximal" type="box" size="{px.width / 2!r} {px.width / 2!r} {px.length / 2!r}"
              pos="0 0 {-px.length / 2!r}" {mu} {HAND_BITS} rgba="0.3 0.3 0.35 1"/>
        <body name="f{i}_distal" pos="0 0 {-px.length!r}">
          <joint name="f{i}_flex2" axis="0 1 0" range="{f2[0]!r} {f2[1]!r}"/>
          <inertial pos="0 0 {-ds.length / 2!r}" mass="{ds.mass!r}" diaginertia="{_v(ji["distal"])}"/>
          <geom name="f{i}_distal" type="box" size="{ds.width / 2!r} {ds.width / 2!r} {box_len / 2!r}"
                pos="0 0 {-box_len / 2!r}" {mu} {HAND_BITS} rgba="0.3 0.3 0.35 1"/>
          <geom name="f{i}_tip" type="sphere" size="{hand.tip_radius!r}" pos="0 0 {-ds.length!r}"
                {mu} {HAND_BITS} rgba="0.9 0.9 0.9 1"/>
          <site name="f{i}_tip" pos="0 0 {-ds.length!r}" size="{hand.tip_radius * 1.05!r}"/>
        </body>
      </body>
    </body>"""


def build_mjcf(hand: HandSpec, geometry: ObjectGeometry, object_pos: tuple[float, ...]) -> str:
    """The complete MJCF model of the hand holding ``geometry`` (free body at ``object_pos``)."""
    fingers = "".join(finger_xml(hand, i) for i in range(hand.n_fingers))
    actuators = []
    sensors = []
    lo, hi = -hand.torque_limit, hand.torque_limit
    for i in range(hand.n_fingers):
        for joint, rng in zip(
            ("roll", "flex1", "flex2"),
            (hand.roll_range, hand.flex1_range, hand.flex2_range),
            strict=True,
        ):
            actuators.append(
                f'<position name="f{i}_{joint}" joint="f{i}_{joint}" kp="{hand.kp!r}" '
                f'kv="{hand.kd!r}" ctrlrange="{rng[0]!r} {rng[1]!r}" forcerange="{lo!r} {hi!r}"/>'
            )
    for i in range(hand.n_fingers):
        sensors.append(
            f'<contact name="f{i}_tip_force" geom1="f{i}_tip" body2="object" num="1" '
            'data="found force" reduce="netforce"/>'
        )
    for i in range(hand.n_fingers):
        for geom in ("proximal", "distal"):
            sensors.append(
                f'<contact name="f{i}_{geom}_touch" geom1="f{i}_{geom}" body2="object" '
                'num="1" data="found"/>'
            )
    sensors.append('<contact name="palm_touch" geom1="palm" body2="object" num="1" data="found"/>')
    parts = "\n      ".join(part_geoms(geometry, hand.friction))
    name = quoteattr(f"rxr_hand_{geometry.name}")
    t = hand.palm_thickness
    return f"""<mujoco model={name}>
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{hand.physics_dt!r}" integrator="implicitfast" cone="elliptic" impratio="10"
          gravity="0 0 -9.81"/>
  <visual><global offwidth="640" offheight="480"/></visual>
  <worldbody>
    <light pos="0 0 0.5" dir="0 0 -1"/>
    <geom name="palm" type="cylinder" size="{hand.palm_radius!r} {t / 2!r}" pos="0 0 {t / 2!r}"
          friction="{hand.friction} 0.005 0.0001" {HAND_BITS} rgba="0.2 0.2 0.25 1"/>{fingers}
    <body name="object" pos="{_v(object_pos)}">
      <freejoint name="object"/>
      {parts}
    </body>
  </worldbody>
  <actuator>
    {chr(10).join("    " + a for a in actuators).strip()}
  </actuator>
  <sensor>
    {chr(10).join("    " + s for s in sensors).strip()}
  </sensor>
</mujoco>
"""

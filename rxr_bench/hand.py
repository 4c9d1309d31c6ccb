"""The hand of the R×R paper, defined once: every dimension, mass, range, gain and rate.

Both simulator backends generate their models (MJCF, URDF) from :data:`HAND`, and
:func:`fingertip_positions` gives the analytic forward kinematics both are checked against.
The paper fixes the topology (five identical fingers, each a roll joint and two flexion
joints, 15 position-controlled joints, a touch-sensing fingertip on each distal link) and the
2 ms simulation step; every other number is chosen here, with its reason.

Frames. The world frame is the hand frame: z up, the palm's contact face is the plane z = 0
and faces down (-z), so the fingers hang below it and an object is held at z < 0 with no
support surface. Finger i sits at angle ``phi_i = 2*pi*i/5`` on a circle about the z axis.
In a finger's own frame (the world rotated by ``phi_i`` about z), x points radially outwards
and y tangentially. With every joint at zero a finger points straight down.

- roll joint: axis +x (radial) at the finger base; positive roll swings the finger towards +y,
  i.e. moves its tip counter-clockwise about the palm normal.
- flexion 1: axis +y, at the same point as the roll joint (a universal joint, as in the
  paper's hand, where two servos meet at the knuckle); positive flexion bends inwards.
- flexion 2: axis +y, at the end of the proximal link; positive flexion bends inwards.
- the fingertip is a sphere centred at the end of the distal link.

Changing anything here changes what the benchmark computes: bump :data:`HAND_VERSION`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

HAND_VERSION = "1"


@dataclass(frozen=True)
class LinkSpec:
    """A rigid finger link: a box from its joint along -z, and its inertial properties."""

    length: float
    """Joint-to-joint distance along the link (m)."""
    width: float
    """Side of the square cross-section of the collision box (m)."""
    mass: float
    """Mass (kg), centred halfway along the link."""


@dataclass(frozen=True)
class HandSpec:
    """All the hand's numbers. Units: m, kg, rad, s, N·m."""

    version: str = HAND_VERSION
    n_fingers: int = 5
    """Paper: five identical fingers."""
    base_radius: float = 0.065
    """Finger bases on a 6.5 cm circle: a prototype hand of these proportions held and gaited
    all seven objects palm down; it is also about the span of the paper's hand."""
    palm_radius: float = 0.08
    palm_thickness: float = 0.01
    knuckle: LinkSpec = LinkSpec(length=0.0, width=0.02, mass=0.01)
    """The link between roll and flexion-1 (zero length: the two axes meet). Its mass stands
    for the servo horn and bracket."""
    proximal: LinkSpec = LinkSpec(length=0.05, width=0.02, mass=0.08)
    """5 cm; 80 g because it carries the flexion-2 servo (a Dynamixel XM430 is 82 g)."""
    distal: LinkSpec = LinkSpec(length=0.045, width=0.012, mass=0.03)
    """4.5 cm to the fingertip centre; light: it carries only the tactile fingertip. Thinner
    than the 2.2 cm tip, so the tip, not the link, touches an object edge."""
    tip_radius: float = 0.011
    """1.1 cm fingertip sphere, the size of the optical tactile fingertips of the paper."""
    rotor_inertia: float = 2e-4
    """Reflected servo inertia (kg·m²), added to each link's inertia on every axis (a
    one-axis addition would break the triangle inequality of a thin link). It keeps an
    explicit PD loop stable at the 2 ms step in both engines (the real geared servos have
    far more); both backends model it as link inertia, identically."""
    roll_range: tuple[float, float] = (-0.6, 0.6)
    flex1_range: tuple[float, float] = (-0.6, 1.6)
    flex2_range: tuple[float, float] = (-0.2, 1.8)
    """Joint ranges: wide enough to reach across the largest object and to open clear of it,
    and no wider than a servo-driven finger can bend without links crossing the palm."""
    kp: float = 3.0
    """Position gain (N·m/rad); the prototype's value, stiff enough to hold every object."""
    kd: float = 0.05
    """Velocity gain (N·m·s/rad): about critical damping for the distal link with its rotor
    inertia, underdamped (~0.4) for the whole finger."""
    torque_limit: float = 3.0
    """Per-joint torque limit (N·m): the XM430-W210's stall torque at 12 V. The sim-to-real
    stand-in lowers it to the paper's 0.5 N·m."""
    friction: float = 1.0
    """Sliding friction coefficient of fingertips, links and objects (rubber-like tips)."""
    physics_dt: float = 0.002
    """Paper: 2 ms simulation step."""
    control_dt: float = 0.1
    """Control period (s), 10 Hz: the paper is silent; a prototype learned at 0.1 s, and it
    leaves room for the paper's 0.05 s actuation latency within one period."""
    touch_threshold: float = 0.0
    """Contact force (N) above which a fingertip reports touch; 0 = any contact. The
    sim-to-real stand-in raises it to the paper's 1 N."""

    @property
    def n_joints(self) -> int:
        return 3 * self.n_fingers

    @property
    def substeps(self) -> int:
        """Physics steps per control step."""
        return round(self.control_dt / self.physics_dt)

    @property
    def joint_ranges(self) -> np.ndarray:
        """(n_joints, 2) lower and upper limits, finger-major: roll, flex1, flex2 per finger."""
        per_finger = [self.roll_range, self.flex1_range, self.flex2_range]
        return np.array(per_finger * self.n_fingers, dtype=float)

    def clip_to_ranges(self, q: np.ndarray) -> np.ndarray:
        """Joint positions or setpoints (..., n_joints) clipped to the joint ranges."""
        ranges = self.joint_ranges
        return np.clip(q, ranges[:, 0], ranges[:, 1])

    def finger_angle(self, finger: int) -> float:
        return 2.0 * math.pi * finger / self.n_fingers

    def joint_names(self) -> list[str]:
        return [f"f{i}_{j}" for i in range(self.n_fingers) for j in ("roll", "flex1", "flex2")]


HAND = HandSpec()
"""The benchmark's hand."""


def _rot_x(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _rot_y(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def fingertip_positions(q: np.ndarray, hand: HandSpec = HAND) -> np.ndarray:
    """Analytic forward kinematics: (n_fingers, 3) fingertip sphere centres in the world."""
    frames = link_frames(q, hand)
    return np.array([position for name, position, _ in frames if name.endswith("_tip")])


def link_frames(q: np.ndarray, hand: HandSpec = HAND) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """Analytic frames of every finger link, for drawing: ``(name, position, rotation)``
    with names ``f<i>_proximal`` (at the finger base), ``f<i>_distal`` (at the elbow) and
    ``f<i>_tip`` (the fingertip centre), world frame (the palm is the world origin)."""
    q = np.asarray(q, dtype=float).reshape(hand.n_fingers, 3)
    down = np.array([0.0, 0.0, -1.0])
    frames = []
    for i, (roll, flex1, flex2) in enumerate(q):
        frame = _rot_z(hand.finger_angle(i))
        base = frame @ np.array([hand.base_radius, 0.0, 0.0])
        r1 = frame @ _rot_x(roll) @ _rot_y(flex1)
        elbow = base + r1 @ (down * (hand.knuckle.length + hand.proximal.length))
        r2 = r1 @ _rot_y(flex2)
        frames.append((f"f{i}_proximal", base, r1))
        frames.append((f"f{i}_distal", elbow, r2))
        frames.append((f"f{i}_tip", elbow + r2 @ (down * hand.distal.length), r2))
    return frames


def finger_ik(radius: float, depth: float, hand: HandSpec = HAND) -> tuple[float, float]:
    """Flexion angles placing a fingertip centre at ``radius`` from the z axis (in its own
    finger plane, roll = 0) and ``depth`` below the palm. Elbow-out solution; raises
    ValueError if unreachable."""
    l1 = hand.knuckle.length + hand.proximal.length
    l2 = hand.distal.length
    dx = hand.base_radius - radius  # inward distance the tip must travel
    dz = depth
    d2 = dx * dx + dz * dz
    cos2 = (d2 - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    if not -1.0 <= cos2 <= 1.0:
        raise ValueError(f"fingertip at radius {radius:.3f} m, depth {depth:.3f} m is unreachable")
    flex2 = math.acos(cos2)
    flex1 = math.atan2(dx, dz) - math.atan2(l2 * math.sin(flex2), l1 + l2 * math.cos(flex2))
    return flex1, flex2

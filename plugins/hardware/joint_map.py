"""The real hand's joint map: which servo drives which joint, and how.

A TOML file the user edits (``docs/hardware/joint_map.example.toml`` is a template), one
table per joint of the hand, every joint exactly once::

    [joints.f0_roll]
    id = 1            # servo ID on the bus (0..252), each used once
    offset = 0.0      # rad: servo angle (from its centre, 2048) at joint angle 0
    direction = 1     # +1 or -1: servo turns with or against the joint

so ``servo angle = offset + direction * joint angle``. It is validated completely before
the port is opened, so a map with a missing joint or a duplicate ID never moves a servo.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from rxr_bench.errors import UsageError
from rxr_bench.hand import HAND, HandSpec

MAX_SERVO_ID = 252
MAX_OFFSET = math.pi


@dataclass(frozen=True)
class JointServo:
    joint: str
    servo_id: int
    offset: float
    direction: int


@dataclass(frozen=True)
class JointMap:
    """Servos in the hand's joint order."""

    servos: tuple[JointServo, ...]

    @property
    def ids(self) -> list[int]:
        return [s.servo_id for s in self.servos]

    def servo_angles(self, q: list[float] | tuple[float, ...]) -> list[float]:
        return [s.offset + s.direction * float(v) for s, v in zip(self.servos, q, strict=True)]

    def joint_angles(self, angles: list[float]) -> list[float]:
        return [(a - s.offset) * s.direction for s, a in zip(self.servos, angles, strict=True)]


def parse_joint_map(data: dict, hand: HandSpec = HAND, source: str = "joint map") -> JointMap:
    """Validate a parsed joint map; a :class:`UsageError` names the first problem."""
    joints = data.get("joints")
    if not isinstance(joints, dict):
        raise UsageError(f"{source}: needs a [joints.NAME] table per joint")
    names = hand.joint_names()
    unknown = sorted(set(joints) - set(names))
    if unknown:
        raise UsageError(f"{source}: unknown joint {unknown[0]!r}; valid: {', '.join(names)}")
    missing = [n for n in names if n not in joints]
    if missing:
        raise UsageError(
            f"{source}: joint {missing[0]!r} is missing ({len(missing)} of {len(names)} "
            f"joints missing: {', '.join(missing)})"
        )
    servos = []
    owner: dict[int, str] = {}
    for name in names:
        entry = joints[name]
        if not isinstance(entry, dict):
            raise UsageError(f"{source}: joints.{name} must be a table with id, offset, direction")
        extra = sorted(set(entry) - {"id", "offset", "direction"})
        if extra:
            raise UsageError(
                f"{source}: joints.{name} has unknown key {extra[0]!r}; valid: id, offset, "
                "direction"
            )
        servo_id = entry.get("id")
        if not isinstance(servo_id, int) or isinstance(servo_id, bool):
            raise UsageError(f"{source}: joints.{name}.id must be an integer, got {servo_id!r}")
        if not 0 <= servo_id <= MAX_SERVO_ID:
            raise UsageError(
                f"{source}: joints.{name}.id {servo_id} out of range 0..{MAX_SERVO_ID}"
            )
        if servo_id in owner:
            raise UsageError(
                f"{source}: servo id {servo_id} is used twice, by {owner[servo_id]} and {name}"
            )
        owner[servo_id] = name
        offset = entry.get("offset", 0.0)
        if not isinstance(offset, int | float) or not math.isfinite(offset):
            raise UsageError(f"{source}: joints.{name}.offset must be a number, got {offset!r}")
        if abs(offset) > MAX_OFFSET:
            raise UsageError(f"{source}: joints.{name}.offset {offset} beyond +-pi")
        direction = entry.get("direction", 1)
        if direction not in (1, -1) or isinstance(direction, bool):
            raise UsageError(f"{source}: joints.{name}.direction must be 1 or -1")
        servos.append(JointServo(name, servo_id, float(offset), int(direction)))
    return JointMap(tuple(servos))


def load_joint_map(path: Path | str, hand: HandSpec = HAND) -> JointMap:
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise UsageError(
            f"joint map {path} does not exist; copy docs/hardware/joint_map.example.toml and "
            "edit it for your hand"
        ) from None
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"joint map {path} is not valid TOML: {exc}") from None
    return parse_joint_map(data, hand, str(path))


def example_joint_map(hand: HandSpec = HAND) -> str:
    """The template: servo IDs 1..15 in joint order, no offsets, all directions +1."""
    lines = [
        "# rxr-bench joint map: one table per joint; servo angle = offset + direction * joint",
        "# angle (rad, from the servo's centre position 2048). Edit the ids, offsets and",
        "# directions for your hand; every joint exactly once, every id at most once.",
        "",
    ]
    for i, name in enumerate(hand.joint_names(), 1):
        lines += [f"[joints.{name}]", f"id = {i}", "offset = 0.0", "direction = 1", ""]
    return "\n".join(lines)

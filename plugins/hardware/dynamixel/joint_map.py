"""The real hand's joint map: which servo drives which joint, how, and how far.

A TOML file (``docs/hardware/joint_map.example.toml`` is a template, ``rxr-bench hardware
calibrate`` writes one), one table per joint of the hand, every joint exactly once::

    [joints.f0_roll]
    id = 1                 # servo ID on the bus (0..252), each used once
    offset = 0.0           # rad: servo angle (from its centre, 2048) at joint angle 0
    direction = 1          # +1 or -1: servo turns with or against the joint
    min = -0.47            # rad, optional: this joint's range on this hand, within the
    max = 0.47             #   model's (default: the model's range)
    model = "XM430-W350"   # optional (default XM430-W350, the paper's servo)

so ``servo angle = offset + direction * joint angle``. It is validated completely before
the port is opened: a missing or unknown joint, an ID used twice, a direction other than
+-1, a range outside the model's, or a range the servo cannot reach (outside its 0..4095
steps) never moves a servo.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from rxr_bench.atomic import write_text
from rxr_bench.errors import UsageError
from rxr_bench.hand import HAND, HandSpec
from rxr_bench_plugins.hardware.dynamixel.control_table import (
    CENTRE,
    DEFAULT_MODEL,
    MAX_STEP,
    MODELS,
    STEPS_PER_RAD,
)

MAX_SERVO_ID = 252
MAX_OFFSET = math.pi
KEYS = ("id", "offset", "direction", "min", "max", "model")


@dataclass(frozen=True)
class JointServo:
    joint: str
    servo_id: int
    offset: float
    direction: int
    low: float
    """Joint angle limits on this hand (rad)."""
    high: float
    model: str = DEFAULT_MODEL

    def servo_angle(self, joint_angle: float) -> float:
        return self.offset + self.direction * float(joint_angle)

    def joint_angle(self, servo_angle: float) -> float:
        return (float(servo_angle) - self.offset) * self.direction

    def steps(self, joint_angle: float) -> int:
        """Goal position for a joint angle, within :meth:`step_limits` (an angle at an end
        of the range rounds to that end's step, never one step past it; an angle beyond the
        range clamps to its end)."""
        first, last = self.step_limits()
        return min(max(round(CENTRE + self.servo_angle(joint_angle) * STEPS_PER_RAD), first), last)

    def step_limits(self) -> tuple[int, int]:
        """(min, max) goal positions of the joint's range, rounded inwards."""
        ends = sorted(CENTRE + self.servo_angle(a) * STEPS_PER_RAD for a in (self.low, self.high))
        return math.ceil(ends[0] - 1e-6), math.floor(ends[1] + 1e-6)


@dataclass(frozen=True)
class JointMap:
    """Servos in the hand's joint order."""

    servos: tuple[JointServo, ...]

    @property
    def ids(self) -> list[int]:
        return [s.servo_id for s in self.servos]

    @property
    def names(self) -> dict[int, str]:
        return {s.servo_id: s.joint for s in self.servos}

    @property
    def ranges(self) -> list[tuple[float, float]]:
        return [(s.low, s.high) for s in self.servos]

    def servo_angles(self, q: list[float] | tuple[float, ...]) -> list[float]:
        return [s.servo_angle(v) for s, v in zip(self.servos, q, strict=True)]

    def joint_angles(self, angles: list[float]) -> list[float]:
        return [s.joint_angle(a) for s, a in zip(self.servos, angles, strict=True)]

    def to_toml(self) -> str:
        lines = [
            "# rxr-bench joint map: one table per joint; servo angle = offset + direction * joint",
            "# angle (rad, from the servo's centre position 2048); min/max: the joint's range on",
            "# this hand (rad). Every joint exactly once, every id at most once.",
            "",
        ]
        for s in self.servos:
            lines += [
                f"[joints.{s.joint}]",
                f"id = {s.servo_id}",
                f"offset = {s.offset:.4f}",
                f"direction = {s.direction}",
                f"min = {s.low:.4f}",
                f"max = {s.high:.4f}",
                f'model = "{s.model}"',
                "",
            ]
        return "\n".join(lines)


def _number(entry: dict, key: str, default: float, where: str) -> float:
    value = entry.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise UsageError(f"{where}.{key} must be a number, got {value!r}")
    return float(value)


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
    for name, (model_low, model_high) in zip(names, hand.joint_ranges, strict=True):
        entry = joints[name]
        where = f"{source}: joints.{name}"
        if not isinstance(entry, dict):
            raise UsageError(f"{where} must be a table with id, offset, direction")
        extra = sorted(set(entry) - set(KEYS))
        if extra:
            raise UsageError(f"{where} has unknown key {extra[0]!r}; valid: {', '.join(KEYS)}")
        servo_id = entry.get("id")
        if not isinstance(servo_id, int) or isinstance(servo_id, bool):
            raise UsageError(f"{where}.id must be an integer, got {servo_id!r}")
        if not 0 <= servo_id <= MAX_SERVO_ID:
            raise UsageError(f"{where}.id {servo_id} out of range 0..{MAX_SERVO_ID}")
        if servo_id in owner:
            raise UsageError(
                f"{source}: servo id {servo_id} is used twice, by {owner[servo_id]} and {name}"
            )
        owner[servo_id] = name
        offset = _number(entry, "offset", 0.0, where)
        if abs(offset) > MAX_OFFSET:
            raise UsageError(f"{where}.offset {offset} beyond +-pi")
        direction = entry.get("direction", 1)
        if direction not in (1, -1) or isinstance(direction, bool):
            raise UsageError(f"{where}.direction must be 1 or -1")
        low = _number(entry, "min", float(model_low), where)
        high = _number(entry, "max", float(model_high), where)
        if not model_low - 1e-9 <= low < high <= model_high + 1e-9:
            raise UsageError(
                f"{where}: range {low:g}..{high:g} rad must be increasing and within the "
                f"hand model's {model_low:g}..{model_high:g}"
            )
        model = entry.get("model", DEFAULT_MODEL)
        if model not in MODELS:
            raise UsageError(f"{where}.model {model!r} unknown; valid: {', '.join(MODELS)}")
        servo = JointServo(name, servo_id, offset, int(direction), low, high, model)
        first, last = servo.step_limits()
        if first < 0 or last > MAX_STEP:
            raise UsageError(
                f"{where}: the range {low:g}..{high:g} rad puts the servo at {first}..{last} "
                f"steps, outside 0..{MAX_STEP}; recalibrate its offset"
            )
        servos.append(servo)
    return JointMap(tuple(servos))


def load_joint_map(path: Path | str, hand: HandSpec = HAND) -> JointMap:
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise UsageError(
            f"joint map {path} does not exist; copy docs/hardware/joint_map.example.toml or "
            "run 'rxr-bench hardware calibrate'"
        ) from None
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"joint map {path} is not valid TOML: {exc}") from None
    return parse_joint_map(data, hand, str(path))


def save_joint_map(joint_map: JointMap, path: Path | str, hand: HandSpec = HAND) -> None:
    """Write ``joint_map`` atomically, after checking it reads back as itself."""
    text = joint_map.to_toml()
    parse_joint_map(tomllib.loads(text), hand, str(path))
    write_text(Path(path), text)


def example_joint_map(hand: HandSpec = HAND) -> str:
    """The template: servo IDs 1..15 in joint order, no offsets, all directions +1, the
    model's ranges."""
    servos = tuple(
        JointServo(name, i, 0.0, 1, float(low), float(high))
        for i, (name, (low, high)) in enumerate(
            zip(hand.joint_names(), hand.joint_ranges, strict=True), 1
        )
    )
    return JointMap(servos).to_toml()

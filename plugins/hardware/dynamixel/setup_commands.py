"""``rxr-bench hardware scan|setup|calibrate|reboot``: from unboxed servos to a joint map.

- ``scan``: every servo on the port at each baud rate (broadcast ping), with its model,
  firmware, return delay, operating mode, torque and hardware error status;
- ``setup``: one servo's ID, baud rate and return delay (EEPROM, so torque off first),
  confirmed by pinging it at its new settings. New servos all answer as ID 1 at 57600 baud:
  connect them one at a time;
- ``calibrate``: with the torque off, the operator holds the hand in its zero pose (every
  joint at 0: fingers straight down) and then turns each joint in its positive direction;
  the joint zeros (offsets) and directions are written into a joint map, with each joint's
  range (the hand model's unless the map given with ``--map`` narrows it) and servo model;
- ``reboot``: clears a servo's hardware error (the torque is off afterwards).

Every failure is one line and exit code 2 (usage) or 1 (the bus).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import IO

from rxr_bench.errors import HardwareError, RxrBenchError, UsageError
from rxr_bench.hand import HAND
from rxr_bench.usage_parser import UsageParser
from rxr_bench_plugins.hardware.dynamixel.bus import Bus, BusError
from rxr_bench_plugins.hardware.dynamixel.control_table import (
    BAUD_CODES,
    CENTRE,
    DEFAULT_MODEL,
    FACTORY_BAUD,
    FIELDS,
    MODEL_NUMBERS,
    MODELS,
    RETURN_DELAY_UNIT,
    STEPS_PER_RAD,
    describe_hardware_error,
)
from rxr_bench_plugins.hardware.dynamixel.joint_map import (
    JointMap,
    JointServo,
    load_joint_map,
    save_joint_map,
)
from rxr_bench_plugins.hardware.dynamixel.operator import keys

DIRECTION_THRESHOLD = 0.05
"""rad a joint must turn for its direction to count (a firm nudge, not encoder noise)."""


def _baudrates(text: str) -> list[int]:
    try:
        rates = [int(part) for part in text.split(",")]
    except ValueError:
        raise UsageError(f"baud rates must be comma-separated numbers, got {text!r}") from None
    wrong = [r for r in rates if r not in BAUD_CODES]
    if wrong:
        raise UsageError(f"{wrong[0]} is not an XM430 baud rate; valid: {_valid_bauds()}")
    return rates


def _valid_bauds() -> str:
    return ", ".join(map(str, BAUD_CODES))


def _ids(text: str) -> list[int]:
    ids: list[int] = []
    try:
        for part in text.split(","):
            low, _, high = part.partition("-")
            ids.extend(range(int(low), int(high or low) + 1))
    except ValueError:
        raise UsageError(f"IDs must look like 1-15 or 1,2,5, got {text!r}") from None
    if any(not 0 <= i <= 252 for i in ids) or len(set(ids)) != len(ids):
        raise UsageError(f"IDs must be distinct and within 0..252, got {text!r}")
    return ids


def _open(port: str, baudrate: int) -> Bus:
    bus = Bus(port, baudrate)
    bus.open()
    return bus


# -- scan ----------------------------------------------------------------------------------
def scan(port: str, baudrates: list[int]) -> list[dict[str, object]]:
    """Every servo found, at each of ``baudrates``."""
    found: list[dict[str, object]] = []
    bus = _open(port, baudrates[0])
    try:
        for rate in baudrates:
            bus.set_baudrate(rate)
            for servo_id, model in sorted(bus.broadcast_ping().items()):
                row: dict[str, object] = {"id": servo_id, "baudrate": rate, "model_number": model}
                known = MODEL_NUMBERS.get(model)
                row["model"] = known.name if known else "unknown"
                try:
                    for name in ("firmware_version", "return_delay_time", "operating_mode",
                                 "torque_enable", "hardware_error_status"):  # fmt: skip
                        row[name], _ = bus.read(servo_id, FIELDS[name])
                except BusError as exc:
                    row["error"] = str(exc)
                found.append(row)
    finally:
        bus.close()
    return found


def format_scan(rows: list[dict[str, object]], baudrates: list[int]) -> str:
    if not rows:
        return (
            f"no servo answered at {', '.join(map(str, baudrates))} baud: check the power "
            "supply, the cable and the adapter (and its latency timer, docs/hardware.md)"
        )
    lines = [f"{'id':>3}  {'baud':>8}  {'model':<11} {'fw':>3}  {'delay us':>8}  mode  torque  "
             "hardware error"]  # fmt: skip
    for row in rows:
        if "error" in row:
            lines.append(f"{row['id']:>3}  {row['baudrate']:>8}  {row['model']:<11} {row['error']}")
            continue
        bits = int(row["hardware_error_status"])  # type: ignore[call-overload]
        delay = int(row["return_delay_time"]) * RETURN_DELAY_UNIT * 1e6  # type: ignore[call-overload]
        lines.append(
            f"{row['id']:>3}  {row['baudrate']:>8}  {row['model']:<11} "
            f"{row['firmware_version']:>3}  {delay:>8.0f}  {row['operating_mode']:>4}  "
            f"{'on' if row['torque_enable'] else 'off':>6}  "
            f"{describe_hardware_error(bits) if bits else 'none'}"
        )
    return "\n".join(lines)


# -- setup ---------------------------------------------------------------------------------
def setup_servo(
    port: str,
    servo_id: int,
    baudrate: int,
    new_id: int | None,
    new_baudrate: int | None,
    return_delay_us: float | None,
) -> str:
    """Give one servo its ID, baud rate and return delay; returns what was confirmed."""
    new_id = servo_id if new_id is None else new_id
    new_baudrate = baudrate if new_baudrate is None else new_baudrate
    bus = _open(port, baudrate)
    try:
        model, _ = bus.ping(servo_id)
        if new_id != servo_id:
            try:
                bus.ping(new_id)
            except BusError:
                pass
            else:
                raise UsageError(
                    f"ID {new_id} is already taken on {port} at {baudrate} baud; give the "
                    "servo a free ID (or connect it alone)"
                )
        bus.write(servo_id, FIELDS["torque_enable"], 0)  # the EEPROM is locked under torque
        if return_delay_us is not None:
            units = round(return_delay_us / (RETURN_DELAY_UNIT * 1e6))
            if not 0 <= units <= 254:
                raise UsageError("--return-delay-us must be within 0..508 us")
            bus.write(servo_id, FIELDS["return_delay_time"], units)
        if new_id != servo_id:
            bus.write(servo_id, FIELDS["id"], new_id)
        if new_baudrate != baudrate:
            bus.write(new_id, FIELDS["baud_rate"], BAUD_CODES[new_baudrate])
            bus.set_baudrate(new_baudrate)
        answered, _ = bus.ping(new_id)
        delay, _ = bus.read(new_id, FIELDS["return_delay_time"])
    finally:
        bus.close()
    if answered != model:
        raise HardwareError(f"dynamixel: ID {new_id} answered as model {answered}, not {model}")
    return (
        f"servo {servo_id} at {baudrate} baud is now ID {new_id} at {new_baudrate} baud, "
        f"return delay {delay * RETURN_DELAY_UNIT * 1e6:.0f} us (confirmed by ping and read)"
    )


# -- calibrate -----------------------------------------------------------------------------
def _joint_angles(bus: Bus, servos: list[JointServo]) -> dict[int, float]:
    positions = bus.read_all(FIELDS["present_position"], [s.servo_id for s in servos])
    return {i: (value - CENTRE) / STEPS_PER_RAD for i, (value, _) in positions.items()}


def calibrate(
    port: str,
    baudrate: int,
    start: JointMap,
    out: Path,
    stdin: IO[str],
    say: Callable[[str], None],
) -> JointMap:
    """Zeros and directions from the operator's two poses; writes ``out`` atomically."""
    reader = keys(stdin)

    def enter(prompt: str) -> None:
        say(prompt)
        if reader.line(None) is None:
            raise UsageError("calibration: the operator's input ended")

    bus = _open(port, baudrate)
    try:
        for servo in start.servos:
            model, _ = bus.ping(servo.servo_id)
            if model != MODELS[servo.model].number:
                raise HardwareError(
                    f"dynamixel: servo {servo.servo_id} ({servo.joint}) is model {model}, "
                    f"the joint map says {servo.model}"
                )
        bus.sync_write(FIELDS["torque_enable"], {s.servo_id: 0 for s in start.servos})
        state = bus.read_all(FIELDS["torque_enable"], [s.servo_id for s in start.servos])
        if any(value for value, _ in state.values()):
            raise HardwareError("dynamixel: torque did not go off; calibration needs limp joints")
        enter(
            "calibration: the torque is off. Hold the hand in its zero pose (every joint at 0: "
            "each finger straight down, in the plane through the palm's centre), then press "
            "Enter"
        )
        zero = _joint_angles(bus, list(start.servos))
        servos = []
        for servo in start.servos:
            hint = (
                "its tip moves counter-clockwise seen from above the hand"
                if servo.joint.endswith("roll")
                else "the finger bends inwards"
            )
            enter(
                f"calibration: turn {servo.joint} (servo {servo.servo_id}) a little in its "
                f"positive direction ({hint}), hold it, press Enter"
            )
            moved = _joint_angles(bus, [servo])[servo.servo_id] - zero[servo.servo_id]
            if abs(moved) < DIRECTION_THRESHOLD:
                raise UsageError(
                    f"calibration: {servo.joint} (servo {servo.servo_id}) turned only "
                    f"{moved:+.3f} rad; turn it at least {DIRECTION_THRESHOLD} rad (is the ID "
                    "right?)"
                )
            servos.append(
                JointServo(
                    servo.joint,
                    servo.servo_id,
                    zero[servo.servo_id],
                    1 if moved > 0 else -1,
                    servo.low,
                    servo.high,
                    servo.model,
                )
            )
    finally:
        bus.close()
    calibrated = JointMap(tuple(servos))
    save_joint_map(calibrated, out)
    return calibrated


def _default_map(ids: list[int], model: str) -> JointMap:
    names = HAND.joint_names()
    if len(ids) != len(names):
        raise UsageError(f"--ids must name {len(names)} servos, one per joint, got {len(ids)}")
    return JointMap(
        tuple(
            JointServo(name, servo_id, 0.0, 1, float(low), float(high), model)
            for name, servo_id, (low, high) in zip(names, ids, HAND.joint_ranges, strict=True)
        )
    )


# -- reboot --------------------------------------------------------------------------------
def reboot(port: str, baudrate: int, ids: list[int]) -> str:
    bus = _open(port, baudrate)
    try:
        for servo_id in ids:
            bus.reboot(servo_id)
        errors = {i: bus.read(i, FIELDS["hardware_error_status"])[0] for i in ids}
    finally:
        bus.close()
    left = {i: bits for i, bits in errors.items() if bits}
    if left:
        servo_id, bits = next(iter(left.items()))
        raise HardwareError(
            f"dynamixel: servo {servo_id} still reports {describe_hardware_error(bits)} after "
            "a reboot"
        )
    return f"rebooted {', '.join(map(str, ids))}: no hardware error, torque off"


# -- the command line ----------------------------------------------------------------------
def parser(prog: str) -> argparse.ArgumentParser:
    top = UsageParser(prog=prog, description="Set up and calibrate the Dynamixel hand")
    commands = top.add_subparsers(dest="command", metavar="COMMAND", parser_class=UsageParser)
    commands.required = True

    def port(p: argparse.ArgumentParser, baud: int | None = 1_000_000) -> None:
        p.add_argument("--port", required=True, help="serial port, e.g. /dev/ttyUSB0")
        if baud is not None:
            p.add_argument("--baudrate", type=int, default=baud, help=f"bus baud rate ({baud})")

    s = commands.add_parser("scan", help="find every servo on the port")
    port(s, None)
    s.add_argument(
        "--baudrates",
        default=f"{FACTORY_BAUD},1000000",
        help=f"comma-separated rates to try (default {FACTORY_BAUD},1000000; valid: "
        f"{_valid_bauds()})",
    )
    s.add_argument("--json", action="store_true", help="print the servos found as JSON")
    s = commands.add_parser("setup", help="set one servo's ID, baud rate and return delay")
    port(s, FACTORY_BAUD)
    s.add_argument("--id", type=int, default=1, help="the servo's present ID (factory: 1)")
    s.add_argument("--new-id", type=int, help="the ID to give it (a joint's, 1..15)")
    s.add_argument("--new-baudrate", type=int, help="the baud rate to give it (1000000)")
    s.add_argument("--return-delay-us", type=float, help="return delay to set (0: fastest)")
    s = commands.add_parser("calibrate", help="record joint zeros and directions")
    port(s)
    s.add_argument("--out", required=True, help="joint map to write (TOML)")
    s.add_argument("--map", help="start from this joint map (its IDs, ranges and models)")
    s.add_argument("--ids", default="1-15", help="servo IDs in joint order (default 1-15)")
    s.add_argument("--model", default=DEFAULT_MODEL, help=f"servo model ({', '.join(MODELS)})")
    s = commands.add_parser("reboot", help="reboot servos (clears a hardware error)")
    port(s)
    s.add_argument("--ids", required=True, help="servo IDs, e.g. 3 or 1-15")
    return top


def main(argv: list[str], prog: str = "rxr-bench hardware", stdin: IO[str] | None = None,
         stdout: IO[str] | None = None) -> int:  # fmt: skip
    out = stdout or sys.stdout
    try:
        args = parser(prog).parse_args(argv)
    except SystemExit as exit:  # usage errors (one line, exit 2) and --help (exit 0)
        return int(exit.code or 0)

    def say(text: str) -> None:
        print(text, file=out, flush=True)

    try:
        if args.command == "scan":
            rates = _baudrates(args.baudrates)
            rows = scan(args.port, rates)
            say(json.dumps(rows, indent=2) if args.json else format_scan(rows, rates))
            return 0 if rows else 1
        if hasattr(args, "baudrate") and args.baudrate not in BAUD_CODES:
            raise UsageError(f"--baudrate {args.baudrate} is not valid; valid: {_valid_bauds()}")
        if args.command == "setup":
            if args.new_baudrate is not None and args.new_baudrate not in BAUD_CODES:
                raise UsageError(
                    f"--new-baudrate {args.new_baudrate} is not valid; valid: {_valid_bauds()}"
                )
            if args.new_id is not None and not 0 <= args.new_id <= 252:
                raise UsageError(f"--new-id must be within 0..252, got {args.new_id}")
            say(setup_servo(args.port, args.id, args.baudrate, args.new_id,
                            args.new_baudrate, args.return_delay_us))  # fmt: skip
            return 0
        if args.command == "calibrate":
            if args.model not in MODELS:
                raise UsageError(f"--model {args.model!r} unknown; valid: {', '.join(MODELS)}")
            start = (
                load_joint_map(args.map) if args.map else _default_map(_ids(args.ids), args.model)
            )
            made = calibrate(args.port, args.baudrate, start, Path(args.out),
                             stdin or sys.stdin, say)  # fmt: skip
            say(f"calibration: {len(made.servos)} joints written to {args.out}")
            return 0
        say(reboot(args.port, args.baudrate, _ids(args.ids)))
        return 0
    except RxrBenchError as exc:  # usage 2, the bus 1
        print(f"{prog} {args.command}: error: {exc}", file=sys.stderr)
        return exc.exit_code

"""A bus-level emulator of Dynamixel XM430 servos speaking protocol 2.0 on a pseudo-terminal.

The unmodified ``dynamixel-sdk`` talks to it through an ordinary serial port (the pty's
slave end, ``emulator.port``), so the real target code is tested without a hand. Written from
the protocol 2.0 specification, independently of the SDK's own packet code: header
``FF FF FD 00``, ID, 2-byte length, instruction, parameters, CRC-16 (polynomial 0x8005),
with byte stuffing (``FF FF FD`` -> ``FF FF FD FD``) after the header.

Each emulated servo has the XM430's control-table addresses the suite uses (model number 0,
torque enable 64, goal position 116, moving 122, present velocity 128, present position 132,
4-byte positions, 4096 steps a turn, 2048 at the centre) and tracks its goal position, while
torque is on, no faster than ``velocity_limit`` (rad/s), in wall-clock time. Instructions:
ping, read, write, sync read, sync write (others are logged and ignored).

Faults for the safety tests: :meth:`XM430Emulator.inject` makes a servo drop its next
replies or send them with a bad checksum. Every instruction received is kept in
:attr:`XM430Emulator.log` (and appended to ``log_path`` as JSON lines when given). The tests
run it in a process of its own through :class:`EmulatedBus`, as a real bus would be.

Run alone (for trying the target by hand): ``python -m rxr_bench_plugins.hardware.xm430_emulator
--ids 1-15`` prints the port to pass as ``--target-option port=...``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import select
import threading
import time
import tty
from dataclasses import dataclass, field
from pathlib import Path

HEADER = b"\xff\xff\xfd\x00"
BROADCAST_ID = 0xFE
INST_PING, INST_READ, INST_WRITE = 0x01, 0x02, 0x03
INST_STATUS, INST_SYNC_READ, INST_SYNC_WRITE = 0x55, 0x82, 0x83
INSTRUCTION_NAMES = {
    INST_PING: "ping",
    INST_READ: "read",
    INST_WRITE: "write",
    INST_SYNC_READ: "sync_read",
    INST_SYNC_WRITE: "sync_write",
}
ERROR_CRC = 0x03

ADDR_MODEL_NUMBER = 0
ADDR_ID = 7
ADDR_TORQUE_ENABLE = 64
ADDR_GOAL_POSITION = 116
ADDR_MOVING = 122
ADDR_PRESENT_VELOCITY = 128
ADDR_PRESENT_POSITION = 132
XM430_W210_MODEL = 1030
FIRMWARE_VERSION = 48
TABLE_SIZE = 256
STEPS_PER_RAD = 4096 / (2 * math.pi)
CENTRE = 2048
VELOCITY_UNIT = 0.229 * 2 * math.pi / 60
"""rad/s per unit of present velocity (0.229 rpm)."""


def crc16(data: bytes) -> int:
    """Protocol 2.0's CRC-16 (polynomial 0x8005, initial 0, no reflection)."""
    crc = 0
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


def stuff(body: bytes) -> bytes:
    """Insert FD after every FF FF FD in the instruction and parameter bytes."""
    out = bytearray()
    for byte in body:
        out.append(byte)
        if byte == 0xFD and out[-3:-1] == b"\xff\xff":
            out.append(0xFD)
    return bytes(out)


def unstuff(body: bytes) -> bytes:
    out = bytearray()
    i = 0
    while i < len(body):
        out.append(body[i])
        if body[i] == 0xFD and out[-3:-1] == b"\xff\xff" and i + 1 < len(body):
            if body[i + 1] == 0xFD:
                i += 1
        i += 1
    return bytes(out)


def packet(servo_id: int, instruction: int, params: bytes) -> bytes:
    """A complete packet (stuffed, with CRC)."""
    body = stuff(bytes([instruction]) + params)
    head = HEADER + bytes([servo_id]) + (len(body) + 2).to_bytes(2, "little")
    frame = head + body
    return frame + crc16(frame).to_bytes(2, "little")


def status_packet(servo_id: int, error: int, params: bytes = b"") -> bytes:
    return packet(servo_id, INST_STATUS, bytes([error]) + params)


@dataclass
class Servo:
    """One XM430's control table and motion."""

    servo_id: int
    velocity_limit: float
    position: float = CENTRE
    table: bytearray = field(default_factory=lambda: bytearray(TABLE_SIZE))
    updated: float = field(default_factory=time.monotonic)
    drop_replies: int = 0
    corrupt_replies: int = 0

    def __post_init__(self) -> None:
        self.table[ADDR_MODEL_NUMBER : ADDR_MODEL_NUMBER + 2] = XM430_W210_MODEL.to_bytes(
            2, "little"
        )
        self.table[ADDR_ID] = self.servo_id
        self._write_int(ADDR_GOAL_POSITION, round(self.position))
        self.advance()

    def _int(self, address: int) -> int:
        return int.from_bytes(self.table[address : address + 4], "little", signed=True)

    def _write_int(self, address: int, value: int) -> None:
        self.table[address : address + 4] = int(value).to_bytes(4, "little", signed=True)

    @property
    def torque_on(self) -> bool:
        return bool(self.table[ADDR_TORQUE_ENABLE])

    def advance(self) -> None:
        """Move towards the goal, no faster than the velocity limit, up to now."""
        now = time.monotonic()
        dt, self.updated = now - self.updated, now
        goal = self._int(ADDR_GOAL_POSITION)
        speed = 0.0
        if self.torque_on:
            room = self.velocity_limit * STEPS_PER_RAD * dt
            delta = max(-room, min(room, goal - self.position))
            self.position += delta
            speed = delta / STEPS_PER_RAD / dt if dt > 0 else 0.0
        self._write_int(ADDR_PRESENT_POSITION, round(self.position))
        self._write_int(ADDR_PRESENT_VELOCITY, round(speed / VELOCITY_UNIT))
        self.table[ADDR_MOVING] = int(abs(goal - self.position) > 1)

    def read(self, address: int, length: int) -> bytes:
        self.advance()
        return bytes(self.table[address : address + length])

    def write(self, address: int, data: bytes) -> None:
        self.advance()
        self.table[address : address + len(data)] = data

    @property
    def angle(self) -> float:
        """Present position as an angle from the centre (rad)."""
        return (self.position - CENTRE) / STEPS_PER_RAD


class XM430Emulator:
    """Emulated servos on a pty; use as a context manager or call start() and close()."""

    def __init__(
        self,
        ids: list[int],
        velocity_limit: float = 0.6,
        log_path: Path | None = None,
        initial: dict[int, float] | None = None,
    ) -> None:
        if len(set(ids)) != len(ids):
            raise ValueError(f"servo ids must be unique: {ids}")
        self.servos = {i: Servo(i, velocity_limit) for i in ids}
        for servo_id, angle in (initial or {}).items():
            servo = self.servos[servo_id]
            servo.position = CENTRE + angle * STEPS_PER_RAD
            servo._write_int(ADDR_GOAL_POSITION, round(servo.position))
            servo.advance()
        self.log: list[dict] = []
        self.log_path = log_path
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.port = os.ttyname(self.slave)
        self._thread = threading.Thread(target=self._serve, name="xm430-emulator", daemon=True)

    # -- control ---------------------------------------------------------------------------
    def start(self) -> XM430Emulator:
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2)
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass

    def __enter__(self) -> XM430Emulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def inject(self, fault: str, servo_id: int, count: int = 1) -> None:
        """``drop_reply``: the servo stays silent on its next ``count`` replies;
        ``corrupt_checksum``: it sends them with a wrong CRC."""
        servo = self.servos[servo_id]
        with self._lock:
            if fault == "drop_reply":
                servo.drop_replies += count
            elif fault == "corrupt_checksum":
                servo.corrupt_replies += count
            else:
                raise ValueError(f"unknown fault {fault!r}; valid: drop_reply, corrupt_checksum")

    def angles(self) -> dict[int, float]:
        with self._lock:
            for servo in self.servos.values():
                servo.advance()
            return {i: s.angle for i, s in self.servos.items()}

    def torque(self) -> dict[int, bool]:
        with self._lock:
            return {i: s.torque_on for i, s in self.servos.items()}

    def instructions(self, name: str) -> list[dict]:
        with self._lock:
            return [entry for entry in self.log if entry["instruction"] == name]

    # -- the bus ---------------------------------------------------------------------------
    def _serve(self) -> None:
        buffer = bytearray()
        while not self._stop.is_set():
            ready, _, _ = select.select([self.master], [], [], 0.05)
            if not ready:
                continue
            try:
                chunk = os.read(self.master, 4096)
            except OSError:
                return
            buffer.extend(chunk)
            while True:
                frame = self._take_packet(buffer)
                if frame is None:
                    break
                reply = self._handle(frame)
                if reply:
                    os.write(self.master, reply)

    @staticmethod
    def _take_packet(buffer: bytearray) -> bytes | None:
        start = buffer.find(HEADER)
        if start < 0:
            del buffer[: max(0, len(buffer) - 3)]
            return None
        del buffer[:start]
        if len(buffer) < 7:
            return None
        total = 7 + int.from_bytes(buffer[5:7], "little")
        if len(buffer) < total:
            return None
        frame = bytes(buffer[:total])
        del buffer[:total]
        return frame

    def _record(self, entry: dict) -> None:
        entry["time"] = time.monotonic()
        self.log.append(entry)
        if self.log_path is not None:
            with open(self.log_path, "a") as log:
                log.write(json.dumps(entry) + "\n")

    def _reply(self, servo: Servo, params: bytes = b"", error: int = 0) -> bytes:
        if servo.drop_replies:
            servo.drop_replies -= 1
            self._record({"instruction": "fault", "fault": "drop_reply", "id": servo.servo_id})
            return b""
        frame = status_packet(servo.servo_id, error, params)
        if servo.corrupt_replies:
            servo.corrupt_replies -= 1
            self._record(
                {"instruction": "fault", "fault": "corrupt_checksum", "id": servo.servo_id}
            )
            frame = frame[:-2] + bytes([frame[-2] ^ 0xFF, frame[-1]])
        return frame

    def _handle(self, frame: bytes) -> bytes:
        servo_id = frame[4]
        if crc16(frame[:-2]) != int.from_bytes(frame[-2:], "little"):
            with self._lock:
                self._record({"instruction": "bad_crc", "id": servo_id})
                servo = self.servos.get(servo_id)
                return self._reply(servo, error=ERROR_CRC) if servo else b""
        body = unstuff(frame[7:-2])
        instruction, params = body[0], body[1:]
        name = INSTRUCTION_NAMES.get(instruction, f"0x{instruction:02x}")
        with self._lock:
            if instruction == INST_SYNC_WRITE:
                address = int.from_bytes(params[0:2], "little")
                length = int.from_bytes(params[2:4], "little")
                ids = []
                for k in range(4, len(params), 1 + length):
                    target = self.servos.get(params[k])
                    ids.append(params[k])
                    if target is not None:
                        target.write(address, params[k + 1 : k + 1 + length])
                self._record({"instruction": name, "address": address, "ids": ids})
                return b""
            if instruction == INST_SYNC_READ:
                address = int.from_bytes(params[0:2], "little")
                length = int.from_bytes(params[2:4], "little")
                ids = list(params[4:])
                self._record({"instruction": name, "address": address, "ids": ids})
                replies = b""
                for target_id in ids:
                    target = self.servos.get(target_id)
                    if target is not None:
                        replies += self._reply(target, target.read(address, length))
                return replies
            servo = self.servos.get(servo_id)
            self._record({"instruction": name, "id": servo_id, "params": params.hex()})
            if servo is None:
                return b""
            if instruction == INST_PING:
                model = servo.read(ADDR_MODEL_NUMBER, 2)
                return self._reply(servo, model + bytes([FIRMWARE_VERSION]))
            if instruction == INST_READ:
                address = int.from_bytes(params[0:2], "little")
                length = int.from_bytes(params[2:4], "little")
                return self._reply(servo, servo.read(address, length))
            if instruction == INST_WRITE:
                servo.write(int.from_bytes(params[0:2], "little"), params[2:])
                return self._reply(servo)
            return b""


class EmulatedBus:
    """The emulator in a process of its own (its own interpreter lock, so a busy caller
    cannot delay its replies past the SDK's timeouts), driven over a JSON-lines pipe. Same
    inspection API as :class:`XM430Emulator`; the log is read from its JSON-lines file."""

    def __init__(
        self, ids: list[int], velocity_limit: float = 0.6, log_path: Path | None = None
    ) -> None:
        import subprocess
        import sys
        import tempfile

        if log_path is None:
            handle, name = tempfile.mkstemp(prefix="xm430-", suffix=".jsonl")
            os.close(handle)
            log_path = Path(name)
        log_path.touch()
        self.log_path = log_path
        self.process = subprocess.Popen(
            [sys.executable, "-m", "rxr_bench_plugins.hardware.xm430_emulator", "--control",
             "--ids", ",".join(map(str, ids)), "--velocity-limit", str(velocity_limit),
             "--log", str(log_path)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
        )  # fmt: skip
        hello = self.process.stdout.readline() if self.process.stdout else ""
        if not hello:
            self.process.wait(timeout=5)
            raise RuntimeError(f"the XM430 emulator did not start (exit {self.process.returncode})")
        self.port = json.loads(hello)["port"]

    def _ask(self, **command: object) -> dict:
        assert self.process.stdin is not None and self.process.stdout is not None
        self.process.stdin.write(json.dumps(command) + "\n")
        self.process.stdin.flush()
        answer = json.loads(self.process.stdout.readline())
        if "error" in answer:
            raise ValueError(answer["error"])
        return answer

    def inject(self, fault: str, servo_id: int, count: int = 1) -> None:
        self._ask(cmd="inject", fault=fault, id=servo_id, count=count)

    def torque(self) -> dict[int, bool]:
        return {int(k): v for k, v in self._ask(cmd="torque")["torque"].items()}

    def angles(self) -> dict[int, float]:
        return {int(k): v for k, v in self._ask(cmd="angles")["angles"].items()}

    @property
    def log(self) -> list[dict]:
        lines = self.log_path.read_text().split("\n")[:-1]  # complete lines only
        return [json.loads(line) for line in lines]

    def instructions(self, name: str) -> list[dict]:
        return [entry for entry in self.log if entry["instruction"] == name]

    def close(self) -> None:
        if self.process.poll() is None:
            assert self.process.stdin is not None
            self.process.stdin.close()  # end of commands: the emulator exits
            try:
                self.process.wait(timeout=5)
            except Exception:
                self.process.kill()
                self.process.wait()
        if self.process.stdout is not None:
            self.process.stdout.close()

    def __enter__(self) -> EmulatedBus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _control_loop(emulator: XM430Emulator) -> None:
    """Answer one JSON command per line on stdin until it closes."""
    import sys

    print(json.dumps({"port": emulator.port}), flush=True)
    for line in sys.stdin:
        command = json.loads(line)
        try:
            if command["cmd"] == "inject":
                emulator.inject(command["fault"], command["id"], command.get("count", 1))
                answer: dict = {"ok": True}
            elif command["cmd"] == "torque":
                answer = {"torque": emulator.torque()}
            elif command["cmd"] == "angles":
                answer = {"angles": emulator.angles()}
            else:
                answer = {"error": f"unknown command {command['cmd']!r}"}
        except (KeyError, ValueError) as exc:
            answer = {"error": str(exc)}
        print(json.dumps(answer), flush=True)


def parse_ids(text: str) -> list[int]:
    ids: list[int] = []
    for part in text.split(","):
        low, _, high = part.partition("-")
        ids.extend(range(int(low), int(high or low) + 1))
    return ids


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ids", default="1-15", help="servo ids, e.g. 1-15 (default)")
    parser.add_argument("--velocity-limit", type=float, default=0.6, help="rad/s (default 0.6)")
    parser.add_argument("--log", type=Path, help="append every instruction here (JSON lines)")
    parser.add_argument(
        "--control", action="store_true", help="take JSON commands on stdin (EmulatedBus)"
    )
    args = parser.parse_args()
    with XM430Emulator(parse_ids(args.ids), args.velocity_limit, args.log) as emulator:
        if args.control:
            _control_loop(emulator)
            return
        print(f"XM430 emulator on {emulator.port} (ids {args.ids}); Ctrl-C to stop", flush=True)
        try:
            while True:
                time.sleep(1)
        except KeyboardInterrupt:
            pass


if __name__ == "__main__":
    main()

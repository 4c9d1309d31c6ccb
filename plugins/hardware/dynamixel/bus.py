"""The servo bus through ``dynamixel-sdk``: every reply's status checked, nothing discarded.

The SDK's ``GroupSyncRead`` drops each reply's error byte, so the per-period state read here
sends the SDK's sync-read instruction and takes each servo's status packet with the SDK's
``readRx``, keeping the error byte: its Alert bit is how a servo says it has a hardware
error (overload, overheating, input voltage) without being asked. Time spent on the bus is
accumulated in :attr:`Bus.busy` so the loop can report it per period.
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from typing import Any

from rxr_bench.errors import HardwareError, UsageError
from rxr_bench_plugins.hardware.dynamixel.control_table import (
    ALERT,
    Field,
    describe_status_error,
)


def sdk() -> Any:
    try:
        return importlib.import_module("dynamixel_sdk")
    except ImportError:
        raise UsageError(
            "the dynamixel target needs dynamixel-sdk: pip install 'rxr-bench[hardware]'"
        ) from None


class BusError(HardwareError):
    """A servo did not answer, answered garbage, or refused an instruction."""

    def __init__(self, message: str, servo_id: int | None = None) -> None:
        super().__init__(message)
        self.servo_id = servo_id


class Bus:
    """One serial port to a chain of servos (protocol 2.0). ``names`` maps IDs to the joint
    names used in messages."""

    def __init__(
        self,
        port: str,
        baudrate: int,
        names: Mapping[int, str] | None = None,
        reply_wait_ms: float = 0.0,
    ) -> None:
        self.sdk = sdk()
        self.port_name, self.baudrate = port, baudrate
        self.reply_wait_ms = float(reply_wait_ms)
        """Extra time to wait for a status packet beyond the SDK's own allowance (its packet
        time plus twice the USB latency timer, about 34 ms). 0 on a real bus: a servo that
        has not answered by then has lost its reply. More for the emulator on a busy
        machine, where the emulating process can be descheduled for longer than that."""
        self.names = dict(names or {})
        self.port: Any = None
        self.packets = self.sdk.PacketHandler(2.0)
        self.busy = 0.0
        """Seconds spent in bus transactions since the last :meth:`take_busy`."""

    def label(self, servo_id: int) -> str:
        name = self.names.get(servo_id)
        return f"servo {servo_id} ({name})" if name else f"servo {servo_id}"

    # -- the port --------------------------------------------------------------------------
    def open(self) -> None:
        port = self.sdk.PortHandler(self.port_name)
        try:
            opened = port.openPort() and port.setBaudRate(self.baudrate)
        except Exception as exc:  # pyserial raises its own SerialException
            raise HardwareError(f"dynamixel: cannot open {self.port_name}: {exc}") from None
        if not opened:
            raise HardwareError(f"dynamixel: cannot open {self.port_name} at {self.baudrate} baud")
        if self.reply_wait_ms > 0:
            allowance = port.setPacketTimeout  # the SDK's, per packet length

            def patient(packet_length: int) -> None:
                allowance(packet_length)
                port.packet_timeout += self.reply_wait_ms

            port.setPacketTimeout = patient
        self.port = port

    def set_baudrate(self, baudrate: int) -> None:
        if not self.port.setBaudRate(baudrate):
            raise HardwareError(f"dynamixel: {self.port_name} does not take {baudrate} baud")
        self.baudrate = baudrate

    def close(self) -> None:
        if self.port is not None:
            self.port.closePort()
            self.port = None

    @property
    def is_open(self) -> bool:
        return self.port is not None

    def take_busy(self) -> float:
        busy, self.busy = self.busy, 0.0
        return busy

    # -- checks ----------------------------------------------------------------------------
    def _check(self, servo_id: int, result: int, error: int, doing: str) -> None:
        if result != self.sdk.COMM_SUCCESS:
            kind = "corrupt reply" if result == self.sdk.COMM_RX_CORRUPT else "lost reply"
            raise BusError(
                f"dynamixel: {kind} from {self.label(servo_id)} to {doing}: "
                f"{self.packets.getTxRxResult(result)}",
                servo_id,
            )
        if error & ~ALERT:
            raise BusError(
                f"dynamixel: {self.label(servo_id)} refused to {doing}: "
                f"{describe_status_error(error)}",
                servo_id,
            )

    @contextmanager
    def _on_bus(self) -> Iterator[None]:
        """Count the block's time as time on the bus."""
        start = time.perf_counter()
        try:
            yield
        finally:
            self.busy += time.perf_counter() - start

    def _timed(self, call: Any, *args: Any) -> Any:
        with self._on_bus():
            return call(*args)

    # -- single servos ---------------------------------------------------------------------
    def ping(self, servo_id: int) -> tuple[int, int]:
        """(model number, status error byte); a silent servo is a BusError."""
        model, result, error = self._timed(self.packets.ping, self.port, servo_id)
        if result != self.sdk.COMM_SUCCESS:
            raise BusError(
                f"dynamixel: {self.label(servo_id)} does not answer a ping: "
                f"{self.packets.getTxRxResult(result)}",
                servo_id,
            )
        return model, error

    def broadcast_ping(self) -> dict[int, int]:
        """{ID: model number} of every servo that answers at the port's baud rate."""
        found, result = self._timed(self.packets.broadcastPing, self.port)
        if result not in (self.sdk.COMM_SUCCESS, self.sdk.COMM_RX_TIMEOUT):
            return {}
        return {int(servo_id): int(info[0]) for servo_id, info in found.items()}

    def read(self, servo_id: int, field: Field) -> tuple[int, int]:
        """(value, status error byte)."""
        data, result, error = self._timed(
            self.packets.readTxRx, self.port, servo_id, field.address, field.size
        )
        self._check(servo_id, result, error, f"read {field.name}")
        return field.decode(data), error

    def write(self, servo_id: int, field: Field, value: int) -> int:
        """A confirmed write (the servo's reply checked); returns its status error byte."""
        result, error = self._timed(
            self.packets.writeTxRx, self.port, servo_id, field.address, field.size,
            field.encode(value),
        )  # fmt: skip
        self._check(servo_id, result, error, f"write {field.name} = {value}")
        return error

    def reboot(self, servo_id: int) -> None:
        result, error = self._timed(self.packets.reboot, self.port, servo_id)
        self._check(servo_id, result, error, "reboot")

    # -- groups ----------------------------------------------------------------------------
    def sync_write(self, field: Field, values: Mapping[int, int]) -> None:
        """One packet to many servos, no reply (a servo that missed it says nothing)."""
        writer = self.sdk.GroupSyncWrite(self.port, self.packets, field.address, field.size)
        for servo_id, value in values.items():
            writer.addParam(servo_id, field.encode(value))
        result = self._timed(writer.txPacket)
        if result != self.sdk.COMM_SUCCESS:
            raise BusError(
                f"dynamixel: sync write of {field.name} failed: "
                f"{self.packets.getTxRxResult(result)}"
            )

    def sync_read(
        self, start: int, length: int, ids: Iterable[int]
    ) -> dict[int, tuple[bytes, int]]:
        """{ID: (data, status error byte)} for one sync read of ``length`` bytes from
        ``start``; the first lost or corrupt reply is a BusError naming its servo."""
        ids = list(ids)
        reader = self.sdk.GroupSyncRead(self.port, self.packets, start, length)
        for servo_id in ids:
            reader.addParam(servo_id)
        with self._on_bus():
            result = reader.txPacket()
            if result != self.sdk.COMM_SUCCESS:
                raise BusError(f"dynamixel: sync read failed: {self.packets.getTxRxResult(result)}")
            replies = {}
            for servo_id in ids:
                data, result, error = self.packets.readRx(self.port, servo_id, length)
                self._check(servo_id, result, error, "report its state")
                replies[servo_id] = (bytes(data), error)
            return replies

    def read_all(self, field: Field, ids: Iterable[int]) -> dict[int, tuple[int, int]]:
        """{ID: (value, status error byte)} of one field from every servo, by one sync read."""
        replies = self.sync_read(field.address, field.size, ids)
        return {i: (field.decode(data), error) for i, (data, error) in replies.items()}

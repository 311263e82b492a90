"""A serial link for request/reply drivers: opens a port name or pyserial URL (or takes a
ready `serial.SerialBase`, so a test hands in a scripted port), writes under a lock, reads a
line or a number of bytes within a timeout, and logs the traffic when asked. Faults come
back as `LinkError` with a reason; drivers turn them into results."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import serial

from armcal.base.transforms import FloatArray
from devices.protocols import DeviceResult, JointReading

log = logging.getLogger("armcal.serial")


class LinkError(Exception):
    """The link failed: not open, timed out, or the port went away."""


def link_result(exchange: Callable[[], object], failure: str = "{error}") -> DeviceResult:
    """An exchange over the link as a device result: success, or the link's fault worded by
    `failure` (its "{error}" replaced by the fault)."""
    try:
        exchange()
    except LinkError as error:
        return DeviceResult.failure(failure.format(error=error))
    return DeviceResult.success()


def joint_reading(read_deg: Callable[[], FloatArray]) -> JointReading:
    """The joints `read_deg` reads over a link (degrees) as a reading in radians, or the
    link's fault as the reading's reason."""
    now = time.monotonic()
    try:
        return JointReading(np.radians(read_deg()), now)
    except LinkError as error:
        return JointReading(None, now, False, str(error))


class SerialLink:
    def __init__(self, address: str | None = None, *, port: serial.SerialBase | None = None,
                 baudrate: int = 115200, traffic_log: str | Path | None = None) -> None:
        if address is None and port is None:
            raise ValueError("give a port name or pyserial URL, or a ready port")
        self.address = address or str(getattr(port, "port", "") or "<port>")
        self.baudrate = baudrate
        self._port = port
        self._given = port is not None
        self._traffic = Path(traffic_log) if traffic_log else None
        self.lock = threading.RLock()  # one exchange at a time

    @property
    def is_open(self) -> bool:
        return self._port is not None and bool(self._port.is_open)

    def open(self) -> None:
        if self._port is not None:
            return
        try:
            self._port = serial.serial_for_url(self.address, baudrate=self.baudrate,
                                               timeout=0.05)
        except (serial.SerialException, OSError, ValueError) as error:
            raise LinkError(f"cannot open {self.address}: {error}") from None

    def close(self) -> None:
        if self._port is not None and not self._given:
            try:
                self._port.close()
            finally:
                self._port = None

    def _record(self, direction: str, data: bytes) -> None:
        text = data.decode("ascii", errors="backslashreplace") if direction != "b" else data.hex()
        log.debug("%s %s", direction, text)
        if self._traffic is not None:
            with self._traffic.open("a", encoding="utf-8") as stream:
                stream.write(f"{time.time():.3f} {direction} {text.rstrip()}\n")

    def _live(self) -> serial.SerialBase:
        if self._port is None:
            raise LinkError("not connected: connect first")
        return self._port

    def write(self, data: bytes) -> None:
        port = self._live()
        self._record(">", data)
        try:
            port.write(data)
        except (serial.SerialException, OSError) as error:
            raise LinkError(f"cannot write to {self.address}: {error}") from None

    def read_exact(self, count: int, timeout_s: float) -> bytes:
        port = self._live()
        deadline = time.monotonic() + timeout_s
        data = bytearray()
        while len(data) < count:
            try:
                data += port.read(count - len(data))
            except (serial.SerialException, OSError) as error:
                raise LinkError(f"the connection to {self.address} was lost: {error}") from None
            if len(data) < count and time.monotonic() > deadline:
                raise LinkError(f"no reply from {self.address} within {timeout_s:.1f} s "
                                f"(got {bytes(data)!r})")
        self._record("<", bytes(data))
        return bytes(data)

    def read_line(self, timeout_s: float) -> str:
        port = self._live()
        deadline = time.monotonic() + timeout_s
        data = bytearray()
        while not data.endswith(b"\n"):
            try:
                data += port.read(1)
            except (serial.SerialException, OSError) as error:
                raise LinkError(f"the connection to {self.address} was lost: {error}") from None
            if not data.endswith(b"\n") and time.monotonic() > deadline:
                raise LinkError(f"no reply from {self.address} within {timeout_s:.1f} s "
                                f"(got {bytes(data)!r})")
        self._record("<", bytes(data))
        return data.decode("ascii", errors="replace").strip()

    def flush_input(self) -> None:
        port = self._live()
        try:
            port.reset_input_buffer()
        except (serial.SerialException, OSError) as error:
            raise LinkError(f"the connection to {self.address} was lost: {error}") from None

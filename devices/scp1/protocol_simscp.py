"""The pyserial URL handler `simscp://NAME[?logging=debug]`: a port whose other end is the
simulated SCP/1 controller on the world registered as NAME (devices.scp1.firmware). pyserial
finds it once `devices.scp1` is in `serial.protocol_handler_packages` (the driver adds it)."""

from __future__ import annotations

import time
import urllib.parse
from typing import Any

from serial.serialutil import PortNotOpenError, SerialBase, SerialException

from devices.scp1.firmware import Scp1Firmware, firmware_for

POLL_S = 0.002


class Serial(SerialBase):
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.firmware: Scp1Firmware | None = None
        self._pending = bytearray()
        super().__init__(*args, **kwargs)

    def open(self) -> None:
        if self._port is None:
            raise SerialException("Port must be configured before it can be used.")
        parts = urllib.parse.urlsplit(self._port)
        if parts.scheme != "simscp" or not parts.netloc:
            raise SerialException(f"expected simscp://NAME, got {self._port!r}")
        try:
            self.firmware = firmware_for(parts.netloc)
        except KeyError as error:
            raise SerialException(str(error)) from None
        self._pending = bytearray()
        self.is_open = True

    def close(self) -> None:
        self.is_open = False
        self.firmware = None
        super().close()

    def _reconfigure_port(self, *args: Any, **kwargs: Any) -> None:
        """A simulated link has no line settings to apply."""

    def _firmware(self) -> Scp1Firmware:
        if not self.is_open or self.firmware is None:
            raise PortNotOpenError()
        if self.firmware.disconnected:
            raise SerialException("device disconnected (simulated cable pulled)")
        return self.firmware

    @property
    def in_waiting(self) -> int:
        self._pending += self._firmware().take_output()
        return len(self._pending)

    def read(self, size: int = 1) -> bytes:
        deadline = None if self._timeout is None else time.monotonic() + self._timeout
        while len(self._pending) < size:
            self._pending += self._firmware().take_output()
            if len(self._pending) >= size:
                break
            if deadline is not None and time.monotonic() >= deadline:
                break
            time.sleep(POLL_S)
        data, self._pending = bytes(self._pending[:size]), self._pending[size:]
        return data

    def write(self, data: bytes | bytearray | memoryview) -> int:
        self._firmware().receive(bytes(data))
        return len(data)

    def reset_input_buffer(self) -> None:
        self._firmware().take_output()
        self._pending = bytearray()

    def reset_output_buffer(self) -> None:
        self._firmware()

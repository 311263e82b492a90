"""A pyserial port that plays a script of (request, reply) exchanges, in the manner of
pymeasure's expected_protocol: a request that differs from the script's next one is recorded
and gets no reply; `check()` fails when any happened or when an exchange was left unused."""

from __future__ import annotations

import threading
from collections import deque
from typing import Any

from serial import SerialBase


class ScriptedPort(SerialBase):
    def __init__(self, exchanges: list[tuple[bytes, bytes]], **kwargs: Any) -> None:
        self.script: deque[tuple[bytes, bytes]] = deque(exchanges)
        self.mismatches: list[str] = []
        self._written = bytearray()
        self._replies = bytearray()
        self._lock = threading.Lock()
        super().__init__(**kwargs)
        self.is_open = True

    def open(self) -> None:
        self.is_open = True

    def close(self) -> None:
        self.is_open = False

    def _reconfigure_port(self, *args: Any, **kwargs: Any) -> None:
        """Nothing to configure on a scripted line."""

    @property
    def in_waiting(self) -> int:
        with self._lock:
            return len(self._replies)

    def write(self, data: Any) -> int:
        with self._lock:
            self._written += bytes(data)
            while self.script and self._written:
                request, reply = self.script[0]
                if self._written.startswith(request):
                    self.script.popleft()
                    self._written = self._written[len(request):]
                    self._replies += reply
                elif request.startswith(bytes(self._written)):
                    break  # part of the request so far
                else:
                    self.mismatches.append(f"sent {bytes(self._written)!r}, the script "
                                           f"expected {request!r}")
                    self._written.clear()
            if self._written and not self.script:
                self.mismatches.append(f"sent {bytes(self._written)!r} after the script ended")
                self._written.clear()
        return len(data)

    def read(self, size: int = 1) -> bytes:
        with self._lock:
            data, self._replies = bytes(self._replies[:size]), self._replies[size:]
        return data

    def reset_input_buffer(self) -> None:
        """Nothing stale can be waiting: a reply is queued only once its request came."""

    def check(self) -> None:
        assert not self.mismatches, self.mismatches
        assert not self.script, f"exchanges left unused: {list(self.script)}"

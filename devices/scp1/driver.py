"""The SCP/1 robot driver (resources/firmware/SCP1.md) over any pyserial port: a device path
(`/dev/ttyACM0`, `COM3`), a pyserial URL (`socket://host:port`, `simscp://NAME`) or a ready
`serial.SerialBase` (a test hands in a fake).

One reader thread takes every line the controller sends: `ok` / `error:N` end the oldest
command waiting for its reply (replies come in command order), lines before them are that
command's output, `ALARM:N` and banners are recorded whenever they come. Every exchange has a
timeout; a fault (timeout, garbled reply, error, alarm, lost port) is a value with a reason,
and the driver tries to stop the arm. Joint limits are checked here before anything is sent.
"""

from __future__ import annotations

import contextlib
import logging
import math
import re
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import numpy as np
import serial

from armcal.base.transforms import FloatArray
from devices.checks import checked_move
from devices.polling import ARRIVED, STILL_MOVING, MoveWatcher, Poll
from devices.protocols import DeviceResult, JointReading, MoveState, MoveStatus

serial.protocol_handler_packages.append("devices.scp1")

BAUDRATE: Final = 115200
READ_POLL_S: Final = 0.05
EXCHANGE_TIMEOUT_S: Final = 2.0
MOVE_TIMEOUT_S: Final = 120.0
STATUS_POLL_S: Final = 0.01
ERRORS: Final = {1: "unknown command", 2: "bad number", 3: "wrong number of joints",
                 4: "target beyond a soft limit", 5: "setting not known or changed while moving",
                 6: "line too long", 8: "busy: a move is under way",
                 9: "locked by an alarm ($X or reset first)"}
ALARMS: Final = {1: "hard limit switch hit (position lost)",
                 2: "motor stall or following error (position lost)",
                 3: "reset during motion (position lost)",
                 6: "not homed since power-up or reset"}
_STATUS = re.compile(r"^<(\w+)\|MPos:(-?\d+(?:,-?\d+)*)>$")
_SETTING = re.compile(r"^\$(\d+)\.(\w+)=(-?\d+(?:\.\d+)?)$")

log = logging.getLogger("armcal.scp1")


@dataclass
class _Pending:
    command: str
    lines: list[str] = field(default_factory=list)
    reply: str | None = None
    done: threading.Event = field(default_factory=threading.Event)


@dataclass(frozen=True)
class Exchange:
    """One command's outcome: ok, its output lines, or why it failed."""

    ok: bool
    lines: tuple[str, ...] = ()
    reason: str = ""


class Scp1Robot:
    """A `Robot` on an SCP/1 controller. `world`: a `SimWorld` to drive through the simulated
    controller (`simscp://`), used when no address is given (the simulated rig)."""

    def __init__(self, address: str | None = None, *, world: Any = None,
                 port: serial.SerialBase | None = None, baudrate: int = BAUDRATE,
                 exchange_timeout_s: float = EXCHANGE_TIMEOUT_S, home: bool = False,
                 traffic_log: str | Path | None = None, time_scale: float = 0.0,
                 name: str = "SCP/1 robot") -> None:
        if port is None and address is None:
            if world is None:
                raise ValueError("give the controller's address (a port or pyserial URL)")
            from devices.scp1.firmware import register_world

            address = register_world(f"world-{id(world):x}", world, time_scale=time_scale)
        self.name = name
        self.address = address or getattr(port, "port", "") or "<port>"
        self.baudrate = baudrate
        self.exchange_timeout_s = exchange_timeout_s
        self.home = home
        self._port = port
        self._given_port = port is not None
        self._traffic = Path(traffic_log) if traffic_log else None
        self._pending: deque[_Pending] = deque()
        self._lock = threading.Lock()  # one writer at a time; guards _pending
        self._reader: threading.Thread | None = None
        self._closing = threading.Event()
        self.alarms: list[str] = []
        self.banners: list[str] = []
        self.fault = ""  # the last fault that ended communication, if any
        self.steps_per_deg: FloatArray = np.zeros(0)
        self.limits_deg: FloatArray = np.zeros((0, 2))
        self._banner = threading.Event()
        self.move_watcher = MoveWatcher("scp1-move", STATUS_POLL_S, MOVE_TIMEOUT_S)

    # --- the line ---------------------------------------------------------------------
    def _log(self, direction: str, line: str) -> None:
        log.debug("%s %s", direction, line)
        if self._traffic is not None:
            with self._traffic.open("a", encoding="utf-8") as stream:
                stream.write(f"{time.time():.3f} {direction} {line}\n")

    def _read_lines(self) -> None:
        buffer = bytearray()
        port = self._port
        while not self._closing.is_set() and port is not None:
            try:
                chunk = port.read(max(1, port.in_waiting))
            except (serial.SerialException, OSError, TypeError, AttributeError) as error:
                self._lost(f"the connection to {self.address} was lost: {error}")
                return
            buffer += chunk
            while b"\n" in buffer:
                raw, _, rest = bytes(buffer).partition(b"\n")
                buffer = bytearray(rest)
                self._line(raw.decode("ascii", errors="replace").rstrip("\r"))

    def _line(self, line: str) -> None:
        self._log("<", line)
        if not line:
            return
        if line.startswith("ALARM:"):
            code = _code(line)
            self.alarms.append(f"ALARM:{code} {ALARMS.get(code, 'unknown alarm')}")
            return
        if line.startswith("SCP/1 "):
            self.banners.append(line)
            self._banner.set()
            return
        with self._lock:
            head = self._pending[0] if self._pending else None
        if head is None:
            self._log("?", f"unexpected line {line!r}")
            return
        if line == "ok" or re.fullmatch(r"error:\d+", line):
            head.reply = line
            with self._lock:
                self._pending.popleft()
            head.done.set()
        elif line.startswith(("<", "$", "[")):
            head.lines.append(line)
        else:
            head.reply = f"garbled:{line}"
            with self._lock:
                self._pending.popleft()
            head.done.set()

    def _lost(self, reason: str) -> None:
        self.fault = reason
        with self._lock:
            waiting, self._pending = list(self._pending), deque()
        for pending in waiting:
            pending.reply = f"lost:{reason}"
            pending.done.set()

    def exchange(self, command: str, timeout_s: float | None = None) -> Exchange:
        """Send one line and wait for its final reply."""
        port = self._port
        if port is None or self.fault:
            return Exchange(False, reason=self.fault or "not connected: connect first")
        pending = _Pending(command)
        with self._lock:
            self._pending.append(pending)
            try:
                self._log(">", command)
                port.write((command + "\n").encode("ascii"))
            except (serial.SerialException, OSError) as error:
                self._pending.remove(pending)
                self._lost(f"cannot write to {self.address}: {error}")
                return Exchange(False, reason=self.fault)
        wait = self.exchange_timeout_s if timeout_s is None else timeout_s
        if not pending.done.wait(wait):
            with self._lock:
                if pending in self._pending:
                    self._pending.remove(pending)
            return Exchange(False, reason=f"no reply to {command!r} within {wait:.1f} s "
                                          f"from {self.address}")
        reply = pending.reply or ""
        if reply == "ok":
            return Exchange(True, tuple(pending.lines))
        if reply.startswith("error:"):
            code = _code(reply)
            return Exchange(False, tuple(pending.lines),
                            f"{command!r} refused: error:{code} "
                            f"({ERRORS.get(code, 'unknown error')})")
        if reply.startswith("garbled:"):
            return Exchange(False, reason=f"garbled reply to {command!r}: "
                                          f"{reply.removeprefix('garbled:')!r}")
        return Exchange(False, reason=reply.removeprefix("lost:"))

    # --- Robot ------------------------------------------------------------------------
    def connect(self, timeout_s: float = 5.0) -> DeviceResult:
        """Open the port and start the controller; after a fault, reconnect from scratch."""
        if self._reader is not None and not self.fault:
            return DeviceResult.success()
        if self._reader is not None:
            self.close()
        self.fault = ""
        self._closing.clear()
        self._banner.clear()
        try:
            if not self._given_port:
                self._port = serial.serial_for_url(self.address, baudrate=self.baudrate,
                                                   timeout=READ_POLL_S)
        except (serial.SerialException, OSError, ValueError) as error:
            return DeviceResult.failure(f"cannot open {self.address}: {error}")
        self._reader = threading.Thread(target=self._read_lines, name="scp1-reader",
                                        daemon=True)
        self._reader.start()
        if not self._banner.wait(timeout_s):
            # A controller that was already running does not print its banner again.
            reset = self.exchange("$I", timeout_s)
            if not reset.ok:
                return DeviceResult.failure(f"no SCP/1 controller answers on {self.address}: "
                                            f"{reset.reason}")
        settings = self.exchange("$$")
        if not settings.ok:
            return DeviceResult.failure(f"cannot read the settings: {settings.reason}")
        parsed = _parse_settings(settings.lines)
        if parsed is None:
            return DeviceResult.failure(f"the settings of {self.address} are incomplete: "
                                        f"{list(settings.lines)}")
        self.steps_per_deg, self.limits_deg = parsed
        start = self.exchange("H", MOVE_TIMEOUT_S) if self.home else self.exchange("$X")
        if not start.ok:
            return DeviceResult.failure(f"cannot {'home' if self.home else 'unlock'} the "
                                        f"controller: {start.reason}")
        return DeviceResult.success()

    def joint_limits_rad(self) -> FloatArray:
        return np.radians(self.limits_deg)

    def read_joints(self, timeout_s: float = 2.0) -> JointReading:
        now = time.monotonic()
        status = self.exchange("?", timeout_s)
        if not status.ok:
            return JointReading(None, now, False, status.reason)
        for line in status.lines:
            match = _STATUS.match(line)
            if match:
                steps = np.array([int(v) for v in match.group(2).split(",")], dtype=float)
                if len(steps) != len(self.steps_per_deg):
                    break
                return JointReading(np.radians(steps / self.steps_per_deg), now)
        return JointReading(None, now, False, f"no position in the status reply "
                                              f"{list(status.lines)}")

    def move_to(self, joints_rad: FloatArray) -> MoveStatus:
        checked = checked_move(joints_rad, self.limits_deg, self.name, time.monotonic())
        if checked.done:
            return checked
        steps = np.round(np.degrees(checked.target_rad) * self.steps_per_deg).astype(int)
        started = self.exchange("MA " + " ".join(str(s) for s in steps))
        if not started.ok:
            self.stop()
            checked.finish(MoveState.FAILED, started.reason)
            return checked
        # The status's target is where the steps put the arm.
        status = MoveStatus(np.radians(steps / self.steps_per_deg), checked.started_s)
        return self.move_watcher.start(status, self._poll_move, self.stop)

    def _poll_move(self) -> Poll:
        """Moving until the status says Idle (the line stays free for a stop between polls)."""
        reply = self.exchange("?")
        state = next((m.group(1) for m in map(_STATUS.match, reply.lines) if m), None)
        if not reply.ok or state is None:
            return Poll.failed(reply.reason or f"no status in the reply {list(reply.lines)}")
        if state == "Idle":
            return ARRIVED
        if state == "Alarm":
            alarm = self.alarms[-1] if self.alarms else "an alarm"
            return Poll.failed(f"the controller raised {alarm}", stop_first=False)
        return STILL_MOVING

    def stop(self) -> DeviceResult:
        if self._port is None:
            return DeviceResult.success()
        stopped = self.exchange("S", min(self.exchange_timeout_s, 1.0))
        return DeviceResult.success() if stopped.ok else DeviceResult.failure(
            f"could not stop the arm: {stopped.reason}; use the emergency stop")

    def close(self) -> None:
        if self._port is not None and not self.fault:
            self.stop()
        self._closing.set()
        if self._reader is not None:
            self._reader.join(timeout=2.0)
        self._reader = None
        if self._port is not None and not self._given_port:
            with contextlib.suppress(serial.SerialException, OSError):
                self._port.close()
        self._port = None if not self._given_port else self._port


def _code(line: str) -> int:
    try:
        return int(line.split(":", 1)[1])
    except (IndexError, ValueError):
        return -1


def _parse_settings(lines: tuple[str, ...]) -> tuple[FloatArray, FloatArray] | None:
    values: dict[int, dict[str, float]] = {}
    for line in lines:
        match = _SETTING.match(line)
        if match:
            values.setdefault(int(match.group(1)), {})[match.group(2)] = float(match.group(3))
    joints = sorted(values)
    if not joints or joints != list(range(1, len(joints) + 1)):
        return None
    if any(not {"spd", "min", "max"} <= set(values[j]) or values[j]["spd"] <= 0
           for j in joints):
        return None
    spd = np.array([values[j]["spd"] for j in joints])
    limits = np.array([[values[j]["min"], values[j]["max"]] for j in joints])
    if not np.all(np.isfinite(limits)) or math.isnan(float(spd.sum())):
        return None
    return spd, limits

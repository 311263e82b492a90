"""The myCobot 280 driver, speaking the arm's native serial frames (as its Python SDK,
pymycobot, builds them): `FE FE <len> <command> <data...> FA`, with len = data bytes + 2;
angles as big-endian int16 of hundredths of a degree.

Commands used: POWER_ON 0x10, IS_POWER_ON 0x12 (reply 1 byte), GET_ANGLES 0x20 (reply six
angles), SEND_ANGLES 0x22 (six angles and a speed 1-100 %, no reply), STOP 0x29 (no reply),
IS_MOVING 0x2B (reply 1 byte), GET_ERROR_INFO 0x07 (reply 1 byte: 0 none, 1-6 joint n beyond
its limit, 16-19 collision protection, 32 no inverse kinematics solution, 33-34 no linear
path; others as the SDK documents). Joint limits (deg) are the SDK's for the myCobot and are
checked before anything is sent."""

from __future__ import annotations

import struct
import time
from functools import partial
from pathlib import Path
from typing import Any, Final

import numpy as np
import serial

from armcal.base.transforms import FloatArray
from devices.checks import checked_move
from devices.polling import ARRIVED, STILL_MOVING, MoveWatcher, Poll
from devices.protocols import DeviceResult, JointReading, MoveStatus
from devices.serial_link import LinkError, SerialLink, joint_reading, link_result

HEADER: Final = 0xFE
FOOTER: Final = 0xFA
GET_ERROR_INFO, POWER_ON, IS_POWER_ON = 0x07, 0x10, 0x12
GET_ANGLES, SEND_ANGLES, STOP, IS_MOVING = 0x20, 0x22, 0x29, 0x2B
LIMITS_DEG: Final = ((-165, 165), (-165, 165), (-165, 165), (-165, 165), (-165, 165),
                     (-175, 175))
ERRORS: Final = {**{n: f"joint {n} beyond its limit" for n in range(1, 7)},
                 **{n: "collision protection" for n in range(16, 20)},
                 32: "no inverse kinematics solution", 33: "no linear path", 34: "no linear path"}
REPLY_TIMEOUT_S: Final = 1.0
MOVE_TIMEOUT_S: Final = 60.0
POLL_S: Final = 0.05
IN_POSITION_DEG: Final = 0.5  # the servos settle to a few tenths of a degree


def frame(command: int, data: bytes = b"") -> bytes:
    return bytes([HEADER, HEADER, len(data) + 2, command]) + data + bytes([FOOTER])


def angles_data(degrees: FloatArray) -> bytes:
    return b"".join(struct.pack(">h", round(float(v) * 100)) for v in degrees)


class MyCobot280:
    def __init__(self, address: str | None = None, *, port: serial.SerialBase | None = None,
                 speed_percent: int = 30, traffic_log: str | Path | None = None,
                 name: str = "myCobot 280", **_: Any) -> None:
        if not 1 <= speed_percent <= 100:
            raise ValueError(f"speed must be 1..100 %, got {speed_percent}")
        self.name = name
        self.speed_percent = speed_percent
        self.link = SerialLink(address, port=port, traffic_log=traffic_log)
        self.limits_deg = np.array(LIMITS_DEG, dtype=float)
        self.move_watcher = MoveWatcher("mycobot-move", POLL_S, MOVE_TIMEOUT_S)

    # --- frames ---------------------------------------------------------------------------
    def _send(self, command: int, data: bytes = b"") -> None:
        self.link.write(frame(command, data))

    def _query(self, command: int, data: bytes = b"") -> bytes:
        """Send a frame and return the data of the reply to the same command."""
        with self.link.lock:
            self.link.flush_input()
            self._send(command, data)
            head = self.link.read_exact(4, REPLY_TIMEOUT_S)
            if head[0] != HEADER or head[1] != HEADER or head[3] != command or head[2] < 2:
                raise LinkError(f"garbled reply to command 0x{command:02X}: {head.hex(' ')}")
            body = self.link.read_exact(head[2] - 1, REPLY_TIMEOUT_S)
            if body[-1] != FOOTER:
                raise LinkError(f"garbled reply to command 0x{command:02X}: no frame end in "
                                f"{(head + body).hex(' ')}")
            return body[:-1]

    def _angles_deg(self) -> FloatArray:
        data = self._query(GET_ANGLES)
        if len(data) != 12:
            raise LinkError(f"expected six angles, got {len(data)} bytes: {data.hex(' ')}")
        return np.array(struct.unpack(">6h", data), dtype=float) / 100.0

    def error_information(self) -> tuple[int, str]:
        data = self._query(GET_ERROR_INFO)
        code = data[-1] if data else -1
        return code, ERRORS.get(code, "no error" if code == 0 else f"error {code}")

    # --- Robot ---------------------------------------------------------------------------
    def connect(self, timeout_s: float = 5.0) -> DeviceResult:
        try:
            self.link.open()
            with self.link.lock:
                self._send(POWER_ON)
            powered = self._query(IS_POWER_ON)
            if powered != b"\x01":
                return DeviceResult.failure(f"the myCobot does not report power on "
                                            f"({powered.hex()}); check its supply and the Atom")
        except LinkError as error:
            return DeviceResult.failure(str(error))
        return DeviceResult.success()

    def joint_limits_rad(self) -> FloatArray:
        return np.radians(self.limits_deg)

    def read_joints(self, timeout_s: float = 2.0) -> JointReading:
        return joint_reading(self._angles_deg)

    def move_to(self, joints_rad: FloatArray) -> MoveStatus:
        status = checked_move(joints_rad, self.limits_deg, "myCobot", time.monotonic())
        degrees = np.degrees(status.target_rad)
        # A move is one write: when that fails, the line cannot carry a stop either.
        return self.move_watcher.send_and_watch(status, partial(self._send_move, degrees),
                                                partial(self._poll_move, degrees), self.stop,
                                                stop_if_unsent=False)

    def _send_move(self, target_deg: FloatArray) -> None:
        with self.link.lock:
            self._send(SEND_ANGLES, angles_data(target_deg) + bytes([self.speed_percent]))

    def _poll_move(self, target_deg: FloatArray) -> Poll:
        """Moving until IS_MOVING says no; then at the target, or stopped short of it with
        the controller's error information as the reason."""
        if self._query(IS_MOVING) != b"\x00":
            return STILL_MOVING
        if np.all(np.abs(self._angles_deg() - target_deg) <= IN_POSITION_DEG):
            return ARRIVED
        code, text = self.error_information()
        return Poll.failed(f"the arm stopped short of the target (error information {code}: "
                           f"{text})")

    def stop(self) -> DeviceResult:
        if not self.link.is_open:
            return DeviceResult.success()
        def send_stop() -> None:
            with self.link.lock:
                self._send(STOP)

        return link_result(send_stop, "could not stop the myCobot: {error}")

    def close(self) -> None:
        self.link.close()

"""The Annin Robotics AR4 driver, speaking the ASCII protocol of the ar4_ros_driver Teensy
firmware (annin_ar4_firmware/AR4_teensy, version 2.1.0):

- handshake `STA<version>B<model>` -> `STA<version ok>B<firmware version>C<model ok>D<model>`;
- absolute joint move `MTA<deg>B<deg>...F<deg>` -> `ES<0|1>` (1: the E-stop is pressed);
- joint positions `JP` -> `JPA<deg>B<deg>...F<deg>`;
- limit-switch calibration `JC<sequence>` -> `JCA<steps>...F<steps>` or `ER: <reason>`;
- E-stop reset `RE` -> `ES<0|1>`;
- `ER: ...` errors; `DB:` (debug) and `WN:` (warning) lines may come before a reply.

The firmware acknowledges a move at once and reports no completion: the driver polls `JP`
until every joint is within a tolerance of the target. It has no stop command: a stop is a
move to where the arm stands. Joint limits (per model, from the firmware's tables) are
checked here before anything is sent."""

from __future__ import annotations

import re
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

PROTOCOL_VERSION: Final = "2.1.0"
JOINT_LETTERS: Final = "ABCDEF"
# Joint limits in degrees by model, as the firmware's JOINT_LIMIT_MIN / _MAX tables.
LIMITS_DEG: Final = {
    "mk1": ((-170, 170), (-42, 90), (-89, 52), (-165, 165), (-105, 105), (-155, 155)),
    "mk2": ((-170, 170), (-42, 90), (-89, 52), (-165, 165), (-105, 105), (-155, 155)),
    "mk3": ((-170, 170), (-42, 90), (-89, 52), (-180, 180), (-105, 105), (-180, 180)),
    "mk4": ((-170, 170), (-42, 90), (-89, 52), (-180, 180), (-105, 105), (-180, 180)),
    "mk5": ((-160, 160), (-42, 90), (-89, 52), (-180, 180), (-105, 105), (-180, 180)),
}
REPLY_TIMEOUT_S: Final = 2.0
CALIBRATION_TIMEOUT_S: Final = 90.0
MOVE_TIMEOUT_S: Final = 120.0
IN_POSITION_DEG: Final = 0.05  # the encoders read to about 0.01-0.02 deg
POLL_S: Final = 0.02
_NUMBER = r"(-?\d+(?:\.\d+)?)"
_POSITIONS = re.compile("^JP" + "".join(f"{letter}{_NUMBER}" for letter in JOINT_LETTERS) + "$")


class Ar4Robot:
    def __init__(self, address: str | None = None, *, port: serial.SerialBase | None = None,
                 model: str = "mk3", calibrate_on_connect: bool = False,
                 calibration_sequence: str = "0012345",
                 traffic_log: str | Path | None = None, name: str = "Annin AR4",
                 **_: Any) -> None:
        if model not in LIMITS_DEG:
            raise ValueError(f"unknown AR4 model {model!r}; choose one of "
                             f"{', '.join(LIMITS_DEG)}")
        self.name = name
        self.model = model
        self.calibrate_on_connect = calibrate_on_connect
        self.calibration_sequence = calibration_sequence
        self.link = SerialLink(address, port=port, traffic_log=traffic_log)
        self.limits_deg = np.array(LIMITS_DEG[model], dtype=float)
        self.firmware_version = ""
        self.warnings: list[str] = []
        self.move_watcher = MoveWatcher(
            "ar4-move", POLL_S, MOVE_TIMEOUT_S,
            f"the arm did not reach the target within {MOVE_TIMEOUT_S:.0f} s; stopped")

    # --- exchanges ------------------------------------------------------------------------
    def _request(self, line: str, expect: str, timeout_s: float = REPLY_TIMEOUT_S) -> str:
        """Send one line; the reply starting with `expect`, skipping debug and warning lines.
        Raises LinkError with the reason (an `ER:` reply names the firmware's)."""
        with self.link.lock:
            self.link.write((line + "\n").encode("ascii"))
            deadline = time.monotonic() + timeout_s
            while True:
                reply = self.link.read_line(max(0.0, deadline - time.monotonic()))
                if reply.startswith(("DB:", "WN:")):
                    if reply.startswith("WN:"):
                        self.warnings.append(reply[3:].strip())
                    continue
                if reply.startswith("ER:"):
                    raise LinkError(f"the AR4 refused {line[:2]}: {reply[3:].strip()}")
                if not reply.startswith(expect):
                    raise LinkError(f"garbled reply to {line[:2]}: {reply!r} "
                                    f"(expected {expect}...)")
                return reply

    def _positions_deg(self, timeout_s: float = REPLY_TIMEOUT_S) -> FloatArray:
        reply = self._request("JP", "JP", timeout_s)
        match = _POSITIONS.match(reply)
        if match is None:
            raise LinkError(f"garbled joint positions {reply!r}")
        return np.array([float(v) for v in match.groups()])

    def _move_line(self, degrees: FloatArray) -> str:
        return "MT" + "".join(f"{letter}{value:.4f}"
                              for letter, value in zip(JOINT_LETTERS, degrees, strict=True))

    def _check_estop(self, reply: str) -> None:
        if reply.strip() == "ES1":
            raise LinkError("the E-stop is pressed: release it, then reset it (reset_estop)")
        if reply.strip() != "ES0":
            raise LinkError(f"garbled E-stop state {reply!r}")

    # --- Robot --------------------------------------------------------------------------
    def connect(self, timeout_s: float = 5.0) -> DeviceResult:
        try:
            self.link.open()
            reply = self._request(f"STA{PROTOCOL_VERSION}B{self.model}", "ST", timeout_s)
            match = re.fullmatch(r"STA([01])B(.*)C([01])D(.*)", reply)
            if match is None:
                return DeviceResult.failure(f"garbled handshake reply {reply!r}")
            version_ok, version, model_ok, model = match.groups()
            self.firmware_version = version
            if version_ok != "1":
                return DeviceResult.failure(
                    f"the AR4 firmware is version {version}, the driver speaks "
                    f"{PROTOCOL_VERSION}: flash the matching firmware")
            if model_ok != "1":
                return DeviceResult.failure(f"the AR4 firmware does not know model "
                                            f"{self.model!r} (it answered {model!r})")
            if self.calibrate_on_connect:
                return self.calibrate()
            return DeviceResult.success()
        except LinkError as error:
            return DeviceResult.failure(str(error))

    def calibrate(self) -> DeviceResult:
        """Drive the joints to their limit switches (the firmware's JC routine)."""
        return link_result(
            partial(self._request, f"JC{self.calibration_sequence}", "JC",
                    CALIBRATION_TIMEOUT_S), "calibration failed: {error}")

    def reset_estop(self) -> DeviceResult:
        return link_result(lambda: self._check_estop(self._request("RE", "ES")))

    def joint_limits_rad(self) -> FloatArray:
        return np.radians(self.limits_deg)

    def read_joints(self, timeout_s: float = 2.0) -> JointReading:
        return joint_reading(partial(self._positions_deg, timeout_s))

    def move_to(self, joints_rad: FloatArray) -> MoveStatus:
        status = checked_move(joints_rad, self.limits_deg, "AR4", time.monotonic())
        degrees = np.degrees(status.target_rad)
        return self.move_watcher.send_and_watch(status, partial(self._send_move, degrees),
                                                partial(self._poll_move, degrees), self.stop)

    def _send_move(self, target_deg: FloatArray) -> None:
        self._check_estop(self._request(self._move_line(target_deg), "ES"))

    def _poll_move(self, target_deg: FloatArray) -> Poll:
        """Arrived when every joint reads within IN_POSITION_DEG of the target."""
        here = self._positions_deg()
        return ARRIVED if np.all(np.abs(here - target_deg) <= IN_POSITION_DEG) else STILL_MOVING

    def stop(self) -> DeviceResult:
        """Hold the arm where it stands (the firmware has no stop: move to here)."""
        if not self.link.is_open:
            return DeviceResult.success()
        return link_result(
            lambda: self._check_estop(self._request(self._move_line(self._positions_deg()),
                                                    "ES")),
            "could not stop the AR4: {error}; use the E-stop")

    def close(self) -> None:
        self.link.close()

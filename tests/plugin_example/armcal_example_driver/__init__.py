"""An example third-party robot driver: an arm that is wherever it was last told to be.

A driver is any class whose instances have the methods of
`armcal.acquisition.device_interfaces.Robot`;
it is registered under the entry point group `armcal.robots` (see pyproject.toml here) and
constructed with keyword options (`address=...` from `--robot-driver memory:ADDRESS`)."""

from __future__ import annotations

import time

import numpy as np

from armcal.acquisition.device_interfaces import DeviceResult, JointReading, MoveState, MoveStatus


class MemoryRobot:
    def __init__(self, address: str | None = None, joints: int = 6, **_: object) -> None:
        self.name = f"memory robot {address or ''}".strip()
        self._joints = np.zeros(joints)
        self._limits = np.tile(np.radians([-180.0, 180.0]), (joints, 1))

    def connect(self, timeout_s: float = 5.0) -> DeviceResult:
        return DeviceResult.success()

    def joint_limits_rad(self) -> np.ndarray:
        return self._limits.copy()

    def read_joints(self, timeout_s: float = 2.0) -> JointReading:
        return JointReading(self._joints.copy(), time.monotonic())

    def move_to(self, joints_rad: np.ndarray) -> MoveStatus:
        target = np.asarray(joints_rad, dtype=float)
        if target.shape != self._joints.shape:
            return MoveStatus.finished(target, time.monotonic(), MoveState.FAILED,
                                       f"expected {self._joints.size} joints")
        self._joints = target.copy()
        return MoveStatus.finished(target, time.monotonic(), MoveState.DONE)

    def stop(self) -> DeviceResult:
        return DeviceResult.success()

    def close(self) -> None:
        """Nothing to release."""

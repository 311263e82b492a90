"""A robot driver seen in the model's joint convention: the plan, the runner and the session
speak the model's joint angles; the driver speaks its controller's (the AR4 firmware's, the
myCobot's), which may count the joints in another order, direction or zero
(`RobotModel.controller`)."""

from __future__ import annotations

import numpy as np

from armcal.acquisition.device_interfaces import (
    DeviceResult,
    JointReading,
    MoveStatus,
    Robot,
)
from armcal.base.transforms import FloatArray
from armcal.model.robot import ControllerJoints


class ModelJointsRobot:
    """`Robot` in the model's joint angles over a driver in its controller's."""

    def __init__(self, driver: Robot, joints: ControllerJoints) -> None:
        self.driver = driver
        self.joints = joints
        self.name = driver.name

    def connect(self, timeout_s: float = 5.0) -> DeviceResult:
        return self.driver.connect(timeout_s)

    def joint_limits_rad(self) -> FloatArray:
        return self.joints.limits_to_model(self.driver.joint_limits_rad())

    def read_joints(self, timeout_s: float = 2.0) -> JointReading:
        reading = self.driver.read_joints(timeout_s)
        if reading.joints_rad is None:
            return reading
        return JointReading(self.joints.to_model(reading.joints_rad), reading.timestamp_s,
                            reading.ok, reading.reason)

    def move_to(self, joints_rad: FloatArray) -> MoveStatus:
        """The driver's move to the controller's angles of `joints_rad`; the status returned
        names the model's target and ends when the driver's does."""
        inner = self.driver.move_to(self.joints.to_controller(np.asarray(joints_rad, float)))
        status = MoveStatus(np.asarray(joints_rad, dtype=float), inner.started_s)
        inner.add_callback(lambda done: status.finish(done.state, done.reason))
        return status

    def stop(self) -> DeviceResult:
        return self.driver.stop()

    def close(self) -> None:
        self.driver.close()

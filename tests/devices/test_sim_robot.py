import math
import time

import numpy as np
import pytest

from armcal.model.rig import Rig
from armcal.model.robot import RobotModel
from armcal.sim.simulation import Mechanics, SimWorld
from devices.protocols import MoveState, Robot
from devices.sim.robot import SimRobot
from tests.conftest import ROOT

RIG = Rig.load(ROOT / "resources" / "rigs" / "rm101.json")


@pytest.fixture
def robot(rm101: RobotModel) -> SimRobot:
    device = SimRobot(SimWorld(rm101, RIG))
    assert device.connect().ok
    return device


def test_is_a_robot(robot: SimRobot) -> None:
    assert isinstance(robot, Robot)


def test_move_returns_status_and_updates_readings(robot: SimRobot) -> None:
    status = robot.move_to(np.radians([10, 20, -30, 0, 0]))
    assert status.wait(1.0) is MoveState.DONE and status.ok
    reading = robot.read_joints()
    assert reading.ok
    np.testing.assert_allclose(reading.joints_rad, np.radians([10, 20, -30, 0, 0]))  # type: ignore[arg-type]


def test_limits_checked_before_moving(robot: SimRobot) -> None:
    status = robot.move_to(np.radians([0, 0, 0, 0, 200]))
    assert status.state is MoveState.FAILED and "wrist_roll" in status.reason
    np.testing.assert_allclose(robot.read_joints().joints_rad, 0.0)  # type: ignore[arg-type]
    assert robot.move_to(np.zeros(3)).state is MoveState.FAILED


def test_disconnect_fault(robot: SimRobot) -> None:
    robot.world.faults.disconnect_after_moves = 1
    assert robot.move_to(np.zeros(5)).ok
    status = robot.move_to(np.radians([5, 0, 0, 0, 0]))
    assert status.state is MoveState.FAILED and "disconnected" in status.reason
    reading = robot.read_joints()
    assert not reading.ok and "not connected" in reading.reason
    assert not robot.connect().ok
    robot.world.faults.disconnect_after_moves = None
    assert robot.connect().ok


def test_realtime_move_can_be_stopped(rm101: RobotModel) -> None:
    world = SimWorld(rm101, RIG, mechanics=Mechanics(speed_rad_s=math.radians(10)))
    device = SimRobot(world, realtime_factor=1.0)
    device.connect()
    status = device.move_to(np.radians([30, 0, 0, 0, 0]))  # 3 s of motion
    assert not status.done
    assert device.stop().ok
    assert status.wait(1.0) is MoveState.STOPPED
    np.testing.assert_allclose(device.read_joints().joints_rad, 0.0)  # type: ignore[arg-type]


def test_realtime_move_finishes(rm101: RobotModel) -> None:
    world = SimWorld(rm101, RIG, mechanics=Mechanics(settle_s=0.0))
    device = SimRobot(world, realtime_factor=0.05)
    device.connect()
    start = time.monotonic()
    status = device.move_to(np.radians([5, 0, 0, 0, 0]))
    assert status.wait(5.0) is MoveState.DONE
    assert time.monotonic() - start < 5.0
    seen: list[MoveState] = []
    status.add_callback(lambda s: seen.append(s.state))
    assert seen == [MoveState.DONE]


def test_wait_timeout_fails_status(rm101: RobotModel) -> None:
    world = SimWorld(rm101, RIG, mechanics=Mechanics(speed_rad_s=math.radians(1)))
    device = SimRobot(world, realtime_factor=1.0)
    device.connect()
    status = device.move_to(np.radians([30, 0, 0, 0, 0]))
    assert status.wait(0.05) is MoveState.FAILED and "did not finish" in status.reason
    device.close()

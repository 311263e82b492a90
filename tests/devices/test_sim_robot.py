import math
import threading
from collections.abc import Callable

import numpy as np
import pytest

from armcal.model.rig import Rig
from armcal.model.robot import RobotModel
from armcal.sim.simulation import Mechanics, SimWorld
from devices.protocols import MoveState, Robot
from devices.sim.robot import SimRobot, start_timer
from tests.conftest import ROOT

RIG = Rig.load(ROOT / "resources" / "rigs" / "rm101.json")


class _Timer:
    def __init__(self, delay_s: float, action: Callable[[], None]) -> None:
        self.delay_s = delay_s
        self.action = action
        self.cancelled = False

    def cancel(self) -> None:
        self.cancelled = True

    def fire(self) -> None:
        """What a real timer does when its time comes (even one cancelled too late)."""
        self.action()


class _Timers:
    """Timers that fire only when the test says so, in place of the wall clock's."""

    def __init__(self) -> None:
        self.started: list[_Timer] = []

    def __call__(self, delay_s: float, action: Callable[[], None]) -> _Timer:
        timer = _Timer(delay_s, action)
        self.started.append(timer)
        return timer


def _paced(world: SimWorld, realtime_factor: float) -> tuple[SimRobot, _Timers]:
    device = SimRobot(world, realtime_factor=realtime_factor)
    timers = _Timers()
    device.start_timer = timers
    assert device.connect().ok
    return device, timers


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
    device, timers = _paced(world, realtime_factor=1.0)
    status = device.move_to(np.radians([30, 0, 0, 0, 0]))  # 3 s of motion and the settling
    [timer] = timers.started
    assert timer.delay_s == pytest.approx(3.0 + world.mechanics.settle_s)
    assert not status.done
    assert device.stop().ok
    assert timer.cancelled and status.state is MoveState.STOPPED
    timer.fire()  # a timer that fires as it is cancelled leaves the stopped arm alone
    assert status.state is MoveState.STOPPED
    np.testing.assert_allclose(device.read_joints().joints_rad, 0.0)  # type: ignore[arg-type]


def test_realtime_move_finishes(rm101: RobotModel) -> None:
    world = SimWorld(rm101, RIG, mechanics=Mechanics(settle_s=0.0))
    device, timers = _paced(world, realtime_factor=0.05)
    status = device.move_to(np.radians([5, 0, 0, 0, 0]))
    [timer] = timers.started
    # The move takes its simulated duration times the factor in wall time.
    assert timer.delay_s == pytest.approx(0.05 * math.radians(5) / world.mechanics.speed_rad_s)
    assert not status.done
    timer.fire()
    assert status.state is MoveState.DONE
    np.testing.assert_allclose(device.read_joints().joints_rad,  # type: ignore[arg-type]
                               np.radians([5, 0, 0, 0, 0]))
    seen: list[MoveState] = []
    status.add_callback(lambda s: seen.append(s.state))
    assert seen == [MoveState.DONE]


def test_the_move_timer_runs_on_the_wall_clock() -> None:
    fired = threading.Event()
    timer = start_timer(0.0, fired.set)
    assert fired.wait(5.0)
    timer.cancel()


def test_wait_timeout_fails_status(rm101: RobotModel) -> None:
    world = SimWorld(rm101, RIG, mechanics=Mechanics(speed_rad_s=math.radians(1)))
    device, timers = _paced(world, realtime_factor=1.0)
    status = device.move_to(np.radians([30, 0, 0, 0, 0]))  # its timer never fires
    assert status.wait(0.05) is MoveState.FAILED and "did not finish" in status.reason
    device.close()
    assert timers.started[0].cancelled

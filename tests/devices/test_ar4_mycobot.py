"""The AR4 and myCobot drivers against scripted exchanges in their firmware's formats (the
AR4 Teensy firmware of ar4_ros_driver 2.1.0; the myCobot frames as pymycobot builds them).
Each test fails if the driver sends anything else or leaves an expected exchange unused."""

from __future__ import annotations

import json
import struct
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from armcal.model.robot import RobotModel
from armcal.service import DriverSpec, in_model_joints
from devices.ar4.driver import Ar4Robot
from devices.mycobot.driver import (
    GET_ANGLES,
    GET_ERROR_INFO,
    IS_MOVING,
    IS_POWER_ON,
    POWER_ON,
    SEND_ANGLES,
    STOP,
    MyCobot280,
    frame,
)
from devices.protocols import MoveState, Robot
from tests.devices.fake_clock import FakeClock
from tests.devices.scripted_port import ScriptedPort

ROBOTS = Path(__file__).resolve().parents[2] / "resources" / "robots"
HANDSHAKE = (b"STA2.1.0Bmk3\n", b"STA1B2.1.0C1Dmk3\r\n")
AT_ZERO = b"JPA0.000000B0.000000C0.000000D0.000000E0.000000F0.000000\r\n"


def test_ar4_handshake_move_and_read() -> None:
    port = ScriptedPort([
        HANDSHAKE,
        (b"MTA10.0000B-20.0000C5.5000D0.0000E90.0000F-1.2500\n", b"ES0\r\n"),
        (b"JP\n", b"JPA4.000000B-8.000000C2.000000D0.000000E40.000000F0.000000\r\n"),
        (b"JP\n", b"DB: moving\r\nJPA10.000000B-20.000000C5.500000D0.000000E90.000000"
                  b"F-1.250000\r\n"),
        (b"JP\n", b"JPA10.000000B-20.000000C5.500000D0.000000E90.000000F-1.250000\r\n"),
    ])
    robot = Ar4Robot(port=port, model="mk3")
    assert isinstance(robot, Robot)
    assert robot.connect().ok and robot.firmware_version == "2.1.0"
    status = robot.move_to(np.radians([10.0, -20.0, 5.5, 0.0, 90.0, -1.25]))
    assert status.wait(5.0) is MoveState.DONE
    reading = robot.read_joints()
    assert reading.ok and np.allclose(np.degrees(reading.joints_rad),
                                      [10.0, -20.0, 5.5, 0.0, 90.0, -1.25])
    port.check()


def test_ar4_refuses_a_joint_beyond_its_model_limits_without_sending() -> None:
    port = ScriptedPort([HANDSHAKE])
    robot = Ar4Robot(port=port, model="mk3")
    assert robot.connect().ok
    status = robot.move_to(np.radians([0.0, 95.0, 0.0, 0.0, 0.0, 0.0]))
    assert status.state is MoveState.FAILED and "joint 2 at 95.000 deg" in status.reason
    port.check()


def test_ar4_version_mismatch_names_both_versions() -> None:
    port = ScriptedPort([(b"STA2.1.0Bmk3\n", b"STA0B2.0.1C1Dmk3\r\n")])
    result = Ar4Robot(port=port).connect()
    assert not result.ok and "2.0.1" in result.reason and "2.1.0" in result.reason
    port.check()


def test_ar4_estop_and_error_replies_fail_the_move_and_stop() -> None:
    port = ScriptedPort([
        HANDSHAKE,
        (b"MTA1.0000B0.0000C0.0000D0.0000E0.0000F0.0000\n", b"ES1\r\n"),
        (b"JP\n", AT_ZERO),  # the stop: hold where it stands
        (b"MTA0.0000B0.0000C0.0000D0.0000E0.0000F0.0000\n", b"ES1\r\n"),
        (b"RE\n", b"ES0\r\n"),
        (b"MTA1.0000B0.0000C0.0000D0.0000E0.0000F0.0000\n",
         b"ER: panic, joint A value 1.0 out of range\r\n"),
        (b"JP\n", AT_ZERO),
        (b"MTA0.0000B0.0000C0.0000D0.0000E0.0000F0.0000\n", b"ES0\r\n"),
    ])
    robot = Ar4Robot(port=port)
    assert robot.connect().ok
    pressed = robot.move_to(np.radians([1.0, 0, 0, 0, 0, 0]))
    assert pressed.state is MoveState.FAILED and "E-stop is pressed" in pressed.reason
    assert robot.reset_estop().ok
    refused = robot.move_to(np.radians([1.0, 0, 0, 0, 0, 0]))
    assert refused.state is MoveState.FAILED and "out of range" in refused.reason
    port.check()


def test_ar4_stops_a_move_that_does_not_arrive_in_time() -> None:
    short = b"JPA1.000000B0.000000C0.000000D0.000000E0.000000F0.000000\r\n"
    port = ScriptedPort([
        HANDSHAKE,
        (b"MTA10.0000B0.0000C0.0000D0.0000E0.0000F0.0000\n", b"ES0\r\n"),
        *[(b"JP\n", short)] * 4,  # polled at 0, 50, 100 and 150 s: still at 1 deg
        (b"JP\n", short),  # the stop: hold where it stands
        (b"MTA1.0000B0.0000C0.0000D0.0000E0.0000F0.0000\n", b"ES0\r\n"),
    ])
    robot = Ar4Robot(port=port)
    clock = FakeClock()
    robot.move_watcher = replace(robot.move_watcher, interval_s=50.0, clock=clock,
                                 sleep=clock.sleep)
    assert robot.connect().ok
    status = robot.move_to(np.radians([10.0, 0, 0, 0, 0, 0]))
    assert status.wait(5.0) is MoveState.FAILED
    assert status.reason == "the arm did not reach the target within 120 s; stopped"
    port.check()


def test_ar4_calibration_and_its_failure() -> None:
    port = ScriptedPort([
        HANDSHAKE,
        (b"JC0012345\n", b"JCA7555B2333C4944D8960E2295F4000\r\n"),
        (b"JC0012345\n", b"ER: Failed to move to limit switches.\r\n"),
    ])
    robot = Ar4Robot(port=port)
    assert robot.connect().ok
    assert robot.calibrate().ok
    failed = robot.calibrate()
    assert not failed.ok and "limit switches" in failed.reason
    port.check()


def _angles(*degrees: float) -> bytes:
    return b"".join(struct.pack(">h", round(d * 100)) for d in degrees)


def test_mycobot_frames_connect_move_and_read() -> None:
    target = (10.0, -20.5, 30.25, 0.0, -45.0, 90.0)
    port = ScriptedPort([
        (frame(POWER_ON), b""),
        (frame(IS_POWER_ON), frame(IS_POWER_ON, b"\x01")),
        (frame(SEND_ANGLES, _angles(*target) + bytes([30])), b""),
        (frame(IS_MOVING), frame(IS_MOVING, b"\x01")),
        (frame(IS_MOVING), frame(IS_MOVING, b"\x00")),
        (frame(GET_ANGLES), frame(GET_ANGLES, _angles(*target))),
        (frame(GET_ANGLES), frame(GET_ANGLES, _angles(*target))),
    ])
    robot = MyCobot280(port=port, speed_percent=30)
    assert isinstance(robot, Robot)
    assert robot.connect().ok
    status = robot.move_to(np.radians(target))
    assert status.wait(5.0) is MoveState.DONE
    reading = robot.read_joints()
    assert reading.ok and np.allclose(np.degrees(reading.joints_rad), target)
    port.check()
    assert frame(GET_ANGLES) == bytes([0xFE, 0xFE, 0x02, 0x20, 0xFA])  # the SDK's bytes


def test_mycobot_stopping_short_reports_the_error_information_and_stops() -> None:
    port = ScriptedPort([
        (frame(POWER_ON), b""),
        (frame(IS_POWER_ON), frame(IS_POWER_ON, b"\x01")),
        (frame(SEND_ANGLES, _angles(0, 0, 0, 0, 0, 170) + bytes([30])), b""),
        (frame(IS_MOVING), frame(IS_MOVING, b"\x00")),
        (frame(GET_ANGLES), frame(GET_ANGLES, _angles(0, 0, 0, 0, 0, 120))),
        (frame(GET_ERROR_INFO), frame(GET_ERROR_INFO, b"\x06")),
        (frame(STOP), b""),
    ])
    robot = MyCobot280(port=port)
    assert robot.connect().ok
    status = robot.move_to(np.radians([0, 0, 0, 0, 0, 170]))
    assert status.wait(5.0) is MoveState.FAILED
    assert "joint 6 beyond its limit" in status.reason
    port.check()


def test_mycobot_stops_a_move_that_does_not_end_in_time() -> None:
    target = (10.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    port = ScriptedPort([
        (frame(POWER_ON), b""),
        (frame(IS_POWER_ON), frame(IS_POWER_ON, b"\x01")),
        (frame(SEND_ANGLES, _angles(*target) + bytes([30])), b""),
        *[(frame(IS_MOVING), frame(IS_MOVING, b"\x01"))] * 3,  # polled at 0, 40 and 80 s
        (frame(STOP), b""),
    ])
    robot = MyCobot280(port=port)
    clock = FakeClock()
    robot.move_watcher = replace(robot.move_watcher, interval_s=40.0, clock=clock,
                                 sleep=clock.sleep)
    assert robot.connect().ok
    status = robot.move_to(np.radians(target))
    assert status.wait(5.0) is MoveState.FAILED
    assert status.reason == "the move did not end within 60 s; stopped"
    port.check()


@pytest.mark.parametrize("reply", [b"", frame(IS_POWER_ON, b"\x00"),
                                   bytes([0xFE, 0xFE, 0x03, 0x99, 0x01, 0xFA])])
def test_mycobot_connect_faults_have_reasons(reply: bytes) -> None:
    port = ScriptedPort([(frame(POWER_ON), b""), (frame(IS_POWER_ON), reply)])
    result = MyCobot280(port=port).connect()
    assert not result.ok
    assert any(word in result.reason for word in ("no reply", "power on", "garbled"))
    port.check()


def test_mycobot_refuses_beyond_the_sdk_limits_without_sending() -> None:
    port = ScriptedPort([(frame(POWER_ON), b""),
                         (frame(IS_POWER_ON), frame(IS_POWER_ON, b"\x01"))])
    robot = MyCobot280(port=port)
    assert robot.connect().ok
    status = robot.move_to(np.radians([0, 0, 0, 0, 0, 180]))
    assert status.state is MoveState.FAILED and "joint 6 at 180.000 deg" in status.reason
    port.check()


def test_the_ar4_model_joints_reach_the_firmware_in_its_convention() -> None:
    """A controller that counts joint 1 from a switch 170 deg away and joint 3 the other way
    (ar4_ros_driver's joint offsets): the plan's model angles leave as the firmware's, its
    readings come back as the model's, and its limits are the model joints'."""
    document = json.loads((ROBOTS / "ar4.json").read_text(encoding="utf-8"))
    document["controller"].update(direction=[1, 1, -1, 1, 1, 1],
                                  zero_deg=[-170.0, 0, 0, 0, 0, 0])
    model = RobotModel.from_dict(document)
    port = ScriptedPort([
        HANDSHAKE,
        (b"MTA-160.0000B-20.0000C-5.5000D0.0000E90.0000F-1.2500\n", b"ES0\r\n"),
        (b"JP\n", b"JPA-160.000000B-20.000000C-5.500000D0.000000E90.000000F-1.250000\r\n"),
        (b"JP\n", b"JPA-160.000000B-20.000000C-5.500000D0.000000E90.000000F-1.250000\r\n"),
    ])
    robot = in_model_joints(Ar4Robot(port=port, model="mk3"), model,
                            DriverSpec("ar4", "/dev/ttyACM0"))
    assert robot.connect().ok
    status = robot.move_to(np.radians([10.0, -20.0, 5.5, 0.0, 90.0, -1.25]))
    assert status.wait(5.0) is MoveState.DONE
    assert np.allclose(np.degrees(status.target_rad), [10.0, -20.0, 5.5, 0.0, 90.0, -1.25])
    reading = robot.read_joints()
    assert reading.ok and np.allclose(np.degrees(reading.joints_rad),
                                      [10.0, -20.0, 5.5, 0.0, 90.0, -1.25])
    limits = np.degrees(robot.joint_limits_rad())
    assert np.allclose(limits[0], [0.0, 340.0]) and np.allclose(limits[2], [-52.0, 89.0])
    port.check()


@pytest.mark.parametrize("name", ["ar4", "mycobot280"])
def test_the_shipped_arms_say_how_their_controllers_count(name: str) -> None:
    """Their firmware counts the joints as the maker's description does (the source says
    which); the simulated rig, without an address, is never translated."""
    model = RobotModel.load(ROBOTS / f"{name}.json")
    assert model.controller is not None and model.controller.source
    joints = np.radians([10.0, -20.0, 5.5, 3.0, 40.0, -1.25])
    assert np.allclose(model.controller.to_controller(joints), joints)
    sim = object()
    assert in_model_joints(sim, model, DriverSpec("sim")) is sim  # type: ignore[arg-type]

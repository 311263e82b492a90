"""Forward kinematics against independent implementations (Robotics Toolbox for Python)."""

import math
from dataclasses import replace

import numpy as np
import pytest
import roboticstoolbox as rtb
from spatialmath import SE3

from armcal.base.transforms import rot_x, rot_y, rot_z, trans
from armcal.model.kinematics import forward, forward_batch, forward_frames, frame_positions
from armcal.model.robot import Base, JointVectorError, RobotModel
from tests.conftest import random_robot

TOLERANCE_MM = 1e-9


def _standard_dh(model: RobotModel) -> rtb.DHRobot:
    """The same robot as a standard-DH DHRobot (valid for gamma = 0)."""
    assert all(link.gamma == 0.0 for link in model.links)
    robot = rtb.DHRobot([
        rtb.RevoluteDH(d=link.r, a=link.l, alpha=link.alpha, offset=link.theta_offset)
        for link in model.links
    ])
    robot.base = SE3(model.base.transform(), check=False)
    robot.tool = SE3(model.tool.transform(), check=False)
    return robot


def _ets_with_gamma(model: RobotModel) -> rtb.ETS:
    """The modified-DH chain as an elementary transform sequence with an extra Ry."""
    sequence = rtb.ETS(rtb.ET.SE3(SE3(model.base.transform(), check=False)))
    for index, link in enumerate(model.links):
        sequence *= (rtb.ET.Rz(jindex=index) * rtb.ET.Rz(link.theta_offset) * rtb.ET.tz(link.r)
                     * rtb.ET.tx(link.l) * rtb.ET.Rx(link.alpha) * rtb.ET.Ry(link.gamma))
    return sequence * rtb.ET.SE3(SE3(model.tool.transform(), check=False))


def _random_joints(model: RobotModel, rng: np.random.Generator, count: int) -> np.ndarray:
    limits = model.limits_rad
    return rng.uniform(limits[:, 0], limits[:, 1], size=(count, model.dof))


def test_puma560_matches_the_toolbox_model() -> None:
    """Our puma560.json against the Toolbox's own Puma560 (metres there, mm here)."""
    model = RobotModel.load("resources/robots/puma560.json")
    reference = rtb.models.DH.Puma560()
    rng = np.random.default_rng(560)
    for joints in _random_joints(model, rng, 50):
        expected = reference.fkine(joints).A
        got = forward(model, joints)
        np.testing.assert_allclose(got[:3, :3], expected[:3, :3], atol=1e-12)
        np.testing.assert_allclose(got[:3, 3], expected[:3, 3] * 1000.0, atol=2e-6)


def test_puma560_published_ready_pose() -> None:
    """Toolbox 'qz' pose: flange at (452.1, -150.05, 1103.63) mm (d1 + a2 ... by hand)."""
    model = RobotModel.load("resources/robots/puma560.json")
    pose = forward(model, np.zeros(6))
    np.testing.assert_allclose(pose[:3, 3], [431.8 + 20.3, -150.05, 671.83 + 431.8], atol=1e-9)


def test_shipped_robots_match_standard_dh(shipped_robot: RobotModel) -> None:
    reference = _standard_dh(shipped_robot)
    rng = np.random.default_rng(1)
    for joints in _random_joints(shipped_robot, rng, 100):
        np.testing.assert_allclose(forward(shipped_robot, joints), reference.fkine(joints).A,
                                   atol=TOLERANCE_MM)


@pytest.mark.parametrize("seed", range(10))
def test_random_geometry_matches_standard_dh(seed: int) -> None:
    rng = np.random.default_rng(seed)
    model = random_robot(rng, dof=int(rng.integers(2, 8)), with_gamma=False)
    reference = _standard_dh(model)
    for joints in _random_joints(model, rng, 20):
        np.testing.assert_allclose(forward(model, joints), reference.fkine(joints).A,
                                   atol=TOLERANCE_MM)


@pytest.mark.parametrize("seed", range(10))
def test_gamma_matches_toolbox_ets_and_composed_matrices(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    model = random_robot(rng, dof=6, with_gamma=True)
    sequence = _ets_with_gamma(model)
    for joints in _random_joints(model, rng, 20):
        composed = model.base.transform()
        for link, q in zip(model.links, joints, strict=True):
            composed = composed @ (rot_z(q + link.theta_offset) @ trans(0, 0, link.r)
                                   @ trans(link.l, 0, 0) @ rot_x(link.alpha) @ rot_y(link.gamma))
        composed = composed @ model.tool.transform()
        got = forward(model, joints)
        np.testing.assert_allclose(got, composed, atol=TOLERANCE_MM)
        np.testing.assert_allclose(got, sequence.fkine(joints).A, atol=TOLERANCE_MM)


def test_tilted_base_is_trans_u_rotx_roty_trans_v(rm101: RobotModel) -> None:
    base = Base(u=(10.0, 20.0, 30.0), twist=0.01, skew=-0.02, v=(1.0, 2.0, 3.0))
    tilted = replace(rm101, base=base)
    expected = (trans(10, 20, 30) @ rot_x(0.01) @ rot_y(-0.02) @ trans(1, 2, 3)
                @ forward(rm101, np.zeros(5)))
    np.testing.assert_allclose(forward(tilted, np.zeros(5)), expected, atol=1e-12)


def test_rm101_zero_pose_is_stretched_horizontally(rm101: RobotModel) -> None:
    pose = forward(rm101, np.zeros(5))
    np.testing.assert_allclose(pose[:3, 3], [200 + 150 + 100, 0, 250], atol=1e-12)
    np.testing.assert_allclose(pose[:3, 2], [1, 0, 0], atol=1e-12)  # hand along the forearm
    upright = forward(rm101, np.radians([0, 90, 0, 0, 0]))
    np.testing.assert_allclose(upright[:3, 3], [0, 0, 250 + 450], atol=1e-9)


def test_frames_are_the_chain(shipped_robot: RobotModel) -> None:
    joints = np.linspace(-0.5, 0.5, shipped_robot.dof)
    frames = forward_frames(shipped_robot, joints)
    assert [f.name for f in frames] == ["base", *[k.name for k in shipped_robot.links], "tool"]
    np.testing.assert_allclose(frames[-1].matrix, forward(shipped_robot, joints), atol=1e-12)
    np.testing.assert_allclose(frames[-2].matrix, forward(shipped_robot, joints,
                                                          include_tool=False), atol=1e-12)
    for before, link, after, q in zip(frames, shipped_robot.links, frames[1:], joints,
                                      strict=False):
        np.testing.assert_allclose(after.matrix, before.matrix @ link.transform(q), atol=1e-9)
    assert frame_positions(frames).shape == (len(frames), 3)


def test_batch_equals_single_pose(shipped_robot: RobotModel) -> None:
    rng = np.random.default_rng(7)
    joints = _random_joints(shipped_robot, rng, 200)
    batch = forward_batch(shipped_robot, joints)
    for q, pose in zip(joints, batch, strict=True):
        np.testing.assert_allclose(pose, forward(shipped_robot, q), atol=1e-10)
    flange = forward_batch(shipped_robot, joints[:3], include_tool=False)
    np.testing.assert_allclose(flange[1], forward(shipped_robot, joints[1], include_tool=False),
                               atol=1e-10)
    assert forward_batch(shipped_robot, joints[0]).shape == (1, 4, 4)


def test_batch_rejects_wrong_joint_count(rm101: RobotModel) -> None:
    with pytest.raises(JointVectorError, match="6 value"):
        forward_batch(rm101, np.zeros((4, 6)))


def test_joint_turns_about_previous_z(rm101: RobotModel) -> None:
    """Joint k rotates about z_{k-1}: turning the shoulder keeps link1's z axis fixed."""
    joints = np.radians([20, 10, 30, 0, 0])
    moved = joints.copy()
    moved[1] += math.radians(15)
    before = forward_frames(rm101, joints)
    after = forward_frames(rm101, moved)
    np.testing.assert_allclose(before[1].matrix, after[1].matrix, atol=1e-12)
    axis = before[1].matrix[:3, 2]
    elbow_before = before[2].matrix[:3, 3] - before[1].matrix[:3, 3]
    elbow_after = after[2].matrix[:3, 3] - after[1].matrix[:3, 3]
    assert np.dot(np.cross(elbow_before, elbow_after), axis) > 0

"""Chapters 2 and 3: which parameter errors matter, and where twist and skew show most."""

import math
from dataclasses import replace

import numpy as np
import pytest

from armcal.kinematics import forward
from armcal.robot import RobotModel
from armcal.sensitivity import axis_q, parameter_sensitivity, planar_q, q_extrema


def test_rm101_angular_parameters_dominate(rm101: RobotModel) -> None:
    report = parameter_sensitivity(rm101)
    assert report.max_length_error_mm == pytest.approx(0.1)
    # 0.1 deg over the arm's reach against 0.1 mm: reach * 0.001745 / 0.1.
    assert report.angular_to_length_ratio == pytest.approx(
        report.reach_mm * math.radians(0.1) / 0.1, rel=0.02)
    assert report.angular_to_length_ratio > 10
    # The thesis's figure, 0.1 deg x 1000 mm / 0.1 mm = 17.5 (it rounds 0.00175 rad up to 0.002
    # and says 20x), is what the ratio scales to for a 1 m reach.
    assert report.ratio_for_1m_reach == pytest.approx(17.45, rel=0.03)
    body = {row.parameter: row for row in report.rows}
    assert body["base.twist"].max_tool_error_mm > body["link4.alpha"].max_tool_error_mm


def test_sensitivity_rows_agree_with_finite_pose_changes(rm101: RobotModel) -> None:
    report = parameter_sensitivity(rm101, max_poses=3000)
    for row in report.rows:
        joints = np.radians(row.at_joints_deg)
        step = math.radians(0.1) if row.angular else 0.1
        moved = forward(rm101.with_parameter_deltas({row.parameter: step}), joints)
        displacement = np.linalg.norm(moved[:3, 3] - forward(rm101, joints)[:3, 3])
        assert displacement == pytest.approx(row.max_tool_error_mm, rel=1e-3, abs=1e-9)


def test_report_document(shipped_robot: RobotModel) -> None:
    document = parameter_sensitivity(shipped_robot, max_poses=500).to_dict()
    assert {"rows", "angular_to_length_ratio"} <= set(document)
    assert {"parameter", "unit_error", "max_tool_error_mm"} <= set(document["rows"][0])
    assert len(document["rows"]) == len(shipped_robot.parameter_names())



@pytest.mark.parametrize("kind", ["twist", "skew"])
def test_generic_q_equals_closed_form_for_rm101(rm101: RobotModel, kind: str) -> None:
    """With the wrist straight the tool extends the forearm: l3 = 150 + 100 mm."""
    rng = np.random.default_rng(4)
    theta2, theta3 = rng.uniform(-np.pi, np.pi, (2, 200))
    joints = np.zeros((200, 5))
    joints[:, 1], joints[:, 2] = theta2, theta3
    generic = axis_q(rm101, 0, kind, joints)  # type: ignore[arg-type]
    np.testing.assert_allclose(generic, planar_q(kind, 200.0, 250.0, theta2, theta3),  # type: ignore[arg-type]
                               atol=1e-9)


@pytest.mark.parametrize("kind", ["twist", "skew"])
def test_q_is_the_displacement_along_the_axis(rm101: RobotModel, kind: str) -> None:
    """Independent check: tilt the shoulder axis by h and measure the tool motion along it."""
    joints = np.radians([0, 35, -20, 0, 0])
    h = 1e-6
    parameter = "link1.alpha" if kind == "twist" else "link1.gamma"
    moved = forward(rm101.with_parameter_deltas({parameter: h}), joints)[:3, 3]
    back = forward(rm101.with_parameter_deltas({parameter: -h}), joints)[:3, 3]
    axis = (forward(replace(rm101, links=rm101.links[:1]), joints[:1], include_tool=False)
            [:3, 2])
    numeric = np.dot(moved - back, axis) / (2 * h)
    assert axis_q(rm101, 0, kind, joints[None, :])[0] == pytest.approx(numeric, rel=1e-6)  # type: ignore[arg-type]


def test_thesis_maxima(rm101: RobotModel) -> None:
    twist = q_extrema(rm101, 0, "twist")
    assert abs(twist.at_max_deg[0]) == 90 and twist.at_max_deg[1] == 0
    assert twist.fastest_change_at_deg[0] == 0
    assert twist.max_abs_q_mm_per_rad == pytest.approx(450.0)
    skew = q_extrema(rm101, 0, "skew")
    assert skew.at_max_deg == (0.0, 0.0)
    assert abs(skew.fastest_change_at_deg[0]) == 90

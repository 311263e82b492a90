"""Chapters 2 and 3: which parameter errors matter, and where twist and skew show most."""

import math
from dataclasses import replace

import numpy as np
import pytest

from armcal.model.kinematics import forward
from armcal.model.robot import RobotModel
from armcal.model.sensitivity import (
    axis_q,
    curve_caption,
    parameter_sensitivity,
    planar_q,
    q_extrema,
    sensitivity_curves,
)
from tests.conftest import random_robot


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


def test_sensitivity_curves_of_rm101(rm101: RobotModel) -> None:
    curves = sensitivity_curves(rm101, samples=47, step_deg=10.0)
    assert [(c.axis, c.kind) for c in curves] == [
        ("shoulder", "twist"), ("shoulder", "skew"), ("elbow", "twist"), ("elbow", "skew")]
    for curve in curves:
        turned = rm101.joint_names.index(curve.turned_joint)
        low, high = np.degrees(rm101.limits_rad[turned])
        assert len(curve.angles_deg) == len(curve.q_mm_per_rad) == 47
        assert curve.angles_deg[0] == pytest.approx(low)
        assert curve.angles_deg[-1] == pytest.approx(high)
    # Closed form with the links outboard stretched: shoulder l2 = 200, l3 = 150 + 100 (the
    # tool); elbow l2 = 150, l3 = 100 (the tool beyond the wrist pitch at its zero).
    for curve, (l2, l3) in zip(curves, [(200.0, 250.0)] * 2 + [(150.0, 100.0)] * 2,
                               strict=True):
        expected = planar_q(curve.kind, l2, l3, np.radians(curve.angles_deg), 0.0)
        np.testing.assert_allclose(curve.q_mm_per_rad, expected, atol=1e-9)
    shoulder_twist, _, elbow_twist, _ = curves
    assert shoulder_twist.turned_joint == "shoulder"
    assert shoulder_twist.outboard_joint == "elbow"
    assert elbow_twist.outboard_joint == "wrist_pitch"


def test_curve_markers_are_the_thesis_extrema(rm101: RobotModel) -> None:
    shoulder_twist, shoulder_skew, elbow_twist, _ = sensitivity_curves(rm101, samples=11,
                                                                       step_deg=10.0)
    largest = [(m.angle_deg, m.q_mm_per_rad) for m in shoulder_twist.markers
               if m.label == "largest |q|"]
    assert sorted(largest) == [(-90.0, pytest.approx(-450.0)), (90.0, pytest.approx(450.0))]
    fastest = [m.angle_deg for m in shoulder_twist.markers if m.label == "fastest change"]
    assert fastest == [0.0]
    assert [m.angle_deg for m in shoulder_skew.markers if m.label == "largest |q|"] == [0.0]
    assert sorted(m.angle_deg for m in shoulder_skew.markers
                  if m.label == "fastest change") == [-90.0, 90.0]
    assert all(m.within_limits and m.outboard_deg == 0.0 for m in shoulder_twist.markers)
    assert max(abs(m.q_mm_per_rad) for m in elbow_twist.markers) == pytest.approx(250.0)
    assert curve_caption(shoulder_twist) == (
        "shoulder twist: |q| up to 450 mm/rad at shoulder -90/+90 deg; changes fastest "
        "(450 mm/rad per rad) at shoulder +0 deg")


def test_markers_beyond_the_limits_say_so(rm101: RobotModel) -> None:
    links = list(rm101.links)
    links[1] = replace(links[1], limits=(math.radians(-60), math.radians(60)))
    curve = sensitivity_curves(replace(rm101, links=tuple(links)), samples=5, axes=("shoulder",),
                               step_deg=10.0)[0]
    assert {m.angle_deg: m.within_limits for m in curve.markers} == {
        -90.0: False, 90.0: False, 0.0: True}
    assert "beyond the joint's limits" in curve_caption(curve)


def test_axes_without_two_joints_after_them_have_no_curve() -> None:
    three = random_robot(np.random.default_rng(5), dof=3)
    curves = sensitivity_curves(three, samples=9, step_deg=20.0)
    assert {c.axis for c in curves} == {"shoulder"}
    assert sensitivity_curves(three, samples=9, axes=("elbow",), step_deg=20.0) == []

"""The chapter-2 linear error model against finite differences of the composed transforms."""

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from armcal.base.transforms import invert
from armcal.model.error_model import (
    differential_transform,
    k_vectors,
    link_differential_transform,
    link_parameter_jacobian,
    parameter_jacobian,
    parameter_jacobian_batch,
    q_matrices,
)
from armcal.model.kinematics import forward
from armcal.model.robot import LINK_PARAMETERS, Link, RobotModel
from tests.conftest import random_robot

ANGLE_STEP = 1e-5  # rad
LENGTH_STEP = 1e-4  # mm


def _step(name: str) -> float:
    return LENGTH_STEP if name.split(".")[-1] in ("r", "l") else ANGLE_STEP


def _numeric_jacobian(model: RobotModel, joints: np.ndarray, *, frame: str) -> np.ndarray:
    """Central differences of the pose; world: [d position; rotation vector of dR R^T]."""
    names = model.parameter_names()
    pose = forward(model, joints)
    columns = []
    for name in names:
        h = _step(name)
        plus = forward(model.with_parameter_deltas({name: h}), joints)
        minus = forward(model.with_parameter_deltas({name: -h}), joints)
        derivative = (plus - minus) / (2 * h)
        if frame == "world":
            spin = derivative[:3, :3] @ pose[:3, :3].T
            translation = derivative[:3, 3]
        else:
            local = invert(pose) @ derivative
            spin, translation = local[:3, :3], local[:3, 3]
        columns.append(np.r_[translation, spin[2, 1], spin[0, 2], spin[1, 0]])
    return np.array(columns).T


def _assert_columns_close(analytic: np.ndarray, numeric: np.ndarray, names: list[str]) -> None:
    for column, name in enumerate(names):
        scale = max(np.linalg.norm(numeric[:, column]), 1.0)
        error = np.linalg.norm(analytic[:, column] - numeric[:, column]) / scale
        assert error <= 1e-6, f"{name}: relative error {error:.2e}"


@pytest.mark.slow
@settings(max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), dof=st.integers(1, 7),
       frame=st.sampled_from(["world", "tool"]))
def test_jacobian_matches_central_differences(seed: int, dof: int, frame: str) -> None:
    rng = np.random.default_rng(seed)
    model = random_robot(rng, dof=dof, with_gamma=True)
    joints = rng.uniform(-np.pi, np.pi, dof)
    analytic = parameter_jacobian(model, joints, frame=frame)  # type: ignore[arg-type]
    _assert_columns_close(analytic, _numeric_jacobian(model, joints, frame=frame),
                          model.parameter_names())


def test_q_matrices_are_the_link_derivatives() -> None:
    """dD_i/dp = D_i Q_p (2-24..2-35) for random links."""
    rng = np.random.default_rng(11)
    for _ in range(50):
        link = Link("l", *rng.uniform(-2, 2, 1), *rng.uniform(-300, 300, 2),
                    *rng.uniform(-3, 3, 2))
        joint = float(rng.uniform(-3, 3))
        transform = link.transform(joint)
        for name, q_matrix in q_matrices(link).items():
            h = LENGTH_STEP if name in ("r", "l") else ANGLE_STEP
            plus = _with(link, name, h).transform(joint)
            minus = _with(link, name, -h).transform(joint)
            np.testing.assert_allclose(transform @ q_matrix, (plus - minus) / (2 * h),
                                       atol=1e-7, err_msg=name)


def _with(link: Link, name: str, delta: float) -> Link:
    return replace(link, **{name: getattr(link, name) + delta})


def test_k_vectors_match_the_thesis_closed_forms() -> None:
    """(2-39..2-42), which the OCR prints correctly; checked on random alpha, gamma, l."""
    rng = np.random.default_rng(5)
    for _ in range(20):
        alpha, gamma, length = rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-300, 300)
        k = k_vectors(Link("l", l=length, alpha=alpha, gamma=gamma))
        sa, ca, sg, cg = math.sin(alpha), math.cos(alpha), math.sin(gamma), math.cos(gamma)
        np.testing.assert_allclose(k.k1, length * np.array([sa * sg, ca, -sa * cg]), atol=1e-12)
        np.testing.assert_allclose(k.k2, [-ca * sg, sa, ca * cg], atol=1e-15)
        np.testing.assert_allclose(k.k3, [cg, 0, sg], atol=1e-15)
        np.testing.assert_allclose(k.k4, [0, 1, 0], atol=1e-15)


def test_printed_q_alpha_and_q_gamma_agree() -> None:
    """(2-32) and (2-34) as printed; (2-30), Q_r, is garbled by the OCR and not used."""
    gamma = 0.3
    link = Link("l", alpha=0.7, gamma=gamma, l=120.0)
    matrices = q_matrices(link)
    s, c = math.sin(gamma), math.cos(gamma)
    printed_alpha = np.array([[0, -s, 0, 0], [s, 0, -c, 0], [0, c, 0, 0], [0, 0, 0, 0]])
    printed_gamma = np.array([[0, 0, 1, 0], [0, 0, 0, 0], [-1, 0, 0, 0], [0, 0, 0, 0]])
    np.testing.assert_allclose(matrices["alpha"], printed_alpha, atol=1e-15)
    np.testing.assert_allclose(matrices["gamma"], printed_gamma, atol=1e-15)


def test_link_differential_transform_is_first_order_change() -> None:
    link = Link("l", theta_offset=0.2, r=40.0, l=150.0, alpha=1.2, gamma=0.1)
    errors = np.array([1e-6, 2e-5, -3e-5, -1e-6, 2e-6])
    changed = Link("l", *(np.array([0.2, 40.0, 150.0, 1.2, 0.1]) + errors))
    transform = link.transform(0.4)
    delta = link_differential_transform(link, errors)
    np.testing.assert_allclose(changed.transform(0.4) - transform, transform @ delta, atol=1e-9)


def test_differential_transform_predicts_pose_change(rm101: RobotModel) -> None:
    rng = np.random.default_rng(2)
    names = rm101.parameter_names()
    errors = np.where([n.split(".")[-1] in ("r", "l") for n in names], 1e-3, 1e-5)
    errors = errors * rng.choice([-1, 1], size=len(names))
    joints = np.radians([10, 30, -45, 20, 5])
    changed = rm101.with_parameter_deltas(dict(zip(names, errors, strict=True)))
    actual = forward(changed, joints) - forward(rm101, joints)
    predicted = differential_transform(rm101, joints, errors)
    np.testing.assert_allclose(predicted, actual, atol=1e-6)
    with pytest.raises(ValueError, match="expected 27"):
        differential_transform(rm101, joints, errors[:-1])


def test_thesis_link_jacobian_shape_and_batch(shipped_robot: RobotModel) -> None:
    joints = np.linspace(-1, 1, shipped_robot.dof)
    jacobian = link_parameter_jacobian(shipped_robot, joints)
    assert jacobian.shape == (6, 5 * shipped_robot.dof)
    full = parameter_jacobian(shipped_robot, joints, frame="tool", include_tool=False)
    np.testing.assert_array_equal(full[:, 2:], jacobian)
    batch = parameter_jacobian_batch(shipped_robot, np.stack([joints, -joints]))
    np.testing.assert_allclose(batch[1], parameter_jacobian(shipped_robot, -joints), atol=1e-12)


def test_length_columns_are_unit_and_give_no_rotation(shipped_robot: RobotModel) -> None:
    jacobian = parameter_jacobian(shipped_robot, np.full(shipped_robot.dof, 0.3))
    for column, name in enumerate(shipped_robot.parameter_names()):
        if name.split(".")[-1] in LINK_PARAMETERS[1:3]:
            assert np.linalg.norm(jacobian[:3, column]) == pytest.approx(1.0)
            np.testing.assert_allclose(jacobian[3:, column], 0.0, atol=1e-15)

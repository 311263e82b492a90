import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armcal.base import transforms as tf

angles = st.floats(-np.pi, np.pi, allow_nan=False)


def _is_rotation(matrix: np.ndarray) -> bool:
    rotation = matrix[:3, :3]
    return bool(np.allclose(rotation @ rotation.T, np.eye(3)) and
                np.isclose(np.linalg.det(rotation), 1.0))


@given(angles)
def test_elementary_rotations_are_proper_and_about_their_axis(angle: float) -> None:
    for rotation, axis in ((tf.rot_x, 0), (tf.rot_y, 1), (tf.rot_z, 2)):
        matrix = rotation(angle)
        assert _is_rotation(matrix)
        unit = np.zeros(3)
        unit[axis] = 1.0
        np.testing.assert_allclose(matrix[:3, :3] @ unit, unit, atol=1e-15)
        assert tf.rotation_angle(matrix) == pytest.approx(abs(angle), abs=1e-7)


def test_right_handed_quarter_turns() -> None:
    np.testing.assert_allclose(tf.rot_z(np.pi / 2)[:3, :3] @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(tf.rot_x(np.pi / 2)[:3, :3] @ [0, 1, 0], [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(tf.rot_y(np.pi / 2)[:3, :3] @ [0, 0, 1], [1, 0, 0], atol=1e-15)


def test_batched_rotation_matches_single() -> None:
    values = np.linspace(-3, 3, 7)
    batch = tf.rot_z_batch(values)
    for angle, matrix in zip(values, batch, strict=True):
        np.testing.assert_array_equal(matrix, tf.rot_z(angle))


@given(angles, st.floats(-1.5, 1.5), angles)
def test_rpy_round_trip(roll: float, pitch: float, yaw: float) -> None:
    matrix = tf.rpy_to_transform((roll, pitch, yaw), (1, 2, 3))
    np.testing.assert_allclose(matrix, tf.rpy_to_transform(tf.transform_to_rpy(matrix), (1, 2, 3)),
                               atol=1e-9)


def test_rpy_is_fixed_axis_xyz() -> None:
    matrix = tf.rpy_to_transform((0.1, 0.2, 0.3))
    np.testing.assert_allclose(matrix, tf.rot_z(0.3) @ tf.rot_y(0.2) @ tf.rot_x(0.1))


@settings(max_examples=50)
@given(angles, angles, st.floats(-500, 500))
def test_invert_gives_identity(a: float, b: float, x: float) -> None:
    matrix = tf.trans(x, 2 * x, -x) @ tf.rot_x(a) @ tf.rot_z(b)
    np.testing.assert_allclose(tf.invert(matrix) @ matrix, np.eye(4), atol=1e-12)


def test_differential_matrix_round_trip_and_cross_product() -> None:
    d, delta = np.array([1.0, -2.0, 3.0]), np.array([0.1, 0.2, -0.3])
    matrix = tf.differential_matrix(d, delta)
    got_d, got_delta = tf.differential_vectors(matrix)
    np.testing.assert_array_equal(got_d, d)
    np.testing.assert_array_equal(got_delta, delta)
    point = np.array([4.0, 5.0, 6.0])
    np.testing.assert_allclose(tf.skew(delta) @ point, np.cross(delta, point))


def test_transform_differential_equals_similarity_transform() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        transform = tf.trans_vec(rng.normal(size=3) * 100) @ tf.rot_x(rng.normal()) @ tf.rot_y(
            rng.normal()) @ tf.rot_z(rng.normal())
        d, delta = rng.normal(size=3), rng.normal(size=3)
        expected = tf.invert(transform) @ tf.differential_matrix(d, delta) @ transform
        got = tf.differential_matrix(*tf.transform_differential(transform, d, delta))
        np.testing.assert_allclose(got, expected, atol=1e-10)

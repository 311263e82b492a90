"""Elementary homogeneous transforms and differential motions.

Plain functions on numpy arrays, lengths in mm and angles in radians. Every transform of the
project is built by composing these: never transcribe a composed matrix from the thesis.

Batched variants accept an angle array of shape (N,) and return (N, 4, 4).
"""

from __future__ import annotations

from typing import Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

IDENTITY: Final[FloatArray] = np.eye(4)


def rot_x(angle_rad: float) -> FloatArray:
    """Rotation about x by `angle_rad`, as a 4 x 4 homogeneous transform."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]], dtype=float)


def rot_y(angle_rad: float) -> FloatArray:
    """Rotation about y by `angle_rad`, as a 4 x 4 homogeneous transform."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1]], dtype=float)


def rot_z(angle_rad: float) -> FloatArray:
    """Rotation about z by `angle_rad`, as a 4 x 4 homogeneous transform."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)


def trans(x_mm: float = 0.0, y_mm: float = 0.0, z_mm: float = 0.0) -> FloatArray:
    """Pure translation by (x, y, z) mm."""
    transform = np.eye(4)
    transform[:3, 3] = (x_mm, y_mm, z_mm)
    return transform


def trans_vec(xyz_mm: ArrayLike) -> FloatArray:
    """Pure translation by a 3-vector in mm."""
    x, y, z = np.asarray(xyz_mm, dtype=float).reshape(3)
    return trans(x, y, z)


def rot_z_batch(angles_rad: ArrayLike) -> FloatArray:
    """Rotations about z for an array of N angles: shape (N, 4, 4)."""
    angles = np.asarray(angles_rad, dtype=float).reshape(-1)
    out = np.zeros((angles.size, 4, 4))
    c, s = np.cos(angles), np.sin(angles)
    out[:, 0, 0] = c
    out[:, 0, 1] = -s
    out[:, 1, 0] = s
    out[:, 1, 1] = c
    out[:, 2, 2] = 1.0
    out[:, 3, 3] = 1.0
    return out


def rpy_to_transform(rpy_rad: ArrayLike, xyz_mm: ArrayLike = (0.0, 0.0, 0.0)) -> FloatArray:
    """URDF convention: fixed-axis roll about x, then pitch about y, then yaw about z.

    R = Rz(yaw) Ry(pitch) Rx(roll); the translation is applied after the rotation.
    """
    roll, pitch, yaw = np.asarray(rpy_rad, dtype=float).reshape(3)
    transform = rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)
    transform[:3, 3] = np.asarray(xyz_mm, dtype=float).reshape(3)
    return transform


def transform_to_rpy(transform: ArrayLike) -> FloatArray:
    """Inverse of `rpy_to_transform` for the rotation part: (roll, pitch, yaw) in radians."""
    rotation = np.asarray(transform, dtype=float)[:3, :3]
    pitch = np.arctan2(-rotation[2, 0], np.hypot(rotation[0, 0], rotation[1, 0]))
    if np.hypot(rotation[0, 0], rotation[1, 0]) < 1e-12:
        # Gimbal lock: yaw and roll share one axis; put it all in roll.
        return np.array([np.arctan2(-rotation[1, 2], rotation[1, 1]), pitch, 0.0])
    roll = np.arctan2(rotation[2, 1], rotation[2, 2])
    yaw = np.arctan2(rotation[1, 0], rotation[0, 0])
    return np.array([roll, pitch, yaw])


def invert(transform: ArrayLike) -> FloatArray:
    """Inverse of a rigid homogeneous transform (R, p) -> (R^T, -R^T p)."""
    matrix = np.asarray(transform, dtype=float)
    inverse = np.eye(4)
    rotation_t = matrix[:3, :3].T
    inverse[:3, :3] = rotation_t
    inverse[:3, 3] = -rotation_t @ matrix[:3, 3]
    return inverse


def skew(vector: ArrayLike) -> FloatArray:
    """3 x 3 cross-product matrix: skew(a) @ b == a x b."""
    x, y, z = np.asarray(vector, dtype=float).reshape(3)
    return np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]], dtype=float)


def differential_matrix(d_mm: ArrayLike, delta_rad: ArrayLike) -> FloatArray:
    """The differential transform Delta of a differential translation d and rotation delta.

    Delta = [[skew(delta), d], [0, 0]] (Paul's form; the OCR of (2-12) drops a minus sign, so
    this is built from the cross-product matrix instead).
    """
    delta_matrix = np.zeros((4, 4))
    delta_matrix[:3, :3] = skew(delta_rad)
    delta_matrix[:3, 3] = np.asarray(d_mm, dtype=float).reshape(3)
    return delta_matrix


def differential_vectors(delta_matrix: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """(d, delta) of a differential transform; inverse of `differential_matrix`."""
    matrix = np.asarray(delta_matrix, dtype=float)
    d = matrix[:3, 3].copy()
    delta = np.array([matrix[2, 1], matrix[0, 2], matrix[1, 0]])
    return d, delta


def transform_differential(
    transform: ArrayLike, d_mm: ArrayLike, delta_rad: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Express a differential motion given in frame F in the frame F * transform.

    With transform = (n o a | p): d'_x = n.d + (p x n).delta, ..., delta'_x = n.delta, ...
    (Paul's relation, thesis 2-55..2-60), i.e. T^-1 Delta T.
    """
    matrix = np.asarray(transform, dtype=float)
    rotation, position = matrix[:3, :3], matrix[:3, 3]
    d = np.asarray(d_mm, dtype=float)
    delta = np.asarray(delta_rad, dtype=float)
    return rotation.T @ (np.cross(delta, position) + d), rotation.T @ delta


def rotation_angle(rotation: ArrayLike) -> float:
    """Angle in radians of a rotation matrix (3 x 3 or the block of a 4 x 4)."""
    matrix = np.asarray(rotation, dtype=float)[:3, :3]
    cosine = np.clip((np.trace(matrix) - 1.0) / 2.0, -1.0, 1.0)
    return float(np.arccos(cosine))

"""The linear error model of chapter 2: Q matrices, k vectors, the parameter Jacobian, dT.

For a link D_i, dD_i = D_i (Q_theta dtheta + Q_r dr + Q_l dl + Q_alpha dalpha + Q_gamma dgamma)
(2-35). Each Q is the differential transform D_i^-1 dD_i/dp, whose translation and rotation
vectors are the k vectors (2-39..2-42):

    d     = k1 dtheta + k2 dr + k3 dl              (2-43)
    delta = k2 dtheta + k3 dalpha + k4 dgamma      (2-44)

Everything here is built from the composed transforms (the OCR of the Q matrices carries sign
and index slips); tests check each formula against finite differences.

Jacobian rows are [d_x, d_y, d_z, delta_x, delta_y, delta_z] (mm per unit, rad per unit), columns
follow `RobotModel.parameter_names()`: base.twist, base.skew, then per link theta_offset, r, l,
alpha, gamma (mm for r and l, radians for the angles).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from armcal.base.transforms import FloatArray, differential_matrix, rot_x, rot_y, trans_vec
from armcal.model.kinematics import forward
from armcal.model.robot import LINK_PARAMETERS, Link, RobotModel

JacobianFrame = Literal["tool", "world"]


@dataclass(frozen=True)
class KVectors:
    """The k vectors of one link (thesis 2-39..2-42), in the link's end frame."""

    k1: FloatArray  # translation per dtheta, magnitude l (mm/rad)
    k2: FloatArray  # translation per dr and rotation per dtheta (unit)
    k3: FloatArray  # translation per dl and rotation per dalpha (unit)
    k4: FloatArray  # rotation per dgamma (unit)


def k_vectors(link: Link) -> KVectors:
    """k vectors from the composed rotation R = Rot(x, alpha) Rot(y, gamma).

    A rotation about z before Trans(0,0,r) Trans(l,0,0) R seen from the end frame has rotation
    R^T z and translation R^T (z x (l, 0, r)) = l R^T y; Trans(0,0,r) gives R^T z, Trans(l,0,0)
    gives R^T x, Rot(x, alpha) gives Rot(y, gamma)^T x = R^T x, Rot(y, gamma) gives y.
    """
    rotation = (rot_x(link.alpha) @ rot_y(link.gamma))[:3, :3]
    return KVectors(
        k1=link.l * rotation[1, :],
        k2=rotation[2, :].copy(),
        k3=rotation[0, :].copy(),
        k4=np.array([0.0, 1.0, 0.0]),
    )


def link_differentials(link: Link) -> dict[str, tuple[FloatArray, FloatArray]]:
    """(d, delta) of D_i^-1 dD_i/dp for each of the five parameters p."""
    k = k_vectors(link)
    zero = np.zeros(3)
    return {
        "theta_offset": (k.k1, k.k2),
        "r": (k.k2, zero),
        "l": (k.k3, zero),
        "alpha": (zero, k.k3),
        "gamma": (zero, k.k4),
    }


def q_matrices(link: Link) -> dict[str, FloatArray]:
    """The Q matrices of (2-24..2-34): dD_i/dp = D_i Q_p, each 4 x 4."""
    return {name: differential_matrix(d, delta) for name, (d, delta) in
            link_differentials(link).items()}


def link_differential_transform(link: Link, parameter_errors: ArrayLike) -> FloatArray:
    """The link differential error transformation (2-36) for errors
    (dtheta rad, dr mm, dl mm, dalpha rad, dgamma rad)."""
    errors = np.asarray(parameter_errors, dtype=float).reshape(len(LINK_PARAMETERS))
    matrices = q_matrices(link)
    return sum(
        (matrices[name] * error for name, error in zip(LINK_PARAMETERS, errors, strict=True)),
        start=np.zeros((4, 4)),
    )


def _transform_differentials(
    suffix: FloatArray, d_local: FloatArray, delta_local: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Batched Paul relation (2-55..2-60): a differential in frame F seen in frame F * U.

    suffix (N, 4, 4); d_local, delta_local (3,) -> d', delta' each (N, 3).
    """
    rotation = suffix[:, :3, :3]
    position = suffix[:, :3, 3]
    moved = np.cross(delta_local, position) + d_local
    return (
        np.einsum("nji,nj->ni", rotation, moved),
        np.einsum("nji,j->ni", rotation, delta_local),
    )


def parameter_jacobian_batch(
    model: RobotModel,
    joints_rad: ArrayLike,
    *,
    frame: JacobianFrame = "world",
    include_tool: bool = True,
    include_base: bool = True,
) -> FloatArray:
    """Analytic Jacobian of the end pose w.r.t. the model parameters, (N, 6, P).

    frame="tool": the differential transform of the thesis, dT = T Delta, with (d, delta) in
    the end frame (2-53). frame="world": the same motion in world axes; rows 0..2 are then the
    derivative of the end position, rows 3..5 the small rotation of the end about world axes.
    """
    joints = model.check_joints(np.atleast_2d(np.asarray(joints_rad, dtype=float)))
    count = joints.shape[0]
    end = model.tool.transform() if include_tool else np.eye(4)
    link_matrices = []
    for index, link in enumerate(model.links):
        angle = joints[:, index] + link.theta_offset
        rotation = np.zeros((count, 4, 4))
        c, s = np.cos(angle), np.sin(angle)
        rotation[:, 0, 0], rotation[:, 0, 1], rotation[:, 1, 0], rotation[:, 1, 1] = c, -s, s, c
        rotation[:, 2, 2] = rotation[:, 3, 3] = 1.0
        link_matrices.append(rotation @ link.fixed_transform())

    # suffixes[i] = D_{i+1} ... D_n E: the transform from link i's end frame to the end.
    suffixes: list[FloatArray] = [np.empty(0)] * model.dof
    running = np.broadcast_to(end, (count, 4, 4)).copy()
    for index in range(model.dof - 1, -1, -1):
        suffixes[index] = running
        running = link_matrices[index] @ running
    chain_from_base = running  # D_1 ... D_n E

    columns: list[tuple[FloatArray, FloatArray]] = []
    if include_base:
        after_skew = trans_vec(model.base.v) @ chain_from_base
        after_twist = rot_y(model.base.skew) @ after_skew
        columns.append(_transform_differentials(after_twist, np.zeros(3), np.array([1.0, 0, 0])))
        columns.append(_transform_differentials(after_skew, np.zeros(3), np.array([0, 1.0, 0])))
    for index, link in enumerate(model.links):
        differentials = link_differentials(link)
        for name in LINK_PARAMETERS:
            d_local, delta_local = differentials[name]
            columns.append(_transform_differentials(suffixes[index], d_local, delta_local))

    jacobian = np.empty((count, 6, len(columns)))
    for column, (d, delta) in enumerate(columns):
        jacobian[:, :3, column] = d
        jacobian[:, 3:, column] = delta
    if frame == "world":
        pose = model.base.transform() @ chain_from_base
        rotation = pose[:, :3, :3]
        jacobian[:, :3] = rotation @ jacobian[:, :3]
        jacobian[:, 3:] = rotation @ jacobian[:, 3:]
    return jacobian


def parameter_jacobian(
    model: RobotModel,
    joints_rad: ArrayLike,
    *,
    frame: JacobianFrame = "world",
    include_tool: bool = True,
    include_base: bool = True,
) -> FloatArray:
    """`parameter_jacobian_batch` for one joint vector: (6, P)."""
    joints = model.check_joints(joints_rad)
    return parameter_jacobian_batch(
        model, joints[None, :], frame=frame, include_tool=include_tool, include_base=include_base
    )[0]


def link_parameter_jacobian(model: RobotModel, joints_rad: ArrayLike) -> FloatArray:
    """The 6 x 5n Jacobian of the flange pose of the thesis (tool frame, no base columns)."""
    return parameter_jacobian(model, joints_rad, frame="tool", include_tool=False,
                              include_base=False)


def differential_transform(
    model: RobotModel,
    joints_rad: ArrayLike,
    parameter_errors: ArrayLike,
    *,
    include_tool: bool = True,
) -> FloatArray:
    """dT_n = T_n Delta (2-53, 2-80): the first-order change of the end pose for a vector of
    parameter errors ordered as `model.parameter_names()` (mm and radians)."""
    errors = np.asarray(parameter_errors, dtype=float).reshape(-1)
    jacobian = parameter_jacobian(model, joints_rad, frame="tool", include_tool=include_tool)
    if errors.size != jacobian.shape[1]:
        raise ValueError(
            f"parameter error vector has {errors.size} values, expected {jacobian.shape[1]} "
            f"({', '.join(model.parameter_names())})"
        )
    twist = jacobian @ errors
    pose = forward(model, joints_rad, include_tool=include_tool)
    return pose @ differential_matrix(twist[:3], twist[3:])

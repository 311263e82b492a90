"""Sensitivity analysis of chapters 2 and 3.

Chapter 2: through the linear error model, how far the tool moves for 0.1 mm in each length
parameter and 0.1 deg in each angular parameter, at worst over a grid of joint space. The
thesis concludes that angular parameters dominate because they are multiplied by the arm's
position vector (about 20x for a 1 m arm; the ratio scales with the reach).

Chapter 3: the sensitivity q of the end position along a joint axis to a twist or a skew of
that axis, as the next two joints move, q_twist = l3 sin(th2 + th3) + l2 sin(th2) (3-12) and
q_skew = l3 cos(th2 + th3) + l2 cos(th2) (3-18) for a planar pair of links; here computed for
any robot from the analytic Jacobian, and in closed form for the planar case.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, replace
from typing import Final, Literal

import numpy as np

from armcal.base.transforms import FloatArray
from armcal.model.error_model import parameter_jacobian_batch
from armcal.model.kinematics import forward_batch
from armcal.model.robot import AXIS_NAMES, RobotModel, axis_parameters, is_angular

LENGTH_ERROR_MM: Final = 0.1
ANGLE_ERROR_DEG: Final = 0.1
_MAX_GRID_POSES: Final = 40_000
_CHUNK: Final = 4096

MisalignmentKind = Literal["twist", "skew"]


@dataclass(frozen=True)
class SensitivityRow:
    parameter: str
    unit_error: str
    max_tool_error_mm: float
    at_joints_deg: tuple[float, ...]
    angular: bool


@dataclass(frozen=True)
class SensitivityReport:
    robot: str
    rows: tuple[SensitivityRow, ...]
    grid_poses: int
    reach_mm: float

    @property
    def max_angular_error_mm(self) -> float:
        return max(row.max_tool_error_mm for row in self.rows if row.angular)

    @property
    def max_length_error_mm(self) -> float:
        return max(row.max_tool_error_mm for row in self.rows if not row.angular)

    @property
    def angular_to_length_ratio(self) -> float:
        """Worst tool error from 0.1 deg over worst tool error from 0.1 mm."""
        return self.max_angular_error_mm / self.max_length_error_mm

    @property
    def ratio_for_1m_reach(self) -> float:
        """The same ratio scaled to a 1000 mm reach, the thesis's reference arm."""
        return self.angular_to_length_ratio * 1000.0 / self.reach_mm

    def to_dict(self) -> dict[str, object]:
        return {
            "robot": self.robot,
            "length_error_mm": LENGTH_ERROR_MM,
            "angle_error_deg": ANGLE_ERROR_DEG,
            "grid_poses": self.grid_poses,
            "rows": [
                {
                    "parameter": row.parameter,
                    "unit_error": row.unit_error,
                    "max_tool_error_mm": row.max_tool_error_mm,
                    "at_joints_deg": list(row.at_joints_deg),
                    "kind": "angular" if row.angular else "length",
                }
                for row in self.rows
            ],
            "max_angular_error_mm": self.max_angular_error_mm,
            "max_length_error_mm": self.max_length_error_mm,
            "angular_to_length_ratio": self.angular_to_length_ratio,
            "reach_mm": self.reach_mm,
            "ratio_for_1m_reach": self.ratio_for_1m_reach,
        }


def joint_grid(model: RobotModel, max_poses: int = _MAX_GRID_POSES) -> FloatArray:
    """A regular grid over the joint limits (radians), at most `max_poses` poses, the same
    number of samples on every joint, endpoints included."""
    per_joint = max(2, math.floor(max_poses ** (1.0 / model.dof)))
    axes = [np.linspace(low, high, per_joint) for low, high in model.limits_rad]
    return np.array(list(itertools.product(*axes)), dtype=float)


def parameter_sensitivity(model: RobotModel, max_poses: int = _MAX_GRID_POSES) -> SensitivityReport:
    """Worst tool position error per parameter over a joint-space grid (linear error model)."""
    grid = joint_grid(model, max_poses)
    names = model.parameter_names()
    angular = np.array([is_angular(name) for name in names])
    scale = np.where(angular, math.radians(ANGLE_ERROR_DEG), LENGTH_ERROR_MM)
    best = np.zeros(len(names))
    best_pose = np.zeros((len(names), model.dof))
    reach = 0.0
    for start in range(0, len(grid), _CHUNK):
        chunk = grid[start:start + _CHUNK]
        jacobian = parameter_jacobian_batch(model, chunk, frame="world")
        errors = np.linalg.norm(jacobian[:, :3, :], axis=1) * scale  # (N, P) mm
        index = np.argmax(errors, axis=0)
        values = errors[index, np.arange(len(names))]
        better = values > best
        best[better] = values[better]
        best_pose[better] = chunk[index[better]]
        reach = max(reach, _reach(model, chunk))
    rows = tuple(
        SensitivityRow(
            parameter=name,
            unit_error=f"{ANGLE_ERROR_DEG} deg" if is_angular else f"{LENGTH_ERROR_MM} mm",
            max_tool_error_mm=float(value),
            at_joints_deg=tuple(float(x) for x in np.degrees(pose)),
            angular=bool(is_angular),
        )
        for name, value, pose, is_angular in zip(names, best, best_pose, angular, strict=True)
    )
    return SensitivityReport(model.name, rows, len(grid), reach)


def _reach(model: RobotModel, joints: FloatArray) -> float:
    """Largest distance of the tool from the first joint's axis origin over `joints`, mm."""
    origin = model.base.transform()[:3, 3]
    tool = forward_batch(model, joints)[:, :3, 3]
    return float(np.max(np.linalg.norm(tool - origin, axis=1)))


# --- chapter 3 -----------------------------------------------------------------------


def planar_q(kind: MisalignmentKind, l2_mm: float, l3_mm: float, theta2_rad: FloatArray | float,
             theta3_rad: FloatArray | float) -> FloatArray:
    """Closed-form chapter-3 sensitivity (3-12 for twist, 3-18 for skew), mm per rad.

    The skew's sign follows from (y x p) . z = -p_x; the OCR prints it positive, the magnitude
    (all that pose design uses) is the same.
    """
    theta2 = np.asarray(theta2_rad, dtype=float)
    theta3 = np.asarray(theta3_rad, dtype=float)
    if kind == "twist":
        return l3_mm * np.sin(theta2 + theta3) + l2_mm * np.sin(theta2)
    return -(l3_mm * np.cos(theta2 + theta3) + l2_mm * np.cos(theta2))


def axis_q(model: RobotModel, axis_link: int, kind: MisalignmentKind,
           joints_rad: FloatArray) -> FloatArray:
    """Sensitivity q of the tool position along the axis held by link `axis_link` (0-based;
    that axis is the one joint axis_link + 2 turns about) to that link's twist (alpha) or skew
    (gamma), in mm per rad, for joint vectors (N, n)."""
    joints = np.atleast_2d(joints_rad)
    link = model.links[axis_link]
    column = model.parameter_names().index(f"{link.name}.{'alpha' if kind == 'twist' else 'gamma'}")
    jacobian = parameter_jacobian_batch(model, joints, frame="world")
    inboard = replace(model, links=model.links[: axis_link + 1])
    axes = forward_batch(inboard, joints[:, : axis_link + 1], include_tool=False)[:, :3, 2]
    return np.einsum("ni,ni->n", jacobian[:, :3, column], axes)


@dataclass(frozen=True)
class QExtremum:
    kind: MisalignmentKind
    max_abs_q_mm_per_rad: float
    at_max_deg: tuple[float, float]
    fastest_change_at_deg: tuple[float, float]
    max_abs_dq_dtheta_mm_per_rad2: float


def q_extrema(model: RobotModel, axis_link: int, kind: MisalignmentKind,
              step_deg: float = 2.0) -> QExtremum:
    """Where |q| is largest over the rotated joint and the next one (other joints at zero,
    each over -180..180 deg), and where q changes fastest with the rotated joint with the next
    one stretched out at zero (the thesis's 3-15, 3-21). Ties go to the smallest angles."""
    rotated, outboard = axis_link + 1, axis_link + 2
    if outboard >= model.dof:
        raise ValueError(f"link {axis_link} needs two joints after it for the chapter-3 analysis")
    angles = np.radians(np.arange(-180.0, 180.0 + 1e-9, step_deg))
    theta_a, theta_b = (grid.ravel() for grid in np.meshgrid(angles, angles, indexing="ij"))
    joints = np.zeros((theta_a.size, model.dof))
    joints[:, rotated] = theta_a
    joints[:, outboard] = theta_b
    q = np.abs(axis_q(model, axis_link, kind, joints))
    at_max = _smallest_angles_among_best(q, np.abs(theta_a) + np.abs(theta_b))

    step = 1e-5
    line = np.zeros((angles.size, model.dof))
    line[:, rotated] = angles
    ahead, behind = line.copy(), line.copy()
    ahead[:, rotated] += step
    behind[:, rotated] -= step
    slope = np.abs(axis_q(model, axis_link, kind, ahead) - axis_q(model, axis_link, kind, behind))
    slope /= 2 * step
    at_fastest = _smallest_angles_among_best(slope, np.abs(angles))
    return QExtremum(
        kind=kind,
        max_abs_q_mm_per_rad=float(q[at_max]),
        at_max_deg=(float(np.degrees(theta_a[at_max])), float(np.degrees(theta_b[at_max]))),
        fastest_change_at_deg=(float(np.degrees(angles[at_fastest])), 0.0),
        max_abs_dq_dtheta_mm_per_rad2=float(slope[at_fastest]),
    )


def _smallest_angles_among_best(values: FloatArray, angle_size: FloatArray) -> int:
    best = values >= values.max() * (1.0 - 1e-9)
    candidates = np.flatnonzero(best)
    return int(candidates[np.argmin(angle_size[candidates])])


# --- the chapter-3 curves, as the GUI draws them ------------------------------------------

CURVE_AXES: Final = ("shoulder", "elbow")
CURVE_SAMPLES: Final = 181


@dataclass(frozen=True)
class CurveMarker:
    """A point of q_extrema's on (or, when the next joint is not at zero, beside) a curve."""

    label: str  # "largest |q|" or "fastest change"
    angle_deg: float  # the turned joint
    outboard_deg: float  # the next joint; 0 on the curve
    q_mm_per_rad: float
    within_limits: bool  # whether the turned joint can reach the angle


@dataclass(frozen=True)
class Curve:
    """q of one axis's twist or skew as the joint about that axis turns over its limits, the
    joints after it stretched out (at zero) and the ones before at zero."""

    axis: str  # the misaligned joint axis ("shoulder", "elbow")
    kind: MisalignmentKind
    turned_joint: str
    outboard_joint: str
    angles_deg: FloatArray
    q_mm_per_rad: FloatArray
    extremum: QExtremum
    markers: tuple[CurveMarker, ...]

    @property
    def angle_label(self) -> str:
        return f"{self.turned_joint} angle (deg), {self.outboard_joint} and the others at 0"


def sensitivity_curves(model: RobotModel, samples: int = CURVE_SAMPLES,
                       axes: tuple[str, ...] = CURVE_AXES, step_deg: float = 2.0) -> list[Curve]:
    """The chapter-3 curves q(theta) of the twist and the skew of each of `axes`, `samples`
    angles over the turned joint's limits, with q_extrema's points (searched in `step_deg`
    steps) marked, and their mirror images where |q| or its slope is as large (the thesis's
    +-90 deg). Axes the model lacks, or without two joints after their link, are left out."""
    links = [link.name for link in model.links]
    curves = []
    for index, (axis, (twist_name, _)) in enumerate(axis_parameters(model).items()):
        link_name = twist_name.split(".")[0]
        role = AXIS_NAMES[index] if index < len(AXIS_NAMES) else axis
        if (axis not in axes and role not in axes) or link_name not in links:
            continue
        axis_link = links.index(link_name)
        turned, outboard = axis_link + 1, axis_link + 2
        if outboard >= model.dof:
            continue
        low, high = model.limits_rad[turned]
        angles = np.linspace(low, high, samples)
        joints = np.zeros((samples, model.dof))
        joints[:, turned] = angles
        kinds: tuple[MisalignmentKind, ...] = ("twist", "skew")
        for kind in kinds:
            extremum = q_extrema(model, axis_link, kind, step_deg)
            curves.append(Curve(
                axis=axis, kind=kind,
                turned_joint=model.joint_names[turned],
                outboard_joint=model.joint_names[outboard],
                angles_deg=np.degrees(angles),
                q_mm_per_rad=axis_q(model, axis_link, kind, joints),
                extremum=extremum,
                markers=_curve_markers(model, axis_link, extremum)))
    return curves


def _q_at(model: RobotModel, axis_link: int, kind: MisalignmentKind,
          turned_rad: FloatArray, outboard_rad: FloatArray) -> FloatArray:
    joints = np.zeros((len(turned_rad), model.dof))
    joints[:, axis_link + 1] = turned_rad
    joints[:, axis_link + 2] = outboard_rad
    return axis_q(model, axis_link, kind, joints)


def _curve_markers(model: RobotModel, axis_link: int,
                   extremum: QExtremum) -> tuple[CurveMarker, ...]:
    kind = extremum.kind
    low, high = np.degrees(model.limits_rad[axis_link + 1])
    step = 1e-5  # rad, the central difference q_extrema uses for the slope

    def size(points_deg: FloatArray, slope: bool) -> FloatArray:
        turned, outboard = np.radians(points_deg).T
        if not slope:
            return np.abs(_q_at(model, axis_link, kind, turned, outboard))
        ahead = _q_at(model, axis_link, kind, turned + step, outboard)
        behind = _q_at(model, axis_link, kind, turned - step, outboard)
        return np.abs(ahead - behind) / (2 * step)

    markers = []
    for label, point, slope in (("largest |q|", extremum.at_max_deg, False),
                                ("fastest change", extremum.fastest_change_at_deg, True)):
        points = np.array([point, (-point[0], -point[1])]) if point != (0.0, 0.0) \
            else np.array([point])
        sizes = size(points, slope)
        for (angle, outboard), value in zip(points, sizes, strict=True):
            if value < sizes[0] * (1.0 - 1e-6):
                continue  # the mirror image is no extremum on this robot
            q = _q_at(model, axis_link, kind, np.radians([angle]), np.radians([outboard]))[0]
            markers.append(CurveMarker(label, float(angle) + 0.0, float(outboard) + 0.0,
                                       float(q), bool(low <= angle <= high)))
    return tuple(markers)


def curve_caption(curve: Curve) -> str:
    """One line on where the curve's q is largest and where it changes fastest."""
    extremum = curve.extremum

    def where(label: str) -> str:
        points = [m for m in curve.markers if m.label == label]
        angles = "/".join(f"{m.angle_deg:+.0f}" for m in points)
        outboard = {m.outboard_deg for m in points}
        beside = "" if outboard == {0.0} else \
            f" with {curve.outboard_joint} at " + "/".join(f"{v:+.0f}" for v in outboard) + " deg"
        reach = "" if all(m.within_limits for m in points) else " (beyond the joint's limits)"
        return f"{curve.turned_joint} {angles} deg{beside}{reach}"

    return (f"{curve.axis} {curve.kind}: |q| up to {extremum.max_abs_q_mm_per_rad:.0f} mm/rad "
            f"at {where('largest |q|')}; changes fastest "
            f"({extremum.max_abs_dq_dtheta_mm_per_rad2:.0f} mm/rad per rad) at "
            f"{where('fastest change')}")

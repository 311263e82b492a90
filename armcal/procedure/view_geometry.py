"""What the nominal camera sees at a pose: pixels of lights and points, which lights are in
view, the image axes across the view and along the vertical, and the joint angle that puts a
light at a chosen pixel (the thesis plan's and the pose design's poses are found with these)."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Final

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import brentq, least_squares

from armcal.base.transforms import FloatArray
from armcal.model.camera import world_to_camera
from armcal.model.kinematics import forward, forward_batch, forward_frames, joint_axes_batch
from armcal.model.rig import Rig
from armcal.model.robot import RobotModel
from armcal.procedure.plan import PlanError


def pixel_at(model: RobotModel, rig: Rig, joints_rad: np.ndarray,
           target: str | tuple[float, float, float]) -> np.ndarray:
    """Nominal pixel of a light (by id) or of a point (mm) at `joints_rad`."""
    point = next(t for t in rig.targets if t.id == target).position_mm if isinstance(
        target, str) else target
    pose = forward(model, joints_rad) @ rig.mount.transform()
    return rig.camera.project(world_to_camera(pose, [point]))[0]


def grid_pixels(model: RobotModel, rig: Rig, joints: np.ndarray,
                 point: np.ndarray) -> np.ndarray:
    """Nominal pixels (N, 2) of one point (mm) for N joint vectors; NaN behind the camera."""
    poses = forward_batch(model, joints) @ rig.mount.transform()
    in_camera = np.einsum("nji,nj->ni", poses[:, :3, :3], point[None, :] - poses[:, :3, 3])
    pixels = rig.camera.project(in_camera)
    return np.where(in_camera[:, 2:3] > 0, pixels, np.nan)


def solve_joint(
    model: RobotModel, rig: Rig, base_joints: np.ndarray, joint: int,
    target_id: str | tuple[float, float, float], axis: int, goal_px: float, around_rad: float,
    span_rad: float = math.radians(30),
) -> np.ndarray:
    """Joint `joint` turned (near `around_rad`) so that `target_id` lands at pixel coordinate
    `goal_px` along image `axis` (0 = x, 1 = y)."""

    def offset(angle: float) -> float:
        joints = base_joints.copy()
        joints[joint] = angle
        value = pixel_at(model, rig, joints, target_id)[axis]
        return float(value - goal_px) if np.isfinite(value) else float("nan")

    grid = np.linspace(around_rad - span_rad, around_rad + span_rad, 241)
    trials = np.repeat(base_joints[None, :], len(grid), axis=0)
    trials[:, joint] = grid
    point = np.array(next(t for t in rig.targets if t.id == target_id).position_mm
                     if isinstance(target_id, str) else target_id, dtype=float)
    values = grid_pixels(model, rig, trials, point)[:, axis] - goal_px
    for index in np.argsort(np.abs(grid - around_rad)):
        if index + 1 < len(grid) and np.isfinite(values[index]) and np.isfinite(values[index + 1]) \
                and values[index] * values[index + 1] <= 0:
            angle = brentq(offset, grid[index], grid[index + 1], xtol=1e-12)
            joints = base_joints.copy()
            joints[joint] = angle
            return joints
    raise PlanError(
        f"no angle of joint {joint + 1} ({model.joint_names[joint]}) within "
        f"{math.degrees(around_rad - span_rad):.0f}..{math.degrees(around_rad + span_rad):.0f} deg "
        f"brings light {target_id} to pixel {'xy'[axis]} = {goal_px:.0f}; check the rig "
        f"(reference positions, light heights, camera mount)")


WRIST_PITCH: Final = 3  # the RM-101's wrist pitch; pitch_joint() for any arm
_PARALLEL_COS: Final = math.cos(math.radians(1.0))
AIMING_SHARE: Final = 0.7  # a joint that tilts the view this well counts as the best


def joint_axes(model: RobotModel, joints_rad: ArrayLike) -> FloatArray:
    """(dof, 3) unit vectors: each joint's axis in the world at `joints_rad`."""
    frames = forward_frames(model, joints_rad)
    return np.array([frame.matrix[:3, 2] for frame in frames[:model.dof]])


def pitch_joint(model: RobotModel) -> int:
    """The joint (index) that tilts the camera's view up and down with the first joint turning
    it across: the last of the joints from the second on whose axes stay parallel to the
    second's (the RM-101's and the UR's wrist pitch, the PUMA's and the AR4's elbow). With the
    first axis vertical, these axes are horizontal in every pose."""
    if model.dof < 2:
        raise PlanError(f"robot '{model.name}' has {model.dof} joint; aiming the camera needs "
                        "two")
    axes = joint_axes(model, np.zeros(model.dof))
    last = 1
    while last + 1 < model.dof and abs(float(axes[last + 1] @ axes[1])) > _PARALLEL_COS:
        last += 1
    return last


_UPRIGHT_COS: Final = math.cos(math.radians(5.0))  # a first axis this near vertical
_LEVEL_SIN: Final = math.sin(math.radians(5.0))  # second and third axes this near horizontal
_SOLVED: Final = 1e-5  # residual (unit vectors, mm / 1000) of a solved pose: URDF angles
# rounded to 1.5708 leave 4e-6
_PULL: Final = 1e-4  # weight of the pull to the start (per rad) against the residuals


def thesis_structure_problem(model: RobotModel) -> str:
    """Why the thesis's procedure cannot calibrate this arm's first three axes ('' when it
    can): it needs a first axis near vertical, then second and third axes parallel to each
    other and near horizontal (RM-101, PUMA, UR, AR4, myCobot), and a wrist to aim with."""
    if model.dof < 5:
        return (f"robot '{model.name}' has {model.dof} joints; the thesis's procedure needs a "
                "body, shoulder, elbow and a wrist of two joints to aim the camera")
    axes = joint_axes(model, np.zeros(model.dof))
    names = model.joint_names
    if abs(axes[0][2]) < _UPRIGHT_COS:
        tilt = math.degrees(math.acos(min(1.0, abs(float(axes[0][2])))))
        return (f"its first axis ({names[0]}) is {tilt:.0f} deg off the vertical; the "
                "thesis's body pictures need it near vertical")
    if abs(float(axes[1] @ axes[2])) < _PARALLEL_COS:
        return (f"its second and third axes ({names[1]}, {names[2]}) are not parallel; the "
                "thesis's horizontal-axis pictures need them parallel")
    if abs(axes[1][2]) > _LEVEL_SIN:
        return (f"its second axis ({names[1]}) is not horizontal; the thesis's horizontal-axis "
                "pictures need it near horizontal")
    return ""


_ARM_FRAMES: Final = (1, 2, 4)  # the frames on the axes of joints 2, 3 and 5 (the wrist's)


def _arm_points(model: RobotModel, joints: np.ndarray) -> FloatArray:
    """(3, 3) mm: the shoulder, the elbow and the wrist, as the origins of the frames on the
    axes of joints 2, 3 and 5 (joint 4's may sit at the elbow: the PUMA's, the AR4's)."""
    frames = forward_frames(model, joints)
    return np.array([frames[k].matrix[:3, 3] for k in _ARM_FRAMES])


def _nearest_solution(residual: Callable[[np.ndarray], FloatArray], start: np.ndarray
                      ) -> np.ndarray:
    """Angles (rad, within one turn) solving `residual` = 0 near `start`: a wrist whose joints
    line up (the AR4's fourth and sixth at a straight fifth) has a family of solutions, and
    the solver must not slide along it: a weak pull to `start` (residuals then within
    _SOLVED)."""
    angles = least_squares(lambda a: np.concatenate([residual(a), _PULL * (a - start)]),
                           start, xtol=1e-15, ftol=1e-15, gtol=1e-15).x
    return np.asarray((angles + math.pi) % (2 * math.pi) - math.pi, dtype=float)


def stretched_out(model: RobotModel, joints: np.ndarray) -> np.ndarray:
    """`joints` with the second and third joints turned so the upper arm and the forearm lie
    horizontal, reaching away from the first axis (chapter 3: twists are revealed with the
    links outboard of the rotated joint stretched out); the nearest such pose."""
    def residual(angles: np.ndarray) -> FloatArray:
        trial = joints.copy()
        trial[1:3] = angles
        return np.diff(_arm_points(model, trial)[:, 2]) / 1000.0

    def reach(angles: np.ndarray) -> float:
        trial = joints.copy()
        trial[1:3] = angles
        shoulder, elbow, wrist = _arm_points(model, trial)
        return float(min(np.hypot(*wrist[:2]) - np.hypot(*elbow[:2]),
                         np.hypot(*wrist[:2]) - np.hypot(*shoulder[:2])))

    best: tuple[float, np.ndarray] | None = None
    for guess in ([0.0, 0.0], [0.5 * math.pi, 0.0], [-0.5 * math.pi, 0.0],
                  [0.5 * math.pi, -0.5 * math.pi], [-0.5 * math.pi, 0.5 * math.pi]):
        angles = _nearest_solution(residual, np.array(guess))
        limits = model.limits_rad[1:3]
        if (np.max(np.abs(residual(angles))) > _SOLVED or reach(angles) <= 0
                or np.any(angles < limits[:, 0]) or np.any(angles > limits[:, 1])):
            continue
        change = float(np.sum(np.abs(angles - joints[1:3])))
        if best is None or change < best[0] - 1e-9:
            best = (change, angles)
    if best is None:
        raise PlanError(f"no angles of joints 2 and 3 ({', '.join(model.joint_names[1:3])}) lay "
                        "the upper arm and forearm horizontal")
    stretched = joints.copy()
    stretched[1:3] = best[1]
    stretched[np.abs(stretched) < 1e-9] = 0.0
    return stretched


def level_view(model: RobotModel, rig: Rig, joints: np.ndarray) -> np.ndarray:
    """`joints` with the wrist (the joints after the third) turned so the camera looks
    horizontally along the arm, away from the first axis, one image axis upright: the
    thesis's camera on the RM-101 at zero. The nearest such pose within the limits."""
    wrist = slice(3, model.dof)
    mount = rig.mount.transform()
    limits = model.limits_rad[wrist]

    def camera(angles: np.ndarray) -> FloatArray:
        trial = joints.copy()
        trial[wrist] = angles
        return forward(model, trial) @ mount

    across = joint_axes(model, joints)[1]  # the second axis: normal to the arm's plane

    def residual(angles: np.ndarray) -> FloatArray:
        pose = camera(angles)
        view, rows, columns = pose[:3, 2], pose[:3, 0], pose[:3, 1]
        return np.array([view[2], view @ across, rows[2] * columns[2]])

    best: tuple[float, np.ndarray] | None = None
    turns = (0.0, 0.5 * math.pi, -0.5 * math.pi, math.pi)
    for guess in np.array(np.meshgrid(*([turns] * (model.dof - 3)))).reshape(model.dof - 3, -1).T:
        angles = _nearest_solution(residual, joints[wrist] + guess)
        pose = camera(angles)
        ahead = pose[:3, 2] @ np.array([pose[0, 3], pose[1, 3], 0.0])
        if (np.max(np.abs(residual(angles))) > _SOLVED or ahead <= 0
                or np.any(angles < limits[:, 0]) or np.any(angles > limits[:, 1])):
            continue
        trial = joints.copy()
        trial[wrist] = angles
        # A wrist that can still tilt the view without rolling it first (the thesis aims
        # with its wrist pitch), then the nearest.
        change = (float(np.sum(np.abs(angles - joints[wrist])))
                  + (0.0 if _wrist_pitch(model, trial) is not None else 4 * math.pi))
        if best is None or change < best[0] - 1e-9:
            best = (change, angles)
    if best is None:
        raise PlanError("no wrist pose within the limits looks horizontally away from the first "
                        "axis with the image upright; check the camera mount")
    level = joints.copy()
    level[wrist] = best[1]
    level[np.abs(level) < 1e-9] = 0.0
    return level


def thesis_rest_pose(model: RobotModel, rig: Rig) -> np.ndarray:
    """The pose the thesis's pictures start from (the RM-101's zero): upper arm and forearm
    stretched out horizontally (`stretched_out`), the camera looking along the arm with the
    image upright (`level_view`); where the limits do not let the camera look out from the
    stretched arm (the AR4's shoulder cannot lean forward 90 deg), the zero pose levelled."""
    zero = np.zeros(model.dof)
    try:
        return level_view(model, rig, stretched_out(model, zero))
    except PlanError:
        return level_view(model, rig, zero)


def view_pitch_joint(model: RobotModel, joints: np.ndarray) -> int:
    """The wrist joint (index) that tilts the view without rolling it at `joints`: the last
    one after the third whose axis is parallel to the second's (the RM-101's and the UR's
    wrist pitch, the PUMA's wrist bend with its forearm roll at zero); `pitch_joint` when no
    wrist joint is."""
    pitch = _wrist_pitch(model, joints)
    return pitch_joint(model) if pitch is None else pitch


def _wrist_pitch(model: RobotModel, joints: np.ndarray) -> int | None:
    axes = joint_axes(model, joints)
    parallel = [k for k in range(3, model.dof) if abs(float(axes[k] @ axes[1])) > _PARALLEL_COS]
    return parallel[-1] if parallel else None


def aiming_joints(model: RobotModel, rig: Rig, joints_rad: ArrayLike) -> np.ndarray:
    """(N,) for N joint vectors: the joint that best tilts the view where the first joint
    turns it across: of the joints after the first, the one whose turn moves the view
    direction most at right angles to the first joint's move (a camera looking along a
    joint's axis only rolls about it), the last of those within AIMING_SHARE of the best (a
    wrist joint moves the camera least)."""
    joints = np.atleast_2d(np.asarray(joints_rad, dtype=float))
    axes = joint_axes_batch(model, joints)
    view = (forward_batch(model, joints) @ rig.mount.transform())[:, :3, 2]
    moves = np.cross(axes, view[:, None, :])  # how each joint turns the view direction
    first = moves[:, 0, :]
    across = np.linalg.norm(np.cross(moves, first[:, None, :]), axis=2)  # |m_k x m_0|
    across[:, 0] = -1.0
    best = across.max(axis=1, keepdims=True)
    good = across >= AIMING_SHARE * best
    return np.asarray(model.dof - 1 - np.argmax(good[:, ::-1], axis=1), dtype=int)


def image_axes(model: RobotModel, rig: Rig, joints: np.ndarray) -> tuple[int, int]:
    """(image axis across the view, image axis along the world vertical) at `joints`: 0 is
    pixel x, 1 pixel y. The camera may be mounted in landscape or portrait."""
    pose = forward(model, joints) @ rig.mount.transform()
    ahead = pose[:3, 3] + 1000.0 * pose[:3, 2]
    pixels = rig.camera.project(world_to_camera(pose, [ahead, ahead + np.array([0.0, 0.0, 100.0])]))
    change = np.abs(pixels[1] - pixels[0])
    vertical = int(np.argmax(change))
    return 1 - vertical, vertical


def facing(model: RobotModel, rig: Rig, reference: str, start: np.ndarray, *,
            aim_wrist: bool = False, pitch: int | None = None) -> np.ndarray:
    """The body angle that centres the reference's lights horizontally; with `aim_wrist`,
    also the wrist pitch (`pitch`, default `pitch_joint`) that centres the line's middle
    vertically."""
    line = rig.reference(reference).vertical_targets
    low, high = line[0].position_mm, line[-1].position_mm
    middle = (low[0], low[1], 0.5 * (low[2] + high[2]))
    joints = start.copy()
    joints[0] = 0.0
    # The arm's own heading at body 0 (the UR reaches along -x) and the first joint's sense
    # (the AR4's axis points down).
    view = (forward(model, joints) @ rig.mount.transform())[:3, 2]
    heading = math.atan2(view[1], view[0]) if math.hypot(view[0], view[1]) > 0.1 else 0.0
    sense = 1.0 if joint_axes(model, joints)[0][2] >= 0 else -1.0
    azimuth = sense * (math.atan2(middle[1], middle[0]) - heading)
    azimuth = (azimuth + math.pi) % (2 * math.pi) - math.pi
    centre = (np.array([rig.camera.intrinsics.width_px, rig.camera.intrinsics.height_px]) - 1) / 2
    joints[0] = azimuth
    across, vertical = image_axes(model, rig, joints)
    for _ in range(3):  # the two joints interact a little; alternate until both are centred
        joints = solve_joint(model, rig, joints, 0, middle, across, centre[across], azimuth)
        if not aim_wrist:
            return joints
        aim = pitch_joint(model) if pitch is None else pitch
        joints = solve_joint(model, rig, joints, aim, middle, vertical, centre[vertical],
                             joints[aim])
        azimuth = joints[0]
    return joints


def camera_points(model: RobotModel, rig: Rig, joints: FloatArray, points: FloatArray
                   ) -> FloatArray:
    """World points (N, 3) or (N, M, 3) in the nominal camera frame of N joint vectors."""
    poses = forward_batch(model, joints) @ rig.mount.transform()
    rotation, origin = poses[:, :3, :3], poses[:, :3, 3]
    if points.ndim == 2:
        return np.einsum("nji,nj->ni", rotation, points - origin)
    return np.einsum("nji,nmj->nmi", rotation, points - origin[:, None, :])


def visible(model: RobotModel, rig: Rig, joints: FloatArray, reference: str,
            margin_px: float | tuple[float, float]) -> np.ndarray:
    """(N, lights) mask: which lights of `reference` the nominal camera sees at each of N
    joint vectors, in front of it and `margin_px` (one for both image axes, or x and y) inside
    the image."""
    joints = np.atleast_2d(joints)
    points = rig.reference(reference).positions()
    in_camera = camera_points(model, rig, joints,
                               np.broadcast_to(points, (len(joints), *points.shape)))
    pixels = np.nan_to_num(rig.camera.project(in_camera.reshape(-1, 3)), nan=-1e9)
    k = rig.camera.intrinsics
    margin = np.broadcast_to(np.asarray(margin_px, dtype=float), (2,))
    size = np.array([k.width_px, k.height_px], dtype=float)
    inside = np.all((pixels >= -0.5 + margin) & (pixels <= size - 0.5 - margin), axis=1)
    return inside.reshape(in_camera.shape[:2]) & (in_camera[:, :, 2] > 0)


def lights_in_view(model: RobotModel, rig: Rig, joints: FloatArray, reference: str,
                   margin_px: float | tuple[float, float]) -> tuple[str, ...]:
    """The lights of `reference` the nominal camera sees at `joints`, `margin_px` inside."""
    seen = visible(model, rig, joints[None, :], reference, margin_px)[0]
    return tuple(t.id for t, ok in zip(rig.reference(reference).targets, seen, strict=True) if ok)


def check_in_view(model: RobotModel, rig: Rig, joints: np.ndarray, ids: tuple[str, ...],
                   what: str) -> None:
    for target_id in ids:
        pixel = pixel_at(model, rig, joints, target_id)
        if not (np.all(np.isfinite(pixel)) and rig.camera.intrinsics.contains(pixel, 3.0)[0]):
            raise PlanError(
                f"{what}: light {target_id} is out of view at joints "
                f"{', '.join(f'{v:.1f}' for v in np.degrees(joints))} deg (nominal model); "
                "move the reference or change the light heights")


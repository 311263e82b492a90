"""What the 3-D view draws, computed here so that the view only draws it: the arm's links,
joint axes and flange from forward kinematics, the camera and its field of view, the
references and their lights; and a model with its misalignments exaggerated for display.
World frame, mm."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import ArrayLike

from armcal.camera import CameraModel, CameraMount
from armcal.kinematics import forward_frames, frame_positions
from armcal.rig import Rig
from armcal.robot import RobotModel, is_angular
from armcal.transforms import FloatArray

AXIS_LENGTH_MM: Final = 120.0  # drawn length of a joint axis, either side of the joint
FRUSTUM_DEPTH_MM: Final = 400.0  # how far the drawn field of view reaches


@dataclass(frozen=True)
class ArmScene:
    """Points (N, 3) mm. `links`: base, each joint, flange, tool point; `axes`: one segment
    (2, 3) per joint along its z axis; `frustum`: the camera centre and the four corners of
    the view at FRUSTUM_DEPTH_MM, (5, 3)."""

    links: FloatArray
    axes: tuple[FloatArray, ...]
    flange: FloatArray  # 4 x 4
    camera_pose: FloatArray  # 4 x 4
    frustum: FloatArray


@dataclass(frozen=True)
class RigScene:
    """The references as segments (2, 3) from the floor to above the top light, and every
    light (N, 3) with its id."""

    lines: tuple[FloatArray, ...]
    light_ids: tuple[str, ...]
    lights: FloatArray


def arm_scene(model: RobotModel, joints_rad: ArrayLike, camera: CameraModel,
              mount: CameraMount) -> ArmScene:
    frames = forward_frames(model, joints_rad)  # base, each link's end, tool
    links = frame_positions(frames)
    flange, tool = frames[-2].matrix, frames[-1].matrix
    axes = []
    # Joint k turns about the z axis of the frame before link k (the base's for joint 1).
    for frame in frames[:model.dof]:
        origin, direction = frame.matrix[:3, 3], frame.matrix[:3, 2]
        axes.append(np.array([origin - AXIS_LENGTH_MM * direction,
                              origin + AXIS_LENGTH_MM * direction]))
    camera_pose = tool @ mount.transform()
    return ArmScene(links, tuple(axes), flange, camera_pose,
                    frustum(camera, camera_pose, FRUSTUM_DEPTH_MM))


def frustum(camera: CameraModel, camera_pose: FloatArray, depth_mm: float) -> FloatArray:
    """The camera centre and the corners of the picture at `depth_mm` along the optical axis
    (world, mm)."""
    size = camera.intrinsics
    corners = np.array([[0.0, 0.0], [size.width_px, 0.0], [size.width_px, size.height_px],
                        [0.0, size.height_px]])
    rays = camera.rays(corners)
    local = rays / rays[:, 2:3] * depth_mm
    world = local @ camera_pose[:3, :3].T + camera_pose[:3, 3]
    return np.vstack([camera_pose[:3, 3], world])


def rig_scene(rig: Rig, overshoot_mm: float = 100.0) -> RigScene:
    lines = []
    for reference in rig.references:
        vertical = [t.position for t in reference.vertical_targets] or \
            [t.position for t in reference.targets]
        top = max(p[2] for p in vertical) + overshoot_mm
        x, y = vertical[0][0], vertical[0][1]
        lines.append(np.array([[x, y, 0.0], [x, y, top]]))
    targets = rig.targets
    lights = np.array([t.position_mm for t in targets], dtype=float).reshape(-1, 3)
    return RigScene(tuple(lines), tuple(t.id for t in targets), lights)


def exaggerated(nominal: RobotModel, calibrated: RobotModel, factor: float) -> RobotModel:
    """`nominal` plus `factor` times each angular difference (lengths as calibrated), so
    that a 0.1 deg misalignment is visible: factor 1 is the calibrated model itself."""
    changes = {}
    for name in nominal.parameter_names():
        before, after = nominal.parameter(name), calibrated.parameter(name)
        changes[name] = before + factor * (after - before) if is_angular(name) else after
    return nominal.with_parameters(changes)

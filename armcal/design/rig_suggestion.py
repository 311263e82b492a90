"""A rig for any arm (`armcal rig suggest`): plumb lines at distances that suit the arm's reach
and the camera's field of view, light heights spanning the heights the camera reaches around
the shoulder, a mount guess, judged before any motion by the predicted sigmas of the plan the
rig allows (`design_poses`: poses found by aiming the camera, for any arm).

The choices, in order:
1. The arm's extent: the camera's positions over random joint vectors within the limits give
   the reach (largest distance from the first axis) and the shoulder height (the second
   axis's height at zero joints).
2. Light heights: LIGHTS_PER_LINE lights from the shoulder height minus half the reach (not
   below MIN_LIGHT_HEIGHT_MM) to the shoulder height plus half the reach: the heights at which
   the camera looks at the lines level, so that pictures near level see them; each gap
   GAP_RATIO times the one below, so that any two neighbouring lights are told apart.
3. Distance: far enough that the lines stand clear of the arm (REACH_FACTOR times the reach,
   at least CLEARANCE_MM beyond it) and that neighbouring lights fit in one picture together
   (their spacing at most NEIGHBOURS_IN_VIEW of the picture's height); then the candidates
   DISTANCE_FACTORS times that, within the room the user gives, judged by the worst predicted
   misalignment sigma of a design on each.
4. Directions: two lines seen from the base DIRECTION_SPREAD_DEG apart (around the middle of
   the first joint's range, so the body can face both), which makes the first axis's twist
   and skew both observable.
5. Mount: the camera on the tool's axis MOUNT_OFFSET_MM beyond the flange, looking along it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np

from armcal.base.errors import InputError
from armcal.design.poses import DesignOptions, design_poses
from armcal.model.camera import CameraModel
from armcal.model.kinematics import forward_batch, forward_frames
from armcal.model.presets import camera_preset
from armcal.model.rig import RIG_FORMAT, Rig
from armcal.model.robot import RobotModel
from armcal.procedure.plan import PlanError

LIGHTS_PER_LINE: Final = 4
GAP_RATIO: Final = 1.4  # each gap between lights this many times the one below
MIN_LIGHT_HEIGHT_MM: Final = 100.0
REACH_FACTOR: Final = 3.0
CLEARANCE_MM: Final = 500.0
NEIGHBOURS_IN_VIEW: Final = 0.5
DISTANCE_FACTORS: Final = (1.0, 1.5, 2.0)
DIRECTION_SPREAD_DEG: Final = 90.0
MOUNT_OFFSET_MM: Final = 30.0
SUGGEST_PICTURES: Final = 30
SUGGEST_CANDIDATES: Final = 4000
_EXTENT_DRAWS: Final = 4000


class RigSuggestionError(InputError):
    """No rig works for this arm and camera within the room given; says what to change."""


@dataclass(frozen=True)
class ArmExtent:
    reach_mm: float  # the camera's largest distance from the first axis
    shoulder_height_mm: float  # the second joint's axis above the base at zero joints


@dataclass
class RigSuggestion:
    rig: Rig
    distance_mm: float
    heights_mm: tuple[float, ...]
    predicted_sigma_deg: dict[str, dict[str, float | None]]  # axis -> twist/skew -> deg
    worst_sigma_deg: float
    explanations: list[str] = field(default_factory=list)
    tried: list[tuple[float, float | None, str]] = field(default_factory=list)  # (mm, worst, why)


def arm_extent(model: RobotModel, rig: Rig, seed: int = 0) -> ArmExtent:
    rng = np.random.default_rng(seed)
    limits = model.limits_rad
    joints = rng.uniform(limits[:, 0], limits[:, 1], (_EXTENT_DRAWS, model.dof))
    cameras = (forward_batch(model, joints) @ rig.mount.transform())[:, :3, 3]
    base = model.base.transform()
    axis, origin = base[:3, 2], base[:3, 3]
    offsets = cameras - origin
    radial = offsets - np.outer(offsets @ axis, axis)
    reach = float(np.max(np.linalg.norm(radial, axis=1)))
    # The second joint's frame sits on its axis (at zero joints; a one-joint arm: the base).
    frames = forward_frames(model, np.zeros(model.dof))
    return ArmExtent(reach, float(frames[min(1, model.dof - 1)].matrix[2, 3]))


def light_heights(extent: ArmExtent, count: int = LIGHTS_PER_LINE) -> tuple[float, ...]:
    """From the shoulder height minus half the reach to plus half of it, each gap GAP_RATIO
    times the one below: two neighbouring lights alone in a picture tell which two they are
    by their spacing (equal gaps would fit the line in count - 1 ways)."""
    low = max(MIN_LIGHT_HEIGHT_MM, extent.shoulder_height_mm - extent.reach_mm / 2)
    high = max(low + 50.0 * (count - 1), extent.shoulder_height_mm + extent.reach_mm / 2)
    gaps = GAP_RATIO ** np.arange(count - 1)
    steps = np.concatenate([[0.0], np.cumsum(gaps)]) / np.sum(gaps)
    return tuple(round(float(low + (high - low) * f), 0) for f in steps)


def least_distance_mm(extent: ArmExtent, heights: Sequence[float], camera: CameraModel
                      ) -> float:
    """Clear of the arm, and close enough that two neighbouring lights share a picture."""
    k = camera.intrinsics
    spacing = float(np.max(np.diff(heights))) if len(heights) > 1 else 0.0
    field_of_view = min(k.height_px / k.fy, k.width_px / k.fx)  # tan of the narrower angle
    neighbours = spacing / (NEIGHBOURS_IN_VIEW * field_of_view)
    clear = max(REACH_FACTOR * extent.reach_mm, extent.reach_mm + CLEARANCE_MM)
    return float(math.ceil(max(clear, neighbours) / 50.0) * 50.0)


def line_directions(model: RobotModel) -> tuple[float, float]:
    """Two azimuths (rad) DIRECTION_SPREAD_DEG apart about the middle of the first joint's
    range, closer together when the range is narrower."""
    low, high = (float(v) for v in model.limits_rad[0])
    middle = 0.0 if high - low >= 2 * math.pi else (low + high) / 2
    half = min(math.radians(DIRECTION_SPREAD_DEG) / 2, max((high - low) / 2 - 0.2, 0.05))
    return middle - half, middle + half


def rig_document(camera: str | dict[str, Any], distance_mm: float, heights: Sequence[float],
                 azimuths: Sequence[float]) -> dict[str, Any]:
    references = []
    for name, azimuth in zip("AB", azimuths, strict=False):
        references.append({
            "name": name, "kind": "plumb",
            "x_mm": round(distance_mm * math.cos(azimuth), 1),
            "y_mm": round(distance_mm * math.sin(azimuth), 1),
            "heights_mm": list(heights), "position_sigma_mm": 5.0, "height_sigma_mm": 1.0})
    return {"format": RIG_FORMAT, "camera": camera,
            "mount": {"offset_mm": [0.0, 0.0, MOUNT_OFFSET_MM], "roll_deg": 0.0,
                      "pitch_deg": 0.0, "yaw_deg": 0.0},
            "references": references}


def _worst(document: dict[str, Any]) -> tuple[float, dict[str, dict[str, float | None]]]:
    table = document["misalignment_sigma_deg"]
    values = [v for kinds in table.values() for v in kinds.values() if v is not None]
    return (max(values) if values else math.inf), table


def suggest_rig(model: RobotModel, camera: str | dict[str, Any], *, room_mm: float | None = None,
                seed: int = 0, progress: Callable[[str], None] = lambda line: None
                ) -> RigSuggestion:
    """The suggested rig for `model` and a camera (a preset's name or an armcal.camera/1
    object), lines at most `room_mm` from the base; RigSuggestionError when none works."""
    preset = camera if isinstance(camera, str) else "thesis"
    probe = Rig.from_dict(rig_document(camera, 1000.0, (0.0, 1.0), (0.0,)), source="camera")
    extent = arm_extent(model, probe, seed)
    heights = light_heights(extent)
    least = least_distance_mm(extent, heights, probe.camera)
    gaps = np.diff(heights)
    azimuths = line_directions(model)
    explanations = [
        f"the camera reaches {extent.reach_mm:.0f} mm from the first axis; the second axis is "
        f"{extent.shoulder_height_mm:.0f} mm above the base",
        f"lights at {', '.join(f'{h:.0f}' for h in heights)} mm: from the shoulder height minus "
        "half the reach to plus half of it, where the camera looks at the lines level; each "
        f"gap {GAP_RATIO:g} times the one below, so two lights alone in a picture say which "
        "they are",
        f"lines at least {least:.0f} mm from the base: {REACH_FACTOR:g} times the reach and "
        f"{CLEARANCE_MM:.0f} mm beyond it, and neighbouring lights up to "
        f"{float(np.max(gaps)):.0f} mm apart within {100 * NEIGHBOURS_IN_VIEW:.0f} % of the "
        "picture",
        f"two lines at azimuths {math.degrees(azimuths[0]):.0f} and "
        f"{math.degrees(azimuths[1]):.0f} deg (the first joint turns "
        f"{math.degrees(model.limits_rad[0, 0]):.0f}..{math.degrees(model.limits_rad[0, 1]):.0f}"
        " deg): two directions make the first axis's twist and skew both observable",
        f"camera mount guessed on the tool axis {MOUNT_OFFSET_MM:.0f} mm beyond the flange, "
        "looking along it; the calibration measures the true mount"]
    if room_mm is not None and room_mm < least:
        raise RigSuggestionError(
            f"the lines need at least {least:.0f} mm from the base for this arm and camera (the "
            f"arm reaches {extent.reach_mm:.0f} mm), the room allows {room_mm:.0f} mm; give "
            f"more room, or a camera with a wider view")
    distances = sorted({min(least * f, room_mm) if room_mm else least * f
                        for f in DISTANCE_FACTORS})
    tried: list[tuple[float, float | None, str]] = []
    best: tuple[float, float, Rig, dict[str, dict[str, float | None]]] | None = None
    noise_name = preset if preset in ("hd", "thesis") else "thesis"
    for distance in distances:
        rig = Rig.from_dict(rig_document(camera, distance, heights, azimuths),
                            source="suggested rig")
        progress(f"lines at {distance:.0f} mm: designing {SUGGEST_PICTURES} pictures")
        try:
            design = design_poses(model, rig, noise_name, None,
                                  DesignOptions(pictures=SUGGEST_PICTURES,
                                                candidates=SUGGEST_CANDIDATES, seed=seed,
                                                balance_rounds=2, exchange_passes=2))
        except PlanError as error:
            tried.append((distance, None, str(error)))
            progress(f"  no plan: {error}")
            continue
        worst, table = _worst(design.prediction)
        tried.append((distance, worst, ""))
        progress(f"  worst predicted misalignment sigma {worst:.2g} deg")
        if best is None or worst < best[1]:
            best = (distance, worst, rig, table)
    if best is None:
        reasons = "; ".join(f"{d:.0f} mm: {why}" for d, _, why in tried)
        raise RigSuggestionError(
            f"no plan sees the lines at any distance tried ({reasons}); check the robot's "
            "joint limits and the camera mount")
    distance, worst, rig, table = best
    explanations.append(
        f"lines at {distance:.0f} mm: of {', '.join(f'{d:.0f}' for d, _, _ in tried)} mm, the "
        f"one whose designed plan of {SUGGEST_PICTURES} pictures predicts the smallest worst "
        f"misalignment sigma ({worst:.2g} deg, {camera_preset(noise_name).name} camera noise)")
    return RigSuggestion(rig, distance, heights, table, worst, explanations, tried)


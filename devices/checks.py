"""Checks every driver makes before it sends anything: the joint target against the robot's
limits, the camera settings. Each problem comes back as a sentence the user can act on."""

from __future__ import annotations

import math

import numpy as np

from armcal.base.transforms import FloatArray
from devices.protocols import CameraSettings, MoveState, MoveStatus


def joint_target_problems(degrees: FloatArray, limits_deg: FloatArray, robot: str) -> list[str]:
    """What is wrong with a joint target (deg) for a robot with these limits (n x 2 deg)."""
    count = len(limits_deg)
    if np.shape(degrees) != (count,) or not np.all(np.isfinite(degrees)):
        return [f"the {robot} takes {count} finite joint angles, got "
                f"{np.asarray(degrees).tolist()}"]
    return [f"joint {i + 1} at {value:.3f} deg is outside [{low:.1f}, {high:.1f}] deg"
            for i, (value, (low, high)) in enumerate(zip(degrees, limits_deg, strict=True))
            if not low <= value <= high]


def checked_move(joints_rad: FloatArray, limits_deg: FloatArray, robot: str,
                 started_s: float) -> MoveStatus:
    """The status of a move to `joints_rad`, FAILED at once with every problem of the target
    (see `joint_target_problems`), else MOVING for the driver to send and watch."""
    status = MoveStatus(joints_rad, started_s)
    problems = joint_target_problems(np.degrees(status.target_rad), limits_deg, robot)
    if problems:
        status.finish(MoveState.FAILED, "; ".join(problems))
    return status


def exposure_problem(settings: CameraSettings) -> str:
    """Why the exposure cannot be used, or "" when it can."""
    if math.isfinite(settings.exposure_ms) and settings.exposure_ms > 0:
        return ""
    return f"exposure must be a positive number of ms, got {settings.exposure_ms}"

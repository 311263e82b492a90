"""The teaching mode's content: for each step of a plan, why it exists, the equation it feeds
and what its picture should show; and the "what if" of the method: inject a twist or skew
into the simulated arm and see how the lights' path across the picture changes while one
joint turns. Qt-free; the GUI's teaching panel shows it."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

import numpy as np

from armcal.camera import world_to_camera
from armcal.kinematics import forward_batch
from armcal.plan import Plan, Step
from armcal.rig import Rig
from armcal.robot import RobotModel, axis_parameters
from armcal.transforms import FloatArray

# The governing equations in words and symbols (chapter 4; P = B D1 ... Dn E PY CAM, c the
# light in camera coordinates scaled by its taped distance c_z, Fig. 5-3).
EQUATIONS: Final = {
    "4-5": "z equation of the body (4-5): the light seen before and after turning only the "
           "body has one height in the base frame, (P(theta1_a) c_a)_z = (P(theta1_b) c_b)_z; "
           "only the camera terms remain, and the twist (facing A) and skew (facing B) come "
           "out together (4-6, 4-7).",
    "4-13, 4-14": "y equation of the shoulder (4-13): a lower and an upper light of one plumb "
                  "line share the base y, (P(theta2_a) c_lower)_y = (P(theta2_b) c_upper)_y, "
                  "solved for the twist (4-14). The skew is not observable: it equals an "
                  "offset of the body joint.",
    "4-19, 4-20, 4-21": "y equations of the elbow (4-19): as for the shoulder with the "
                        "forearm turning, once with the upper arm level (twist) and once "
                        "with it vertical and the elbow near -90 deg (skew, Fig. 4-4), "
                        "solved together (4-20, 4-21).",
    "PY": "pitch-yaw (PY): one light at a known configuration fixes the camera's pitch and "
          "yaw, absorbing the mount error and the misalignments found so far.",
    "line fit": "vertical-line fit: the least-squares line through the lights of one plumb "
                "line is the true vertical in the camera; its angle gives the camera's roll.",
}
PICTURE_SHOWS: Final = {
    "vertical": "all lights of the line, one above the other: a nearly straight line whose "
                "tilt in the picture is the camera's roll",
    "first": "the light on one side of the view (body) or the lower light centred "
             "(horizontal axes)",
    "second": "the same light on the other side (body) or the upper light centred: a "
              "misalignment shows as a height change (body) or a sideways shift (horizontal)",
    "py": "one light near the centre: where it lands gives the camera's pitch and yaw",
}
PATH_SAMPLES: Final = 25


@dataclass(frozen=True)
class Lesson:
    step_id: str
    title: str
    explanation: str
    equation: str  # the governing equation in words, "" for a move
    picture: str  # what the picture should show, "" when the step takes none


def lesson(plan: Plan, step_id: str) -> Lesson:
    step = plan.step(step_id)
    equation = EQUATIONS.get(step.equation, "")
    if not equation and step.kind == "capture":
        feeding = [s for s in plan.steps if step.id in s.depends_on and s.equation]
        equation = EQUATIONS.get(feeding[0].equation, "") if feeding else ""
    if not equation and step.kind == "capture":
        solve = next((s for s in plan.steps if s.kind == "solve_axis" and s.axis == step.axis),
                     None)
        equation = EQUATIONS.get(solve.equation, "") if solve else ""
    picture = PICTURE_SHOWS.get(step.role, "") if step.kind == "capture" else ""
    title = f"{step.axis or 'model'}: {step.kind.replace('_', ' ')} ({step.id})"
    return Lesson(step.id, title, step.explanation, equation, picture)


def with_misalignment(nominal: RobotModel, axis: str, twist_rad: float,
                      skew_rad: float) -> RobotModel:
    """`nominal` with the joint axis `axis` twisted and skewed by the given amounts."""
    twist_name, skew_name = axis_parameters(nominal)[axis]
    return nominal.with_parameters({twist_name: nominal.parameter(twist_name) + twist_rad,
                                    skew_name: nominal.parameter(skew_name) + skew_rad})


def turning_joint(plan: Plan, step: Step) -> tuple[int, FloatArray, FloatArray] | None:
    """For a picture taken as one joint turns between two pictures (first -> second), the
    joint's index and the two joint vectors (radians); None for other steps."""
    group = step.id.rsplit(".", 1)[0]
    try:
        first = plan.step(f"{group}.first.move")
        second = plan.step(f"{group}.second.move")
    except KeyError:
        return None
    start, end = np.radians(first.joints_deg), np.radians(second.joints_deg)
    moving = np.flatnonzero(np.abs(end - start) > 1e-9)
    if len(moving) != 1:
        return None
    return int(moving[0]), start, end


def light_paths(model: RobotModel, rig: Rig, start_rad: FloatArray, end_rad: FloatArray,
                target_ids: tuple[str, ...], samples: int = PATH_SAMPLES
                ) -> dict[str, FloatArray]:
    """Where each light lands in the picture (samples, 2) px as the arm moves in a straight
    line of joint angles from `start_rad` to `end_rad`; NaN where it is behind the camera."""
    fractions = np.linspace(0.0, 1.0, samples)[:, None]
    joints = start_rad[None, :] + fractions * (end_rad - start_rad)[None, :]
    poses = forward_batch(model, joints) @ rig.mount.transform()
    taped = {t.id: t.position for t in rig.targets}
    paths = {}
    for target_id in target_ids:
        pixels = np.full((samples, 2), np.nan)
        for index, pose in enumerate(poses):
            point = world_to_camera(pose, taped[target_id])
            if point[0, 2] > 0:
                pixels[index] = rig.camera.project(point)[0]
        paths[target_id] = pixels
    return paths


@dataclass(frozen=True)
class WhatIf:
    """The lights' paths during one step's joint turn for the nominal arm and for the arm with
    an injected misalignment (px), and the largest difference between them."""

    step_id: str
    joint_index: int
    nominal_paths: dict[str, FloatArray]
    injected_paths: dict[str, FloatArray]
    largest_shift_px: float


def what_if(nominal: RobotModel, rig: Rig, plan: Plan, step_id: str, axis: str,
            twist_deg: float, skew_deg: float) -> WhatIf | None:
    """The what-if of a picture pair: None when the step is not part of a one-joint turn."""
    step = plan.step(step_id)
    turn = turning_joint(plan, step)
    if turn is None:
        return None
    index, start, end = turn
    ids = tuple(plan.step(f"{step.id.rsplit('.', 1)[0]}.first").targets) if \
        step.kind != "capture" else step.targets
    line = tuple(t.id for t in rig.reference(step.reference).targets) if step.reference else ids
    injected = with_misalignment(nominal, axis, math.radians(twist_deg), math.radians(skew_deg))
    before = light_paths(nominal, rig, start, end, line)
    after = light_paths(injected, rig, start, end, line)
    shifts = [np.nanmax(np.linalg.norm(after[i] - before[i], axis=1)) for i in line
              if np.any(np.isfinite(after[i][:, 0]) & np.isfinite(before[i][:, 0]))]
    return WhatIf(step_id, index, before, after, float(max(shifts)) if shifts else 0.0)

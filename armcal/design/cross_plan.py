"""Plans for a rig with cross references (chapter 7 of the thesis): a plumb line plus a
horizontal pair of lights at one height.

The thesis measures a horizontal axis with two lights on one vertical: turning that axis alone
between a picture of the lower and one of the upper light, the two must share the base y
coordinate (eq. 4-13). The vertical (body) axis had no such pair, so the thesis fitted the
orientation of the line in the image instead. A cross reference gives it one: turning the body
alone between a picture of each light of the horizontal pair, the two must share the base z
coordinate. `cross_plan` is the thesis plan (`armcal.procedure.thesis_plan.make_plan`) plus
these two pictures
for every cross reference of the rig; the least-squares solver (`--method lsq`, `armcal predict`)
uses them with all the others. The thesis solver's equations do not: no solve step depends on
them.
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np

from armcal.base.transforms import FloatArray
from armcal.design.poses import aim, default_margin
from armcal.model.kinematics import forward
from armcal.model.rig import Rig
from armcal.model.robot import RobotModel
from armcal.model.targets import Reference
from armcal.procedure.plan import Plan, PlanError, PlanOptions, Step
from armcal.procedure.thesis_plan import make_plan
from armcal.procedure.view_geometry import image_axes, lights_in_view

_BODY: Final = 0
_STEP_RAD: Final = 1e-6


def _across_pixel(model: RobotModel, rig: Rig, joints: FloatArray, point: FloatArray,
                  across: int) -> float:
    pose = forward(model, joints) @ rig.mount.transform()
    in_camera = (point - pose[:3, 3]) @ pose[:3, :3]
    if in_camera[2] <= 0:
        return math.nan
    return float(rig.camera.project(in_camera[None, :])[0, across])


def _turn_body(model: RobotModel, rig: Rig, joints: FloatArray, point: FloatArray,
               across: int, goal_px: float) -> FloatArray:
    """`joints` with only the body turned so that `point` lands at `goal_px` across the view."""
    turned = joints.copy()
    for _ in range(20):
        here = _across_pixel(model, rig, turned, point, across)
        moved = turned.copy()
        moved[_BODY] += _STEP_RAD
        slope = (_across_pixel(model, rig, moved, point, across) - here) / _STEP_RAD
        if not (math.isfinite(here) and math.isfinite(slope)) or abs(slope) < 1e-9:
            break
        turned[_BODY] += float(np.clip((goal_px - here) / slope, -0.2, 0.2))
        if abs(goal_px - here) < 1e-6:
            return turned
    raise PlanError(f"turning the body alone does not bring the light at "
                    f"{', '.join(f'{v:.0f}' for v in point)} mm to the middle of the view; "
                    "check the cross reference's position and span")


def cross_steps(model: RobotModel, rig: Rig, reference: Reference, frames: int,
                margin_px: float) -> list[Step]:
    """The two pictures of the body's two-target procedure on `reference`'s horizontal pair:
    arm stretched out, the first light centred by the body and the wrist pitch, then the body
    alone turned until the second light is centred across the view."""
    pair = [t for t in reference.targets if t.role == "horizontal"]
    if len(pair) != 2:
        raise PlanError(f"reference {reference.name} is not a cross: it has {len(pair)} "
                        "horizontal lights, a cross has two")
    k = rig.camera.intrinsics
    centre = (np.array([k.width_px, k.height_px], dtype=float) - 1) / 2
    first_light, second_light = pair
    start = np.zeros(model.dof)
    start[_BODY] = math.atan2(first_light.position_mm[1], first_light.position_mm[0])
    first = aim(model, rig, start[None, :], first_light.position, centre[None, :])[0]
    if not np.all(np.isfinite(first)):
        raise PlanError(f"the body and the wrist pitch cannot centre light {first_light.id} "
                        f"with the arm stretched out; check reference {reference.name}")
    across, _ = image_axes(model, rig, first)
    second = _turn_body(model, rig, first, second_light.position, across, centre[across])
    steps: list[Step] = []
    prefix = f"body.cross.{reference.name}"
    for role, joints, light, why_move, why_capture in (
            ("first", first, first_light,
             f"Face the horizontal pair of cross {reference.name} with shoulder and elbow "
             f"stretched out; body and wrist pitch centre light {first_light.id}.",
             f"Record light {first_light.id} of the horizontal pair (and any other light of "
             f"{reference.name} in view)."),
            ("second", second, second_light,
             f"Turn only the body until light {second_light.id} is centred across the view "
             "(chapter 7: the cross gives the vertical axis the two-target procedure of the "
             "horizontal ones).",
             f"Record light {second_light.id}: both lights of the pair hang at one height, so "
             "they share the base z coordinate, as the lights of a plumb line share base y for "
             "a horizontal axis (eq. 4-13). The least-squares solver uses both pictures.")):
        violations = model.limit_violations(joints)
        if violations:
            raise PlanError(f"{prefix}.{role}: the pose needs {'; '.join(violations)}")
        ids = lights_in_view(model, rig, joints, reference.name, margin_px)
        if light.id not in ids:
            raise PlanError(f"{prefix}.{role}: light {light.id} is not {margin_px:.0f} px inside "
                            f"the view at joints "
                            f"{', '.join(f'{v:.1f}' for v in np.degrees(joints))} deg")
        move_id = f"{prefix}.{role}.move"
        steps.append(Step(move_id, "move", why_move, axis="body",
                          joints_deg=tuple(float(v) for v in np.degrees(joints))))
        steps.append(Step(f"{prefix}.{role}", "capture", why_capture, axis="body",
                          targets=ids, reference=reference.name, frames=frames,
                          depends_on=(move_id,), role=role))
    return steps


def cross_plan(model: RobotModel, rig: Rig, options: PlanOptions,
               margin_px: float | None = None) -> Plan:
    """The thesis plan for `rig` plus the body's two-target pictures on every cross reference."""
    crosses = [r for r in rig.references if r.kind == "cross"]
    if not crosses:
        raise PlanError("the rig has no cross reference (a reference with \"kind\": \"cross\"); "
                        "see resources/rigs/rm101-cross.json")
    plan = make_plan(model, rig, options)
    margin = default_margin(rig) if margin_px is None else margin_px
    steps = list(plan.steps)
    for reference in crosses:
        steps += cross_steps(model, rig, reference, options.frames_per_picture, margin)
    return Plan(plan.robot, plan.camera, tuple(steps),
                {**plan.options, "cross_references": [r.name for r in crosses]})

"""The calibration sequence of the thesis (flowchart Fig. 5-4) as data.

A `Plan` is a list of `Step`s forming a graph (each step names the steps it depends on). It
is generated from the nominal robot model and the rig by the chapter-3 rules:

- twists are revealed by rotations near 0 deg, skews near +-90 deg, with the links outboard
  of the rotated joint stretched out;
- the body (vertical axis) is rotated so the lights of a reference appear first on one side
  of the view, then on the other (twist on reference A near body 0, skew on reference B near
  body 90 deg);
- a horizontal axis is rotated so a lower, then an upper light of one line is centred;
- before each horizontal-axis step one picture of a light at a known configuration gives the
  camera's pitch and yaw (PY);
- each equation must be sensitive to its own unknown and not to the other: the elbow's twist
  and skew poses tilt the upper arm by the small angle (about 2 deg on the RM-101 rig) at which
  the model's own sensitivities (`horizontal_sensitivity`) show the twist equation blind to
  the skew and the skew equation blind to the twist (`_PlanBuilder.decoupled` says why).

Poses are solved numerically on the nominal model, so the rules work for any arm of the
body-shoulder-elbow topology (vertical first axis, then parallel horizontal axes).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Final, Literal

import numpy as np
from scipy.optimize import brentq, root_scalar

from armcal.camera import CameraMount, world_to_camera
from armcal.errors import InputError
from armcal.files import write_json_atomic
from armcal.kinematics import forward, forward_batch
from armcal.rig import Rig
from armcal.robot import RobotModel, axis_parameters

PLAN_FORMAT: Final = "armcal.plan/1"
StepKind = Literal["move", "capture", "fit_vertical", "solve_pitch_yaw", "solve_axis",
                   "update_model"]
AXES: Final = ("body", "shoulder", "elbow")
_SIDE_FRACTION: Final = 0.08  # lights this far from the image edge on the body pictures
_MAX_TILT_RAD: Final = math.radians(15.0)  # largest inboard tilt that decouples an equation
_LEAK_TOLERANCE: Final = 1e-5  # share of the other unknown an equation may keep


class PlanError(InputError):
    """The plan cannot be made for this robot and rig, with the reason."""


@dataclass(frozen=True)
class Step:
    """One node of the sequence. Acquisition steps: `move` (to `joints_deg`) and `capture`
    (average `frames` pictures, detect, associate the `targets`). Compute steps consume the
    observations of the steps they depend on."""

    id: str
    kind: StepKind
    explanation: str
    axis: str = ""
    joints_deg: tuple[float, ...] = ()
    targets: tuple[str, ...] = ()
    reference: str = ""
    frames: int = 1
    equation: str = ""
    depends_on: tuple[str, ...] = ()
    role: str = ""  # what a picture is for: "vertical", "py", "first", "second"
    min_targets: int = 0  # a picture with fewer of its lights is retaken; 0: all of them


@dataclass(frozen=True)
class Plan:
    robot: str
    camera: str
    steps: tuple[Step, ...]
    options: dict[str, Any] = field(default_factory=dict)

    def step(self, step_id: str) -> Step:
        for step in self.steps:
            if step.id == step_id:
                return step
        raise KeyError(f"the plan has no step {step_id!r}")

    def captures(self) -> list[Step]:
        return [s for s in self.steps if s.kind == "capture"]

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": PLAN_FORMAT,
            "robot": self.robot,
            "camera": self.camera,
            "options": self.options,
            "steps": [
                {key: (list(value) if isinstance(value, tuple) else value)
                 for key, value in asdict(step).items()}
                for step in self.steps
            ],
        }

    @classmethod
    def from_dict(cls, document: Any, *, source: str = "<plan>") -> Plan:
        if not isinstance(document, dict) or document.get("format") != PLAN_FORMAT:
            raise PlanError(f"{source}: not an {PLAN_FORMAT} document")
        steps = []
        for index, entry in enumerate(document.get("steps", [])):
            fields: dict[str, Any] = {
                key: (tuple(value) if isinstance(value, list) else value)
                for key, value in entry.items()}
            try:
                steps.append(Step(**fields))
            except TypeError as error:
                raise PlanError(f"{source}: field 'steps[{index}]': {error}") from None
        return cls(str(document.get("robot", "")), str(document.get("camera", "")),
                   tuple(steps), dict(document.get("options", {})))

    def save(self, path: str | Path) -> None:
        write_json_atomic(path, self.to_dict())

    def summary(self) -> str:
        """A readable listing: one line per step, what it does and why."""
        lines = [f"Plan for {self.robot} with the {self.camera} camera: {len(self.steps)} steps, "
                 f"{len(self.captures())} pictures"]
        for number, step in enumerate(self.steps, start=1):
            what: str = step.kind
            if step.kind == "move":
                what += " to " + ", ".join(f"{v:.2f}" for v in step.joints_deg) + " deg"
            elif step.kind == "capture":
                what += f" {step.frames} frame(s) of {', '.join(step.targets)}"
            elif step.equation:
                what += f" (eq. {step.equation})"
            lines.append(f"{number:3d}. {step.id:<28} {what}")
            lines.append(f"     {step.explanation}")
        return "\n".join(lines)


@dataclass(frozen=True)
class PlanOptions:
    frames_per_picture: int = 10  # the thesis averaged ten pictures
    # One frame's centroid repeatability, px, for choosing light pairs (thesis: 0.2-0.32 px;
    # the hd preset's detector: about 0.02 px).
    centroid_sigma_px: float = 0.25
    include_wrist: bool = False
    body_reference: str = "A"
    skew_reference: str = "B"


def _pixel(model: RobotModel, rig: Rig, joints_rad: np.ndarray,
           target: str | tuple[float, float, float]) -> np.ndarray:
    """Nominal pixel of a light (by id) or of a point (mm) at `joints_rad`."""
    point = next(t for t in rig.targets if t.id == target).position_mm if isinstance(
        target, str) else target
    pose = forward(model, joints_rad) @ rig.mount.transform()
    return rig.camera.project(world_to_camera(pose, [point]))[0]


def _grid_pixels(model: RobotModel, rig: Rig, joints: np.ndarray,
                 point: np.ndarray) -> np.ndarray:
    """Nominal pixels (N, 2) of one point (mm) for N joint vectors; NaN behind the camera."""
    poses = forward_batch(model, joints) @ rig.mount.transform()
    in_camera = np.einsum("nji,nj->ni", poses[:, :3, :3], point[None, :] - poses[:, :3, 3])
    pixels = rig.camera.project(in_camera)
    return np.where(in_camera[:, 2:3] > 0, pixels, np.nan)


def _solve_joint(
    model: RobotModel, rig: Rig, base_joints: np.ndarray, joint: int,
    target_id: str | tuple[float, float, float], axis: int, goal_px: float, around_rad: float,
    span_rad: float = math.radians(30),
) -> np.ndarray:
    """Joint `joint` turned (near `around_rad`) so that `target_id` lands at pixel coordinate
    `goal_px` along image `axis` (0 = x, 1 = y)."""

    def offset(angle: float) -> float:
        joints = base_joints.copy()
        joints[joint] = angle
        value = _pixel(model, rig, joints, target_id)[axis]
        return float(value - goal_px) if np.isfinite(value) else float("nan")

    grid = np.linspace(around_rad - span_rad, around_rad + span_rad, 241)
    trials = np.repeat(base_joints[None, :], len(grid), axis=0)
    trials[:, joint] = grid
    point = np.array(next(t for t in rig.targets if t.id == target_id).position_mm
                     if isinstance(target_id, str) else target_id, dtype=float)
    values = _grid_pixels(model, rig, trials, point)[:, axis] - goal_px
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


WRIST_PITCH: Final = 3


def horizontal_sensitivity(model: RobotModel, rig: Rig,
                           pictures: tuple[tuple[np.ndarray, str], ...], parameter: str,
                           step: float = 1e-6) -> float:
    """First-order change (mm per unit of `parameter`, radians or mm) of a horizontal axis's
    equation when the true arm differs from `model` in `parameter`: the lower light's position
    across the view minus the upper one's, each reconstructed from its picture at its taped
    depth, after PY has put the PY light where it was seen.

    `pictures` are (joints, light) of the PY, first (lower light) and second (upper light)
    pictures. Linearised, as the thesis's equations are solved near nominal: the measured
    pixels move by d pixel / d parameter, PY moves the mount's pitch and yaw to absorb the PY
    light's move, and what is left of each light's move, scaled by its depth over the focal
    length, is its error across the view. Checked against the solver's own equation in
    tests/test_plan_decoupling.py."""
    intrinsics = rig.camera.intrinsics
    truth = model.with_parameter_deltas({parameter: step})
    mount = rig.mount
    turned = [CameraMount(mount.offset_mm, mount.roll, mount.pitch + step, mount.yaw),
              CameraMount(mount.offset_mm, mount.roll, mount.pitch, mount.yaw + step)]
    moved, mount_rates, poses = [], [], []
    for joints, target_id in pictures:
        point = [next(t for t in rig.targets if t.id == target_id).position_mm]
        pose = forward(model, joints) @ mount.transform()
        here = rig.camera.project(world_to_camera(pose, point))[0]
        seen = rig.camera.project(world_to_camera(forward(truth, joints) @ mount.transform(),
                                                  point))[0]
        moved.append((seen - here) / step)
        mount_rates.append(np.column_stack([
            (rig.camera.project(world_to_camera(forward(model, joints) @ m.transform(),
                                                point))[0] - here) / step for m in turned]))
        poses.append((pose, world_to_camera(pose, point)[0][2]))
    py_change = np.linalg.solve(mount_rates[0], moved[0])
    view = poses[0][0][:3, 2]
    across = np.array([-view[1], view[0], 0.0]) / math.hypot(view[0], view[1])
    lateral = []
    for index in (1, 2):
        left = moved[index] - mount_rates[index] @ py_change  # measured minus PY's prediction
        pose, depth = poses[index]
        in_camera = np.array([left[0] / intrinsics.fx, left[1] / intrinsics.fy, 0.0]) * depth
        lateral.append(float(across @ (pose[:3, :3] @ in_camera)))
    return lateral[0] - lateral[1]


def image_axes(model: RobotModel, rig: Rig, joints: np.ndarray) -> tuple[int, int]:
    """(image axis across the view, image axis along the world vertical) at `joints`: 0 is
    pixel x, 1 pixel y. The camera may be mounted in landscape or portrait."""
    pose = forward(model, joints) @ rig.mount.transform()
    ahead = pose[:3, 3] + 1000.0 * pose[:3, 2]
    pixels = rig.camera.project(world_to_camera(pose, [ahead, ahead + np.array([0.0, 0.0, 100.0])]))
    change = np.abs(pixels[1] - pixels[0])
    vertical = int(np.argmax(change))
    return 1 - vertical, vertical


def _facing(model: RobotModel, rig: Rig, reference: str, start: np.ndarray, *,
            aim_wrist: bool = False) -> np.ndarray:
    """The body angle that centres the reference's lights horizontally; with `aim_wrist`,
    also the wrist pitch that centres the line's middle vertically."""
    line = rig.reference(reference).vertical_targets
    low, high = line[0].position_mm, line[-1].position_mm
    middle = (low[0], low[1], 0.5 * (low[2] + high[2]))
    azimuth = math.atan2(middle[1], middle[0])
    centre = (np.array([rig.camera.intrinsics.width_px, rig.camera.intrinsics.height_px]) - 1) / 2
    joints = start.copy()
    joints[0] = azimuth
    across, vertical = image_axes(model, rig, joints)
    for _ in range(3):  # the two joints interact a little; alternate until both are centred
        joints = _solve_joint(model, rig, joints, 0, middle, across, centre[across], azimuth)
        if not aim_wrist:
            return joints
        joints = _solve_joint(model, rig, joints, WRIST_PITCH, middle, vertical,
                              centre[vertical], joints[WRIST_PITCH])
        azimuth = joints[0]
    return joints


def _check_in_view(model: RobotModel, rig: Rig, joints: np.ndarray, ids: tuple[str, ...],
                   what: str) -> None:
    for target_id in ids:
        pixel = _pixel(model, rig, joints, target_id)
        if not (np.all(np.isfinite(pixel)) and rig.camera.intrinsics.contains(pixel, 3.0)[0]):
            raise PlanError(
                f"{what}: light {target_id} is out of view at joints "
                f"{', '.join(f'{v:.1f}' for v in np.degrees(joints))} deg (nominal model); "
                "move the reference or change the light heights")


def make_plan(model: RobotModel, rig: Rig, options: PlanOptions | None = None) -> Plan:
    """The thesis's sequence (body, shoulder, elbow; optionally the wrist) for this arm and rig."""
    options = options or PlanOptions()
    if model.dof < 4:
        raise PlanError(f"robot '{model.name}' has {model.dof} joints; the procedure needs a body, "
                        "shoulder, elbow and a wrist pitch to aim the camera")
    for name in (options.body_reference, options.skew_reference):
        try:
            rig.reference(name)
        except KeyError as error:
            raise PlanError(str(error.args[0])) from None
    builder = _PlanBuilder(model, rig, options)
    builder.body()
    builder.horizontal("shoulder", joint=1, solve_skew=False)
    builder.horizontal("elbow", joint=2, solve_skew=True)
    if options.include_wrist:
        builder.horizontal("wrist", joint=3, solve_skew=False)
    return Plan(model.name, rig.camera.name, tuple(builder.steps),
                {"frames_per_picture": options.frames_per_picture,
                 "include_wrist": options.include_wrist,
                 "body_reference": options.body_reference,
                 "skew_reference": options.skew_reference})


class _PlanBuilder:
    def __init__(self, model: RobotModel, rig: Rig, options: PlanOptions) -> None:
        self.model = model
        self.rig = rig
        self.options = options
        self.steps: list[Step] = []

    def picture(self, step_id: str, joints: np.ndarray, ids: tuple[str, ...], *, axis: str,
                role: str, reference: str, why_move: str, why_capture: str,
                min_targets: int = 0) -> str:
        _check_in_view(self.model, self.rig, joints, ids, step_id)
        limits = self.model.limit_violations(joints)
        if limits:
            raise PlanError(f"{step_id}: the pose needs {'; '.join(limits)}")
        move_id = f"{step_id}.move"
        self.steps.append(Step(move_id, "move", why_move, axis=axis,
                               joints_deg=tuple(float(v) for v in np.degrees(joints))))
        self.steps.append(Step(step_id, "capture", why_capture, axis=axis, targets=ids,
                               reference=reference, frames=self.options.frames_per_picture,
                               depends_on=(move_id,), role=role, min_targets=min_targets))
        return step_id

    def body(self) -> None:
        rig, model = self.rig, self.model
        solved: list[str] = []
        for kind, reference in (("twist", self.options.body_reference),
                                ("skew", self.options.skew_reference)):
            line = rig.reference(reference)
            ids = tuple(t.id for t in line.vertical_targets)
            centre = _facing(model, rig, reference, np.zeros(model.dof), aim_wrist=True)
            middle = line.vertical_targets[len(line.vertical_targets) // 2].id
            across, _ = image_axes(model, rig, centre)
            size = (rig.camera.intrinsics.width_px, rig.camera.intrinsics.height_px)[across]
            left = _solve_joint(model, rig, centre, 0, middle, across, _SIDE_FRACTION * size,
                                centre[0], math.radians(20))
            right = _solve_joint(model, rig, centre, 0, middle, across,
                                 (1 - _SIDE_FRACTION) * size, centre[0], math.radians(20))
            prefix = f"body.{kind}"
            vertical = self.picture(
                f"{prefix}.vertical", centre, ids, axis="body", role="vertical",
                reference=reference,
                why_move=f"Face reference {reference} with shoulder and elbow stretched out "
                         "(chapter 3: links outboard of the rotated joint stretched out).",
                why_capture=f"All lights of line {reference}: the least-squares line through "
                            "them is the true vertical in the camera (it absorbs the camera's "
                            "roll), and one light fixes the camera's pitch and yaw.",
                min_targets=min(3, len(ids)))
            first = self.picture(
                f"{prefix}.first", left, ids, axis="body", role="first",
                reference=reference,
                why_move=f"Turn the body so line {reference} appears on one side of the view "
                         f"(Fig. 3-8); body {kind}s show as a vertical shift of the light.",
                why_capture=f"Record the lights of line {reference} on one side of the view (the "
                            f"thesis recorded one, {middle}; each light seen twice adds an "
                            "equation).", min_targets=2)
            second = self.picture(
                f"{prefix}.second", right, ids, axis="body", role="second",
                reference=reference,
                why_move=f"Turn the body the other way so line {reference} appears on the other "
                         "side of the view.",
                why_capture="Record the same lights; each one's z in the base frame must equal "
                            "that of the first picture (eq. 4-5).", min_targets=2)
            self.steps.append(Step(
                f"{prefix}.fit_vertical", "fit_vertical",
                "Fit the line through the lights: its direction in the image is the vertical.",
                axis="body", reference=reference, equation="line fit", depends_on=(vertical,)))
            self.steps.append(Step(
                f"{prefix}.pitch_yaw", "solve_pitch_yaw",
                "Solve the camera's pitch and yaw from one light at a known configuration.",
                axis="body", reference=reference, equation="PY",
                depends_on=(vertical, f"{prefix}.fit_vertical")))
            solved += [first, second, f"{prefix}.pitch_yaw"]
        self.steps.append(Step(
            "body.solve", "solve_axis",
            "Solve the two body equations (twist facing A near 0 deg, skew facing B near 90 deg) "
            "together by under-relaxed Gauss-Seidel (eq. 4-5, 4-6, 4-7).",
            axis="body", equation="4-5", depends_on=tuple(solved)))
        self.steps.append(Step(
            "body.update", "update_model",
            "Put the body twist and skew into the base transform B before the next axis.",
            axis="body", depends_on=("body.solve",)))

    def light_pair(self, joints: np.ndarray, reference: str) -> tuple[str, str]:
        """The lower and upper light for a horizontal axis: the pair with the smallest
        predicted error of the base-y equation. A taller pair is a longer lever against pixel
        noise; but the taped position of the line is uncertain across the view, which tilts PY's
        yaw by that error over the distance, and that shifts the two lights apart in proportion
        to the difference of their depths: lights below or above the camera are deeper."""
        line = self.rig.reference(reference).vertical_targets
        camera = forward(self.model, joints) @ self.rig.mount.transform()
        height = camera[2, 3]
        distance = float(np.hypot(*(np.array(line[0].position_mm[:2]) - camera[:2, 3])))
        focal = 0.5 * (self.rig.camera.intrinsics.fx + self.rig.camera.intrinsics.fy)
        pixel_noise_mm = (math.sqrt(2.0) * self.options.centroid_sigma_px
                          / math.sqrt(self.options.frames_per_picture) * distance / focal)
        best: tuple[float, str, str] | None = None
        for i, low in enumerate(line):
            for high in line[i + 1:]:
                span = high.position_mm[2] - low.position_mm[2]
                depth_difference = abs((low.position_mm[2] - height) ** 2
                                       - (high.position_mm[2] - height) ** 2) / (2 * distance)
                tape_mm = low.sigma_mm[1] * depth_difference / distance
                error = math.hypot(pixel_noise_mm, tape_mm) / span
                if best is None or error < best[0]:
                    best = (error, low.id, high.id)
        assert best is not None  # a line has at least two lights (checked by the rig reader)
        return best[1], best[2]

    def centred(self, base: np.ndarray, joint: int,
                ids: tuple[str, ...]) -> list[np.ndarray]:
        """`base` with only `joint` turned to centre each light vertically in the view."""
        _, up = image_axes(self.model, self.rig, base)
        size = (self.rig.camera.intrinsics.width_px, self.rig.camera.intrinsics.height_px)[up]
        return [_solve_joint(self.model, self.rig, base, joint, target_id, up, (size - 1) / 2,
                             base[joint]) for target_id in ids]

    def decoupled(self, axis: str, kind: str, joint: int, base: np.ndarray, reference: str,
                  ids: tuple[str, str, str]) -> tuple[np.ndarray, float, float]:
        """The pose for one of an axis's two equations with the joint inboard of the axis
        turned by the small angle at which that equation no longer sees the other unknown.

        Why it sees it at all: the other unknown turns the outboard links about the vertical
        (at the twist pose the skew axis is vertical, at the skew pose the twist axis), which
        shifts both lights of the line alike across the view; PY takes that for a turn of the
        camera, and a turn of the camera shifts each light in proportion to its depth. A light
        centred by turning only `joint` has a depth set by its distance from that joint's axis,
        so the two lights' depths differ when they are not symmetric about the axis's height:
        the equation then reads (mean light height - axis height) / depth of the other unknown
        (about 5 %). Tilting the inboard link by a small angle tilts the other unknown's axis
        off the vertical, adding a roll of the opposite sign; at the tilt found here (from the
        model's own sensitivities, `horizontal_sensitivity`) the two cancel and the equation
        is sensitive only to its own unknown. Returns (base, tilt rad, the other unknown's
        share in the equation without the tilt)."""
        twist_name, skew_name = axis_parameters(self.model)[axis]
        own, other = (twist_name, skew_name) if kind == "twist" else (skew_name, twist_name)
        inboard = joint - 1

        def pose(tilt: float) -> np.ndarray:
            trial = base.copy()
            trial[inboard] += tilt
            return _facing(self.model, self.rig, reference, trial)

        def leak(tilt: float) -> float:
            poses = self.centred(pose(tilt), joint, ids)
            pictures = tuple(zip(poses, ids, strict=True))
            value = (horizontal_sensitivity(self.model, self.rig, pictures, other)
                     / horizontal_sensitivity(self.model, self.rig, pictures, own))
            if not math.isfinite(value):
                raise ArithmeticError(f"no sensitivity of the {axis} {kind} equation")
            return value

        untilted = leak(0.0)
        if abs(untilted) < _LEAK_TOLERANCE:  # the lights are symmetric about the axis already
            return base, 0.0, untilted
        try:
            # The leak changes by about the tangent of the tilt: a secant from 0 and 1 deg.
            result = root_scalar(leak, x0=0.0, x1=math.radians(1.0), method="secant",
                                 xtol=1e-7, maxiter=20)
            tilt = float(result.root)
            ok = (result.converged and math.isfinite(tilt) and abs(tilt) <= _MAX_TILT_RAD)
            chosen = pose(tilt) if ok else base
            left = leak(tilt) if ok else untilted
            ok = ok and not self.model.limit_violations(chosen) and abs(left) < _LEAK_TOLERANCE
        except (PlanError, ArithmeticError, np.linalg.LinAlgError):
            ok = False
        if not ok:  # keep the thesis's pose; the leak is reported in the explanation
            return base, 0.0, untilted
        return chosen, tilt, untilted

    def _tilt_text(self, axis: str, kind: str, joint: int, tilt: float, leak: float) -> str:
        other = "skew" if kind == "twist" else "twist"
        inboard = self.model.joint_names[joint - 1]
        if tilt == 0.0 and abs(leak) < _LEAK_TOLERANCE:
            return (f"; the lights are symmetric about the {axis} axis, so the equation does not "
                    f"see the {axis} {other}")
        if tilt == 0.0:
            return (f"; the {axis} {kind} equation reads {100 * leak:+.1f} % of the {axis} "
                    f"{other} here (the {inboard} could not be tilted to cancel it)")
        return (f"; the {inboard} turned {math.degrees(tilt):+.2f} deg more so that the "
                f"equation does not see the {axis} {other} (chapter 3: each equation "
                f"sensitive to its own unknown only; untilted it would read "
                f"{100 * leak:+.1f} % of it)")

    def horizontal(self, axis: str, joint: int, solve_skew: bool) -> None:
        rig, model = self.rig, self.model
        reference = self.options.body_reference
        line = rig.reference(reference)
        vertical = line.vertical_targets
        depends: list[str] = []
        configurations: list[tuple[str, np.ndarray, str]] = []
        start = _facing(model, rig, reference, np.zeros(model.dof))
        configurations.append(("twist", start, "near 0 deg with the outboard links stretched out"))
        if solve_skew:
            raised = np.zeros(model.dof)
            raised[joint - 1] = math.radians(90.0)  # the link before the axis vertical
            raised[joint] = math.radians(-90.0)  # the rotated link back to horizontal
            raised = _facing(model, rig, reference, raised)
            configurations.append(("skew", raised,
                                   f"near -90 deg with the {model.joint_names[joint - 1]} at "
                                   "+90 deg (Fig. 4-4)"))
        for kind, base, why in configurations:
            prefix = f"{axis}.{kind}"
            lower, upper = self.light_pair(base, reference)
            middle = vertical[len(vertical) // 2].id
            if solve_skew:
                base, tilt, leak = self.decoupled(axis, kind, joint, base, reference,
                                                  (middle, lower, upper))
                why += self._tilt_text(axis, kind, joint, tilt, leak)
            py_pose, low, high = self.centred(base, joint, (middle, lower, upper))
            py = self.picture(
                f"{prefix}.py", py_pose, (middle,), axis=axis, role="py", reference=reference,
                why_move=f"Set the {axis} {why}; other joints as before.",
                why_capture=f"Light {middle} at this known configuration gives the camera's pitch "
                            "and yaw (PY), absorbing the mount error and the misalignments found "
                            "so far.")
            first = self.picture(
                f"{prefix}.first", low, (lower,), axis=axis, role="first", reference=reference,
                why_move=f"Turn the {axis} until the lower light {lower} is centred.",
                why_capture=f"Record light {lower}.")
            second = self.picture(
                f"{prefix}.second", high, (upper,), axis=axis, role="second",
                reference=reference,
                why_move=f"Turn only the {axis} until the upper light {upper} is centred.",
                why_capture=f"Record light {upper}: both lights hang on one vertical, so they "
                            "share the base y coordinate (eq. 4-13 / 4-19).")
            self.steps.append(Step(
                f"{prefix}.pitch_yaw", "solve_pitch_yaw",
                "Solve the camera's pitch and yaw from the PY picture.",
                axis=axis, reference=reference, equation="PY", depends_on=(py,)))
            depends += [first, second, f"{prefix}.pitch_yaw"]
        equation = "4-19, 4-20, 4-21" if solve_skew else "4-13, 4-14"
        text = (f"Solve the {axis} twist and skew equations together by under-relaxed "
                "Gauss-Seidel" if solve_skew else
                f"Solve the {axis} twist equation (4-14)")
        if axis == "shoulder":
            text += ("; the shoulder skew is not observable with vertical references (it is the "
                     "same as an offset of the body joint) and is reported as such")
        self.steps.append(Step(f"{axis}.solve", "solve_axis", text + ".", axis=axis,
                               equation=equation, depends_on=tuple(depends)))
        self.steps.append(Step(f"{axis}.update", "update_model",
                               f"Put the {axis} misalignments into the model before the next axis.",
                               axis=axis, depends_on=(f"{axis}.solve",)))



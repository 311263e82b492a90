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

import itertools
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Final, Literal

import numpy as np
from scipy.optimize import brentq, root_scalar

from armcal.base.errors import InputError
from armcal.base.files import write_json_atomic
from armcal.base.transforms import FloatArray
from armcal.model.camera import CameraMount, world_to_camera
from armcal.model.kinematics import forward, forward_batch
from armcal.model.rig import Rig
from armcal.model.robot import RobotModel, axis_parameters

PLAN_FORMAT: Final = "armcal.plan/1"
StepKind = Literal["move", "capture", "fit_vertical", "solve_pitch_yaw", "solve_axis",
                   "update_model"]
AXES: Final = ("body", "shoulder", "elbow")
_SIDE_FRACTION: Final = 0.08  # lights this far from the image edge on the body pictures
# A horizontal axis's pictures also record the line's other lights this share of the image's
# width and height inside it: twice the runner's centring tolerance, so that a picture
# accepted off-centre still shows them.
_NEIGHBOUR_MARGIN_FRACTION: Final = 0.12
_NEAR_TIE: Final = 0.02  # choices of lights whose predicted variances are this close tie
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
    # Beyond the thesis: the horizontal axes' pictures may also record the other lights of
    # the line in view (`_PlanBuilder.choose_neighbours` decides which equations gain), with
    # the camera turned by `line_tilt_deg` about its axis (the last joint) so that the line
    # crosses the image rows (lights sharing a row share its noise and pixel phase).
    neighbours: bool = False
    line_tilt_deg: float = 5.0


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


HorizontalPictures = tuple[tuple[np.ndarray, str | tuple[str, ...]], ...]


@dataclass(frozen=True)
class HorizontalLinearisation:
    """A horizontal axis's equation linearised at nominal in the measured pixels: the mean
    position across the view of the lights of the first picture minus that of the second,
    each light reconstructed from its picture at its taped depth, after PY has turned the
    camera so that its lights' mean direction is where it was seen (ThesisSolver).

    `weights[j]` (lights, 2) is d equation (mm) / d pixel (x, y) of each light of picture j
    (PY, first, second): a light's pixel error, scaled by its depth over the focal length, is
    its error across the view; PY's pitch and yaw take up the PY lights' mean error and turn
    every light of the other two pictures."""

    pictures: tuple[tuple[np.ndarray, tuple[str, ...]], ...]
    weights: tuple[FloatArray, ...]

    @staticmethod
    def at(model: RobotModel, rig: Rig, pictures: HorizontalPictures,
           step: float = 1e-6) -> HorizontalLinearisation:
        intrinsics = rig.camera.intrinsics
        mount = rig.mount
        turned = [CameraMount(mount.offset_mm, mount.roll, mount.pitch + step, mount.yaw),
                  CameraMount(mount.offset_mm, mount.roll, mount.pitch, mount.yaw + step)]
        positions = {t.id: t.position_mm for t in rig.targets}
        named = tuple((joints, (lights,) if isinstance(lights, str) else tuple(lights))
                      for joints, lights in pictures)
        mount_rates, lateral = [], []
        view = (forward(model, named[0][0]) @ mount.transform())[:3, 2]
        across = np.array([-view[1], view[0], 0.0]) / math.hypot(view[0], view[1])
        for joints, ids in named:
            points = np.array([positions[i] for i in ids], dtype=float)
            pose = forward(model, joints) @ mount.transform()
            here = rig.camera.project(world_to_camera(pose, points))
            mount_rates.append(np.stack([
                (rig.camera.project(world_to_camera(forward(model, joints) @ m.transform(),
                                                    points)) - here) / step for m in turned],
                axis=-1))  # (lights, 2 px, 2 mount angles)
            depths = world_to_camera(pose, points)[:, 2]
            # d across (mm) / d pixel: the pixel's step in the camera at the light's depth.
            lateral.append((across @ pose[:3, :2])[None, :]
                           / np.array([intrinsics.fx, intrinsics.fy]) * depths[:, None])
        signs = (1.0, -1.0)
        to_mount = -sum(sign * np.mean(np.einsum("lp,lpm->lm", lateral[j], mount_rates[j]),
                                       axis=0)
                        for sign, j in zip(signs, (1, 2), strict=True))
        py_weights = np.linalg.solve(mount_rates[0].mean(axis=0).T, to_mount)
        weights = (np.tile(py_weights / len(named[0][1]), (len(named[0][1]), 1)),
                   *(sign * lateral[j] / len(named[j][1])
                     for sign, j in zip(signs, (1, 2), strict=True)))
        return HorizontalLinearisation(named, weights)

    def response(self, moves_px: tuple[FloatArray, ...]) -> float:
        """The equation's change (mm) when each picture's lights move by `moves_px[j]`."""
        return float(sum(np.sum(w * m) for w, m in zip(self.weights, moves_px, strict=True)))

    def sensitivity(self, model: RobotModel, rig: Rig, parameter: str,
                    step: float = 1e-6) -> float:
        """The equation's change (mm per unit of `parameter`) when the true arm differs from
        `model` (the one linearised at) in `parameter`."""
        truth = model.with_parameter_deltas({parameter: step})
        return self.response(_light_moves(model, truth, rig, self.pictures, step))

    def noise_mm(self, pixel_sigma_px: float) -> float:
        """The equation's standard deviation (mm) from independent pixel noise."""
        return pixel_sigma_px * math.sqrt(sum(float(np.sum(w ** 2)) for w in self.weights))


def _light_moves(model: RobotModel, truth: RobotModel, rig: Rig,
                 pictures: tuple[tuple[np.ndarray, tuple[str, ...]], ...], step: float,
                 shifts_mm: dict[str, np.ndarray] | None = None) -> tuple[FloatArray, ...]:
    """Pixel moves (per unit) of each picture's lights when the arm is `truth` instead of
    `model` and, with `shifts_mm`, lights hang that far (per unit) from where they were taped."""
    positions = {t.id: t.position_mm for t in rig.targets}
    moves = []
    for joints, ids in pictures:
        points = np.array([positions[i] for i in ids], dtype=float)
        here = rig.camera.project(world_to_camera(forward(model, joints) @ rig.mount.transform(),
                                                  points))
        really = points + step * np.array([(shifts_mm or {}).get(i, np.zeros(3)) for i in ids])
        seen = rig.camera.project(world_to_camera(forward(truth, joints) @ rig.mount.transform(),
                                                  really))
        moves.append((seen - here) / step)
    return tuple(moves)


def horizontal_sensitivity(model: RobotModel, rig: Rig, pictures: HorizontalPictures,
                           parameter: str, step: float = 1e-6) -> float:
    """First-order change (mm per unit of `parameter`, radians or mm) of a horizontal axis's
    equation (HorizontalLinearisation) when the true arm differs from `model` in `parameter`.
    `pictures` are (joints, lights) of the PY, first and second pictures; lights are one id or
    several. Linearised, as the thesis's equations are solved near nominal. Checked against
    the solver's own equation in tests/test_plan_decoupling.py."""
    return HorizontalLinearisation.at(model, rig, pictures, step).sensitivity(model, rig,
                                                                              parameter, step)


@dataclass(frozen=True)
class _EquationTerms:
    """One horizontal equation for one choice of lights: its sensitivity to each unknown
    (mm per rad), its variance from pixel noise (mm^2) and its response to each taped
    quantity's error (mm per sigma)."""

    sensitivities: FloatArray
    pixel_variance: float
    tape: FloatArray


def _tape_errors(rig: Rig, ids: Sequence[str]) -> list[dict[str, np.ndarray]]:
    """One shift per sigma for every taped quantity the lights `ids` depend on: each line's
    position in x and in y (all its lights move together) and each light's height."""
    shifts: list[dict[str, np.ndarray]] = []
    for reference in rig.references:
        members = [t for t in reference.targets if t.id in ids]
        for k in (0, 1) if members else ():
            direction = np.zeros(3)
            direction[k] = members[0].sigma_mm[k]
            shifts.append({t.id: direction for t in reference.targets})
        shifts += [{t.id: np.array([0.0, 0.0, t.sigma_mm[2]])} for t in members]
    return shifts


def _equation_terms(model: RobotModel, rig: Rig, pictures: HorizontalPictures,
                    unknowns: Sequence[str], pixel_sigma_px: float,
                    tape: list[dict[str, np.ndarray]], step: float = 1e-6) -> _EquationTerms:
    linear = HorizontalLinearisation.at(model, rig, pictures, step)
    sensitivities = np.array([linear.sensitivity(model, rig, name, step) for name in unknowns])
    responses = np.array([linear.response(_light_moves(model, model, rig, linear.pictures, step,
                                                       shift)) for shift in tape])
    return _EquationTerms(sensitivities, linear.noise_mm(pixel_sigma_px) ** 2, responses)


def _covariance_of(terms: Sequence[_EquationTerms]) -> FloatArray:
    """J^-1 N J^-T: J every equation's sensitivity to every unknown, N the equations'
    covariance (pixel noise is each picture's own; a taped error reaches every equation that
    uses its lights, so their errors correlate)."""
    rows = np.array([t.sensitivities for t in terms])
    responses = np.array([t.tape for t in terms])
    noise = np.diag([t.pixel_variance for t in terms]) + responses @ responses.T
    inverse = np.linalg.inv(rows)
    return np.asarray(inverse @ noise @ inverse.T)


def horizontal_covariance(model: RobotModel, rig: Rig, equations: Sequence[HorizontalPictures],
                          unknowns: Sequence[str], pixel_sigma_px: float) -> FloatArray:
    """Predicted covariance (rad^2) of the horizontal axes' misalignments `unknowns`, one per
    equation, solved together as ThesisSolver's sweeps do, from one picture's centroid sigma
    (px over its frames, the same for every light) and the rig's taped sigmas. Every
    equation's sensitivity to every unknown counts: a light off the image centre also sees
    the camera's roll, which the outboard axes' twists change. The body's errors are not in
    it (it is solved before)."""
    ids = sorted({i for pictures in equations for _, lights in pictures
                  for i in ((lights,) if isinstance(lights, str) else lights)})
    tape = _tape_errors(rig, ids)
    return _covariance_of([_equation_terms(model, rig, pictures, unknowns, pixel_sigma_px, tape)
                           for pictures in equations])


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


def _at_least_one(ids: tuple[str, ...]) -> int:
    """A picture with neighbours is kept when it shows at least one of its lights (each adds
    to a mean); one with its centred light alone needs that light (Step.min_targets 0)."""
    return 1 if len(ids) > 1 else 0


def _neighbours_text(ids: tuple[str, ...]) -> str:
    if len(ids) == 1:
        return ""
    return (f" and {', '.join(ids[1:])}, also in view (the solver takes the mean of the lights "
            "seen, which averages their pixel noise)")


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
    builder.horizontals([("shoulder", 1, False), ("elbow", 2, True)]
                        + ([("wrist", 3, False)] if options.include_wrist else []))
    return Plan(model.name, rig.camera.name, tuple(builder.steps),
                {"frames_per_picture": options.frames_per_picture,
                 "include_wrist": options.include_wrist, "neighbours": options.neighbours,
                 "body_reference": options.body_reference,
                 "skew_reference": options.skew_reference})


# The lights recorded by a horizontal equation's PY, first and second pictures.
_LightSets = tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]


@dataclass(frozen=True)
class _Equation:
    """A horizontal axis's equation before its pictures are made: the PY, first and second
    poses (each centring its primary light; decoupled for those lights alone) and the lights
    each could record besides (`_PlanBuilder.with_neighbours`)."""

    axis: str
    kind: str
    joint: int
    untilted: np.ndarray
    why: str
    primaries: tuple[str, str, str]
    poses: tuple[np.ndarray, np.ndarray, np.ndarray]
    neighbours: _LightSets
    tilt: float = 0.0  # the inboard link's decoupling tilt (rad) for the centred lights
    leak: float = 0.0  # the other unknown's share in the equation without it

    @property
    def alone(self) -> _LightSets:
        return (self.primaries[0],), (self.primaries[1],), (self.primaries[2],)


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

    def with_neighbours(self, poses: Sequence[np.ndarray], reference: str,
                        primaries: Sequence[str]) -> _LightSets:
        """The lights a horizontal equation's PY, first and second pictures record: each its
        centred light and the line's other lights in view well inside the image (nominal
        model). All hang on one vertical, so each one seen adds to the solver's mean and
        averages pixel noise. The first picture leaves out the second's centred light and
        any above it, the second the first's and any below it: they would pull the two
        pictures' mean lights together and shorten the lever."""
        k = self.rig.camera.intrinsics
        margin = (_NEIGHBOUR_MARGIN_FRACTION * k.width_px, _NEIGHBOUR_MARGIN_FRACTION * k.height_px)
        height = {t.id: t.position_mm[2] for t in self.rig.reference(reference).targets}
        _, lower, upper = primaries
        allowed = (lambda i: True, lambda i: height[i] < height[upper],
                   lambda i: height[i] > height[lower])
        py, first, second = (
            (primary, *(i for i in lights_in_view(self.model, self.rig, joints, reference,
                                                  margin) if i != primary and keep(i)))
            for joints, primary, keep in zip(poses, primaries, allowed, strict=True))
        return py, first, second

    def decoupled(self, axis: str, kind: str, joint: int, base: np.ndarray, reference: str,
                  lights: tuple[tuple[str, ...], ...]) -> tuple[np.ndarray, float, float]:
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
        is sensitive only to its own unknown. `lights` are the PY, first and second pictures'
        lights, each centred on its first. Returns (base, tilt rad, the other unknown's share in
        the equation without the tilt)."""
        twist_name, skew_name = axis_parameters(self.model)[axis]
        own, other = (twist_name, skew_name) if kind == "twist" else (skew_name, twist_name)
        inboard = joint - 1

        def pose(tilt: float) -> np.ndarray:
            trial = base.copy()
            trial[inboard] += tilt
            return _facing(self.model, self.rig, reference, trial)

        def leak(tilt: float) -> float:
            poses = self.centred(pose(tilt), joint, tuple(ids[0] for ids in lights))
            linear = HorizontalLinearisation.at(self.model, self.rig,
                                                tuple(zip(poses, lights, strict=True)))
            value = linear.sensitivity(self.model, self.rig, other) / linear.sensitivity(
                self.model, self.rig, own)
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

    def equations(self, axis: str, joint: int, solve_skew: bool,
                  tilted: bool) -> list[_Equation]:
        """An axis's twist equation (and skew equation with `solve_skew`) at the chapter-3
        poses; `tilted`: with the camera turned for neighbours (PlanOptions.line_tilt_deg)."""
        rig, model = self.rig, self.model
        reference = self.options.body_reference
        vertical = rig.reference(reference).vertical_targets
        # The camera turned about its axis so that the line crosses the image rows: lights on
        # one row share its noise (the thesis camera thresholds a row at one instant) and its
        # pixel phase, and would not average.
        start = np.zeros(model.dof)
        if tilted and model.dof > WRIST_PITCH + 1:  # turns the camera
            start[-1] = math.radians(self.options.line_tilt_deg)
            if model.limit_violations(start):
                start[-1] = 0.0
        configurations = [("twist", _facing(model, rig, reference, start),
                           "near 0 deg with the outboard links stretched out")]
        if solve_skew:
            raised = start.copy()
            raised[joint - 1] = math.radians(90.0)  # the link before the axis vertical
            raised[joint] = math.radians(-90.0)  # the rotated link back to horizontal
            configurations.append(("skew", _facing(model, rig, reference, raised),
                                   f"near -90 deg with the {model.joint_names[joint - 1]} at "
                                   "+90 deg (Fig. 4-4)"))
        equations = []
        for kind, untilted, why in configurations:
            lower, upper = self.light_pair(untilted, reference)
            primaries = (vertical[len(vertical) // 2].id, lower, upper)
            base, tilt, leak = untilted, 0.0, 0.0
            if solve_skew:
                base, tilt, leak = self.decoupled(axis, kind, joint, untilted, reference,
                                                  tuple((i,) for i in primaries))
            poses = self.centred(base, joint, primaries)
            equations.append(_Equation(axis, kind, joint, untilted, why, primaries,
                                       (poses[0], poses[1], poses[2]),
                                       self.with_neighbours(poses, reference, primaries),
                                       tilt, leak))
        return equations

    def choose_neighbours(self, equations: Sequence[_Equation]) -> tuple[bool, ...]:
        """For each equation, whether its pictures also record their neighbours. A neighbour
        averages pixel noise, but it also changes what the taped positions and the camera's
        roll do to the equation, and equations with like lights share taped errors that
        cancel in the outboard axes' relative misalignments; so neighbours help a camera whose
        pixel noise dominates (the thesis's) and can hurt one whose taped positions do (hd).
        The choice is made on `horizontal_covariance`'s model for all equations together: the
        one whose worst misalignment, relative to its variance with centred lights alone (the
        thesis's pictures), improves most, so that none is predicted worse than with the
        thesis's pictures (by more than a near tie)."""
        unknowns = [axis_parameters(self.model)[e.axis][0 if e.kind == "twist" else 1]
                    for e in equations]
        sigma = self.options.centroid_sigma_px / math.sqrt(self.options.frames_per_picture)
        tape = _tape_errors(self.rig, sorted({i for e in equations for ids in e.neighbours
                                               for i in ids}))
        terms = [[_equation_terms(self.model, self.rig, tuple(zip(e.poses, lights, strict=True)),
                                  unknowns, sigma, tape) for lights in (e.alone, e.neighbours)]
                 for e in equations]
        alone = np.diag(_covariance_of([t[0] for t in terms]))

        def worst(choice: tuple[bool, ...]) -> float:
            variances = np.diag(_covariance_of([t[int(c)] for t, c in
                                                zip(terms, choice, strict=True)]))
            return float(np.max(variances / alone))

        # Skew equations keep their centred lights: at the skew pose (the camera high above
        # the lower lights) neighbours did not help the thesis camera in simulated
        # calibrations and hurt the hd camera's elbow skew, which the model does not predict.
        choices = list(itertools.product(*((False, True) if e.kind == "twist" else (False,)
                                           for e in equations)))
        scores = [worst(choice) for choice in choices]
        # Near-ties go to more lights: the model leaves out centroid errors that averaging
        # frames does not remove (a binary camera's pixel phase), which more lights average.
        best = min(scores)
        return max((c for c, v in zip(choices, scores, strict=True)
                    if v <= best * (1 + _NEAR_TIE)), key=sum)

    def horizontals(self, axes: Sequence[tuple[str, int, bool]]) -> None:
        """The horizontal axes' pictures; which equations record neighbours is chosen for
        all of them together (`choose_neighbours`)."""
        def all_equations(tilted: bool) -> list[_Equation]:
            return [e for axis, joint, skew in axes
                    for e in self.equations(axis, joint, skew, tilted)]

        equations = all_equations(self.options.neighbours)
        chosen = (self.choose_neighbours(equations) if self.options.neighbours
                  else tuple(False for _ in equations))
        if not any(chosen) and self.options.neighbours:
            # No equation gains from its neighbours (the hd camera): the thesis's pictures,
            # the camera not turned.
            equations = all_equations(False)
        for axis, _, solve_skew in axes:
            self.horizontal([(e, c) for e, c in zip(equations, chosen, strict=True)
                             if e.axis == axis], axis, solve_skew)

    def horizontal(self, equations: Sequence[tuple[_Equation, bool]], axis: str,
                   solve_skew: bool) -> None:
        reference = self.options.body_reference
        depends: list[str] = []
        for planned, with_neighbours in equations:
            kind, why, joint = planned.kind, planned.why, planned.joint
            middle, lower, upper = planned.primaries
            prefix = f"{axis}.{kind}"
            poses = planned.poses
            lights = planned.neighbours if with_neighbours else planned.alone
            tilt, leak = planned.tilt, planned.leak
            if solve_skew and with_neighbours:
                # Decoupled again for the lights recorded; the tilt moves them a little, so
                # they are chosen again at the new poses (and decoupled again if that changed
                # them).
                for _ in range(2):
                    base, tilt, leak = self.decoupled(axis, kind, joint, planned.untilted,
                                                      reference, lights)
                    centred = self.centred(base, joint, planned.primaries)
                    poses = (centred[0], centred[1], centred[2])
                    chosen = self.with_neighbours(poses, reference, planned.primaries)
                    if chosen == lights:
                        break
                    lights = chosen
            if solve_skew:
                why += self._tilt_text(axis, kind, joint, tilt, leak)
            py_pose, low, high = poses
            py_ids, first_ids, second_ids = lights
            py = self.picture(
                f"{prefix}.py", py_pose, py_ids, axis=axis, role="py", reference=reference,
                why_move=f"Set the {axis} {why}; other joints as before.",
                why_capture=f"Light {middle}{_neighbours_text(py_ids)} at this known "
                            "configuration gives the camera's pitch and yaw (PY), absorbing the "
                            "mount error and the misalignments found so far.",
                min_targets=_at_least_one(py_ids))
            first = self.picture(
                f"{prefix}.first", low, first_ids, axis=axis, role="first", reference=reference,
                why_move=f"Turn the {axis} until the lower light {lower} is centred.",
                why_capture=f"Record light {lower}{_neighbours_text(first_ids)}.",
                min_targets=_at_least_one(first_ids))
            second = self.picture(
                f"{prefix}.second", high, second_ids, axis=axis, role="second",
                reference=reference,
                why_move=f"Turn only the {axis} until the upper light {upper} is centred.",
                why_capture=(f"Record light {upper}: both lights hang on one vertical, so "
                             "they share the base y coordinate (eq. 4-13 / 4-19)."
                             if len(second_ids) == 1 else
                             f"Record light {upper}{_neighbours_text(second_ids)}: all lights "
                             "hang on one vertical, so they share the base y coordinate (eq. "
                             "4-13 / 4-19; the thesis used one light per picture)."),
                min_targets=_at_least_one(second_ids))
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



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
from dataclasses import dataclass
from typing import Final

import numpy as np
from scipy.optimize import root_scalar

from armcal.model.kinematics import forward, forward_frames
from armcal.model.rig import Rig
from armcal.model.robot import RobotModel, thesis_roles
from armcal.procedure.equation_covariance import (
    HorizontalLinearisation,
    equation_terms,
    equations_covariance,
    tape_errors,
)
from armcal.procedure.plan import Plan, PlanError, PlanOptions, Step
from armcal.procedure.view_geometry import (
    WRIST_PITCH,
    check_in_view,
    facing,
    image_axes,
    lights_in_view,
    solve_joint,
    thesis_rest_pose,
    thesis_structure_problem,
    view_pitch_joint,
)

_SIDE_FRACTION: Final = 0.08  # lights this far from the image edge on the body pictures


# A horizontal axis's pictures also record the line's other lights this share of the image's
# width and height inside it: twice the runner's centring tolerance, so that a picture
# accepted off-centre still shows them.
_NEIGHBOUR_MARGIN_FRACTION: Final = 0.12


_NEAR_TIE: Final = 0.02  # choices of lights whose predicted variances are this close tie


_MAX_TILT_RAD: Final = math.radians(15.0)  # largest inboard tilt that decouples an equation


_LEAK_TOLERANCE: Final = 1e-5  # share of the other unknown an equation may keep


_UPRIGHT_LINK_COS: Final = math.cos(math.radians(30.0))  # a link this near vertical is upright


def _at_least_one(ids: tuple[str, ...]) -> int:
    """A picture with neighbours is kept when it shows at least one of its lights (each adds
    to a mean); one with its centred light alone needs that light (Step.min_targets 0)."""
    return 1 if len(ids) > 1 else 0


def _neighbours_text(ids: tuple[str, ...]) -> str:
    if len(ids) == 1:
        return ""
    return (f" and {', '.join(ids[1:])}, also in view (the solver takes the mean of the lights "
            "seen, which averages their pixel noise)")


def make_plan(model: RobotModel, rig: Rig, options: PlanOptions) -> Plan:
    """The thesis's sequence (body, shoulder, elbow; optionally the wrist) for this arm and rig."""
    problem = thesis_structure_problem(model)
    if problem:
        raise PlanError(f"the thesis's procedure cannot calibrate robot '{model.name}': {problem}")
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
        self.rest = thesis_rest_pose(model, rig)  # the RM-101's zero
        self.pitch = view_pitch_joint(model, self.rest)

    def picture(self, step_id: str, joints: np.ndarray, ids: tuple[str, ...], *, axis: str,
                misalignment: str, role: str, reference: str, why_move: str,
                why_capture: str, min_targets: int = 0) -> str:
        check_in_view(self.model, self.rig, joints, ids, step_id)
        limits = self.model.limit_violations(joints)
        if limits:
            raise PlanError(f"{step_id}: the pose needs {'; '.join(limits)}")
        move_id = f"{step_id}.move"
        self.steps.append(Step(move_id, "move", why_move, axis=axis,
                               joints_deg=tuple(float(v) for v in np.degrees(joints))))
        self.steps.append(Step(step_id, "capture", why_capture, axis=axis, targets=ids,
                               reference=reference, frames=self.options.frames_per_picture,
                               depends_on=(move_id,), role=role, min_targets=min_targets,
                               misalignment=misalignment))
        return step_id

    def body(self) -> None:
        rig, model = self.rig, self.model
        solved: list[str] = []
        for kind, reference in (("twist", self.options.body_reference),
                                ("skew", self.options.skew_reference)):
            line = rig.reference(reference)
            ids = tuple(t.id for t in line.vertical_targets)
            centre = facing(model, rig, reference, self.rest, aim_wrist=True, pitch=self.pitch)
            middle = line.vertical_targets[len(line.vertical_targets) // 2].id
            across, _ = image_axes(model, rig, centre)
            size = (rig.camera.intrinsics.width_px, rig.camera.intrinsics.height_px)[across]
            left = solve_joint(model, rig, centre, 0, middle, across, _SIDE_FRACTION * size,
                                centre[0], math.radians(20))
            right = solve_joint(model, rig, centre, 0, middle, across,
                                 (1 - _SIDE_FRACTION) * size, centre[0], math.radians(20))
            # Each light seen in both side pictures is an equation; a tall line on a short
            # arm's rig shows only some of them at the view's sides.
            margin = 0.5 * _SIDE_FRACTION * size
            sides = set(lights_in_view(model, rig, left, reference, margin)) & set(
                lights_in_view(model, rig, right, reference, margin))
            side_ids = tuple(i for i in ids if i in sides) or ids
            upright = set(lights_in_view(model, rig, centre, reference, margin))
            vertical_ids = tuple(i for i in ids if i in upright) or ids
            if len(upright) < 2:
                raise PlanError(
                    f"the body's upright picture of line {reference} shows "
                    f"{len(upright)} of its lights at joints "
                    f"{', '.join(f'{v:.1f}' for v in np.degrees(centre))} deg; the line's "
                    "fit (the vertical in the camera) needs two: move the line farther from "
                    "the arm or space its lights closer (armcal rig suggest), or calibrate "
                    "with --method lsq")
            prefix = f"body.{kind}"
            vertical = self.picture(
                f"{prefix}.vertical", centre, vertical_ids, axis="body", misalignment=kind,
                role="vertical", reference=reference,
                why_move=f"Face reference {reference} with shoulder and elbow stretched out "
                         "(chapter 3: links outboard of the rotated joint stretched out).",
                why_capture=f"{'All lights' if vertical_ids == ids else 'The lights in view'} of "
                            f"line {reference}: the least-squares line through "
                            "them is the true vertical in the camera (it absorbs the camera's "
                            "roll), and one light fixes the camera's pitch and yaw.",
                min_targets=min(3, len(vertical_ids)))
            first = self.picture(
                f"{prefix}.first", left, side_ids, axis="body", misalignment=kind, role="first",
                reference=reference,
                why_move=f"Turn the body so line {reference} appears on one side of the view "
                         f"(Fig. 3-8); body {kind}s show as a vertical shift of the light.",
                why_capture=f"Record the lights of line {reference} on one side of the view (the "
                            f"thesis recorded one, {middle}; each light seen twice adds an "
                            "equation).", min_targets=min(2, len(side_ids)))
            second = self.picture(
                f"{prefix}.second", right, side_ids, axis="body", misalignment=kind, role="second",
                reference=reference,
                why_move=f"Turn the body the other way so line {reference} appears on the other "
                         "side of the view.",
                why_capture="Record the same lights; each one's z in the base frame must equal "
                            "that of the first picture (eq. 4-5).",
                min_targets=min(2, len(side_ids)))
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

    def raised(self, start: np.ndarray, joint: int) -> tuple[np.ndarray, int]:
        """`start` with the link before `joint`'s axis turned 90 deg up to vertical and the
        rotated link turned back to horizontal (the camera keeps its view): the skew pose
        (Fig. 4-4), and the sign of the inboard turn (+1 on the RM-101)."""
        frames = forward_frames(self.model, start)
        link = frames[joint].matrix[:3, 3] - frames[joint - 1].matrix[:3, 3]
        inboard, rotated = self.model.joint_names[joint - 1], self.model.joint_names[joint]
        if abs(link[2]) > _UPRIGHT_LINK_COS * float(np.linalg.norm(link)):
            raise PlanError(
                f"the link before the {rotated} is upright already at the twist pose: the "
                f"{inboard}'s limits leave no pose with it stretched out and the camera looking "
                f"out along the arm, so the {rotated} axis's twist and skew pictures would be "
                "taken alike; --method lsq calibrates it from designed pictures")
        best: tuple[float, np.ndarray, int] | None = None
        for sign in (1, -1):
            trial = start.copy()
            trial[joint - 1] += sign * math.radians(90.0)
            trial[joint] -= sign * math.radians(90.0)
            height = float(forward_frames(self.model, trial)[joint].matrix[2, 3])
            if not self.model.limit_violations(trial) and (best is None or height > best[0]):
                best = (height, trial, sign)
        if best is None:
            raise PlanError(f"the {inboard} cannot turn 90 deg within its limits to raise the "
                            f"link before the {rotated} (the skew pictures, Fig. 4-4); --method "
                            "lsq calibrates it from designed pictures")
        return best[1], best[2]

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
        return [solve_joint(self.model, self.rig, base, joint, target_id, up, (size - 1) / 2,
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
        twist_name, skew_name = thesis_roles(self.model)[axis]
        own, other = (twist_name, skew_name) if kind == "twist" else (skew_name, twist_name)
        inboard = joint - 1

        def pose(tilt: float) -> np.ndarray:
            trial = base.copy()
            trial[inboard] += tilt
            return facing(self.model, self.rig, reference, trial)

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
        start = self.rest.copy()
        if tilted and model.dof > WRIST_PITCH + 1:  # turns the camera
            start[-1] += math.radians(self.options.line_tilt_deg)
            if model.limit_violations(start):
                start[-1] = self.rest[-1]
        configurations = [("twist", facing(model, rig, reference, start),
                           "near 0 deg with the outboard links stretched out")]
        if solve_skew:
            raised, sign = self.raised(start, joint)
            configurations.append(("skew", facing(model, rig, reference, raised),
                                   f"near {-sign * 90:+.0f} deg with the "
                                   f"{model.joint_names[joint - 1]} at {sign * 90:+.0f} deg "
                                   "(Fig. 4-4)"))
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
        unknowns = [thesis_roles(self.model)[e.axis][0 if e.kind == "twist" else 1]
                    for e in equations]
        sigma = self.options.centroid_sigma_px / math.sqrt(self.options.frames_per_picture)
        tape = tape_errors(self.rig, sorted({i for e in equations for ids in e.neighbours
                                               for i in ids}))
        terms = [[equation_terms(self.model, self.rig, tuple(zip(e.poses, lights, strict=True)),
                                  unknowns, sigma, tape) for lights in (e.alone, e.neighbours)]
                 for e in equations]
        alone = np.diag(equations_covariance([t[0] for t in terms]))

        def worst(choice: tuple[bool, ...]) -> float:
            variances = np.diag(equations_covariance([t[int(c)] for t, c in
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
                f"{prefix}.py", py_pose, py_ids, axis=axis, misalignment=kind, role="py",
                reference=reference,
                why_move=f"Set the {axis} {why}; other joints as before.",
                why_capture=f"Light {middle}{_neighbours_text(py_ids)} at this known "
                            "configuration gives the camera's pitch and yaw (PY), absorbing the "
                            "mount error and the misalignments found so far.",
                min_targets=_at_least_one(py_ids))
            first = self.picture(
                f"{prefix}.first", low, first_ids, axis=axis, misalignment=kind, role="first",
                reference=reference,
                why_move=f"Turn the {axis} until the lower light {lower} is centred.",
                why_capture=f"Record light {lower}{_neighbours_text(first_ids)}.",
                min_targets=_at_least_one(first_ids))
            second = self.picture(
                f"{prefix}.second", high, second_ids, axis=axis, misalignment=kind, role="second",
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


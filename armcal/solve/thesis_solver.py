"""The thesis's solver (chapters 4 and 5): one equation per misalignment from two pictures,
solved from the base out by under-relaxed Gauss-Seidel.

The equations are built from the full chain P = B D_1 ... D_n E PY CAM (4-2) rather than from
the OCR's printed coefficients:

- a light seen at pixel (x, y) is at camera coordinates c = ray * c_z / ray_z with c_z the
  taped distance (the thesis scales pixels by c_z, Fig. 5-3), and at P c in the base frame;
- body (4-5): one light seen on either side of the view after turning only the body has the
  same base z in both pictures;
- horizontal axes (4-13, 4-19): a lower and an upper light of one plumb line, centred after
  turning only that joint, have the same base y (horizontal, across the view);
- pitch-yaw (PY): before each axis, one light at a known configuration fixes the camera's
  pitch and yaw given the misalignments found so far; the least-squares vertical through the
  lights fixes its roll (body steps). PY is re-solved whenever the unknown misalignment
  changes, so the pair of equations stays consistent.

The shoulder skew is not observable with vertical references (it equals an offset of the body
joint): it stays nominal and is reported as null with that reason.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import partial
from typing import Final

import numpy as np
from scipy.optimize import root_scalar

from armcal.base.transforms import FloatArray
from armcal.imaging.observation import Observation
from armcal.model.camera import CameraMount, world_to_camera
from armcal.model.rig import Rig
from armcal.model.robot import (
    AXIS_NAMES,
    Link,
    RobotModel,
    Tool,
    axis_names,
    is_angular,
    is_thesis_arm,
    role_axis_name,
    thesis_roles,
)
from armcal.procedure.plan import Plan
from armcal.solve.result import (
    CalibrationResult,
    ParameterEstimate,
    degrees_or_none,
    robot_fingerprint,
)

METHOD: Final = "thesis"
RELAXATION: Final = 0.9  # under-relaxation of the Gauss-Seidel updates
MAX_ITERATIONS: Final = 50
TOLERANCE_RAD: Final = 1e-9
MAX_SWEEPS: Final = 10
_MAX_EXTRAPOLATED_RATIO: Final = 0.95  # sweeps converging more slowly are not extrapolated
_MIN_ALTERNATION: Final = 0.2  # sweeps alternating less than this are left alone
SWEEP_TOLERANCE_RAD: Final = 2e-6  # 1e-4 deg: a hundredth of the best accuracy claimed (hd)
FIRST_SWEEP_TOLERANCE_RAD: Final = 1e-6
ROLL_TOLERANCE_RAD: Final = 1e-9  # the line fit's roll: a hundredth of the slopes' 1e-7 step
ROLL_CONTRACTION: Final = 1e-2  # what a roll step leaves undone, until the steps show it
_ROLL_GAIN_STEP_RAD: Final = 1e-6
SHOULDER_SKEW_REASON: Final = (
    "not observable with vertical references: a shoulder skew is indistinguishable from an "
    "offset of the body joint variable")


@dataclass(frozen=True)
class AxisSolution:
    axis: str
    twist_rad: float | None
    skew_rad: float | None
    iterations: int
    converged: bool
    reason: str = ""
    history: tuple[tuple[float, float], ...] = ()  # (twist, skew) per iteration, radians
    residuals_mm: tuple[float, ...] = ()


@dataclass(frozen=True)
class ThesisResult:
    ok: bool
    reason: str
    model: RobotModel  # nominal with the identified misalignments
    axes: dict[str, AxisSolution]
    mount_roll_rad: float
    solve_time_s: float
    images: int
    residual_rms_px: float
    unobservable: dict[str, str] = field(default_factory=dict)
    sweeps: int = 1
    # The body joint's offset found from the elbow's two PY pictures (solve_with_body_offset),
    # radians; None when the plan cannot tell it (it is then nominal).
    body_offset_rad: float | None = None


def _parameter_names(model: RobotModel, axis: str) -> tuple[str, str]:
    """The parameters holding a joint axis's (twist, skew)."""
    return thesis_roles(model)[axis]


@dataclass(frozen=True)
class _Chain:
    """A picture's links D_1..D_n and tool at its joints, as products: `before[k]` is
    D_1..D_k (before[0] the identity), `after[k]` is D_(k+1)..D_n times the tool (after[n] the
    tool), for the link and tool objects they were computed from."""

    links: tuple[Link, ...]
    tool: Tool
    before: list[FloatArray]
    after: list[FloatArray]


@dataclass(frozen=True)
class _Lights:
    """Some lights of one picture: their measured rays over their z (N, 3), the unit mean of
    the rays (3,) and their taped positions (N, 3, mm)."""

    scaled_rays: FloatArray
    mean_ray: FloatArray
    taped: FloatArray


class _Geometry:
    """Pictures to base-frame points for a trial model and mount."""

    def __init__(self, rig: Rig, observations: Mapping[str, Observation]) -> None:
        self.rig = rig
        self.camera = rig.camera
        self.observations = observations
        self.taped = {t.id: t.position for t in rig.targets}
        self._rays: dict[tuple[str, str], FloatArray] = {}
        self._lights: dict[tuple[str, tuple[str, ...]], _Lights] = {}
        self._seen: dict[tuple[str, tuple[str, ...]], tuple[str, ...]] = {}
        self._roll_guess: dict[str, float] = {}
        self._roll_slope: dict[str, float] = {}
        self._roll_contraction: dict[str, float] = {}
        self._cached_model: RobotModel | None = None
        self._cached_tools: dict[str, FloatArray] = {}
        # Per picture, the base-to-tool chain of the last model computed in full (`_Chain`):
        # trial models share the objects of the parts they do not change.
        self._chains: dict[str, _Chain] = {}

    def tool(self, model: RobotModel, step_id: str) -> FloatArray:
        """Tool pose of a picture for a trial model (remembered while the model is the same:
        the roll and PY solutions evaluate one model many times), forward kinematics with
        the parts of the arm the trial did not change reused."""
        if model is not self._cached_model:
            self._cached_model, self._cached_tools = model, {}
        if step_id not in self._cached_tools:
            self._cached_tools[step_id] = model.base.transform() @ self._chain(model, step_id)
        return self._cached_tools[step_id]

    def _chain(self, model: RobotModel, step_id: str) -> FloatArray:
        """Base frame to tool of a picture. A trial that changes no link (a body trial) reuses
        the last chain, one that changes one link its products before and after that link."""
        joints = self.observations[step_id].joints
        known = self._chains.get(step_id)
        if known is not None and known.tool is model.tool:
            changed = [i for i, (a, b) in enumerate(zip(known.links, model.links, strict=True))
                       if a is not b]
            if not changed:
                return known.before[-1] @ known.after[-1]
            if len(changed) == 1:
                k = changed[0]
                return (known.before[k] @ model.links[k].transform(float(joints[k]))
                        @ known.after[k + 1])
        matrices = [link.transform(float(q)) for link, q in zip(model.links, joints,
                                                                 strict=True)]
        before = [np.eye(4)]
        for matrix in matrices:
            before.append(before[-1] @ matrix)
        after = [model.tool.transform()]
        for matrix in reversed(matrices):
            after.append(matrix @ after[-1])
        after.reverse()
        chain = _Chain(model.links, model.tool, before, after)
        self._chains[step_id] = chain
        return before[-1] @ after[-1]

    def pose(self, model: RobotModel, mount: CameraMount, step_id: str) -> FloatArray:
        return self.tool(model, step_id) @ mount.transform()

    def measured(self, step_id: str, target_id: str) -> FloatArray:
        observation = self.observations[step_id]
        if target_id not in observation.targets:
            raise KeyError(f"picture {step_id} did not see light {target_id}")
        return observation.targets[target_id].pixel

    def ray(self, step_id: str, target_id: str) -> FloatArray:
        """Unit ray of the measured pixel in the camera frame (undistorted), cached."""
        key = (step_id, target_id)
        if key not in self._rays:
            self._rays[key] = self.camera.rays(self.measured(step_id, target_id))[0]
        return self._rays[key]

    def reconstruct(self, model: RobotModel, mount: CameraMount, step_id: str,
                    target_ids: Sequence[str]) -> FloatArray:
        """The lights' base-frame positions (N, 3) from their pixels and their taped
        distances c_z."""
        pose = self.pose(model, mount, step_id)
        lights = self.lights(step_id, target_ids)
        depths = (lights.taped - pose[:3, 3]) @ pose[:3, 2]  # c_z
        return np.asarray((lights.scaled_rays * depths[:, None]) @ pose[:3, :3].T + pose[:3, 3])

    def lights(self, step_id: str, target_ids: Sequence[str]) -> _Lights:
        """A picture's measured rays and taped positions of `target_ids` (remembered)."""
        key = (step_id, tuple(target_ids))
        if key not in self._lights:
            rays = np.array([self.ray(step_id, i) for i in key[1]])
            mean = rays.mean(axis=0)
            self._lights[key] = _Lights(rays / rays[:, 2:], mean / np.linalg.norm(mean),
                                        np.array([self.taped[i] for i in key[1]]))
        return self._lights[key]

    def predicted(self, model: RobotModel, mount: CameraMount, step_id: str,
                  target_ids: Sequence[str]) -> FloatArray:
        pose = self.pose(model, mount, step_id)
        points = np.array([self.taped[i] for i in target_ids])
        return self.camera.project(world_to_camera(pose, points))

    def solve_pitch_yaw(self, model: RobotModel, mount: CameraMount, step_id: str,
                        target_ids: str | tuple[str, ...]) -> CameraMount:
        """PY in closed form: the pitch and yaw that turn the measured ray onto the light.

        The camera is F0 Rot(x, pitch) Rot(y, yaw) with F0 = tool Trans(offset) Rot(z, roll);
        with u the light's direction in F0 and r the measured ray, Rot(x, -pitch) u =
        Rot(y, yaw) r. Its y row, cos(pitch) u_y + sin(pitch) u_z = r_y, gives the pitch (the
        root nearest the current one); the x-z rows then give the yaw. With several lights
        (the thesis used one) u and r are their mean directions: a rotation maps the mean of
        the u onto the mean of the r, so the closed form holds and their pixel noise averages.
        """
        ids = (target_ids,) if isinstance(target_ids, str) else tuple(target_ids)
        lights = self.lights(step_id, ids)
        r = lights.mean_ray
        before = self.tool(model, step_id) @ CameraMount(mount.offset_mm, mount.roll).transform()
        directions = (lights.taped - before[:3, 3]) @ before[:3, :3]
        directions /= np.sqrt(np.einsum("ij,ij->i", directions, directions))[:, None]
        u = directions.mean(axis=0) if len(ids) > 1 else directions[0]
        u /= math.sqrt(u @ u)
        amplitude = math.hypot(u[1], u[2])
        phase = math.atan2(u[2], u[1])
        cosine = r[1] / amplitude
        if abs(cosine) > 1.0:
            raise ArithmeticError(
                f"picture {step_id}: no pitch puts light {', '.join(ids)} where it was seen "
                f"(arccos of {cosine:.4f}); the nominal model or the taped position is far off")
        spread = math.acos(cosine)
        candidates = (phase + spread, phase - spread)
        pitch = min(candidates, key=lambda a: abs(math.remainder(a - mount.pitch, math.tau)))
        c, s = math.cos(pitch), math.sin(pitch)
        v = np.array([u[0], c * u[1] + s * u[2], -s * u[1] + c * u[2]])
        yaw = math.atan2(v[0], v[2]) - math.atan2(r[0], r[2])
        return CameraMount(mount.offset_mm, mount.roll, math.remainder(pitch, math.tau),
                           math.remainder(yaw, math.tau))

    def seen(self, step_id: str, target_ids: Sequence[str]) -> tuple[str, ...]:
        """The lights of `target_ids` the picture shows (remembered: pictures do not change)."""
        key = (step_id, tuple(target_ids))
        if key not in self._seen:
            self._seen[key] = tuple(i for i in target_ids
                                    if i in self.observations[step_id].targets)
        return self._seen[key]

    def solve_roll_pitch_yaw(self, model: RobotModel, mount: CameraMount, step_id: str,
                             line_ids: list[str], py_id: str,
                             more_pictures: tuple[tuple[str, list[str]], ...] = ()
                             ) -> CameraMount:
        """Vertical-line fit (roll) and PY together: the roll that makes the predicted line as
        steep in the image as the fitted one, with the PY light of `step_id` always put where
        it was seen. Other pictures that show at least three lights of the line add their line
        angle (the mean angle error is zeroed)."""
        pictures = [(step_id, self.seen(step_id, line_ids))]
        pictures += [(other, self.seen(other, ids)) for other, ids in more_pictures]
        pictures = [(picture, ids) for picture, ids in pictures
                    if len(ids) >= (2 if picture == step_id else 3)]
        if not pictures or pictures[0][0] != step_id:
            raise ValueError(f"{step_id} shows {len(self.seen(step_id, line_ids))} light(s) of "
                             "its line; the line's fit (the camera's roll) needs two")
        seen_angles = [_line_angle(np.array([self.measured(picture, i) for i in ids]))
                       for picture, ids in pictures]
        taped = [np.array([self.taped[i] for i in ids]) for _, ids in pictures]
        splits = np.cumsum([len(ids) for _, ids in pictures])[:-1]

        def angle_error(roll: float) -> float:
            trial = self.solve_pitch_yaw(model, CameraMount(mount.offset_mm, roll), step_id,
                                         py_id).transform()
            # Every picture's lights projected at once (predicted, batched).
            in_camera = []
            for (picture, _), points in zip(pictures, taped, strict=True):
                pose = self.tool(model, picture) @ trial
                in_camera.append((points - pose[:3, 3]) @ pose[:3, :3])
            pixels = np.split(self.camera.project(np.vstack(in_camera)), splits)
            # Line directions are defined modulo 180 deg (a portrait camera sees the vertical
            # near +-90 deg from the image's y axis).
            errors = [math.remainder(_line_angle(predicted) - seen, math.pi)
                      for predicted, seen in zip(pixels, seen_angles, strict=True)]
            return float(sum(errors) / len(errors))

        # The line's angle follows the roll almost one to one: chord steps with a slope taken
        # once per picture, from the previous roll. Each step leaves about `contraction` of
        # itself undone (measured: under 2e-3), so the roll is done when that remainder is
        # below the tolerance, without one more evaluation to see it.
        roll = self._roll_guess.get(step_id, mount.roll)
        contraction = self._roll_contraction.get(step_id, ROLL_CONTRACTION)
        error: float | None = None
        if step_id not in self._roll_slope:
            self._roll_slope[step_id], error = _slope(angle_error, roll)
        last_step = 0.0
        for _ in range(20):
            step = (angle_error(roll) if error is None else error) / self._roll_slope[step_id]
            error = None
            roll -= step
            if last_step:
                contraction = max(contraction, 2.0 * abs(step / last_step))
            last_step = step
            if abs(step) * contraction < ROLL_TOLERANCE_RAD:
                break
        self._roll_contraction[step_id] = contraction
        self._roll_guess[step_id] = roll
        return self.solve_pitch_yaw(model, replace(mount, roll=roll), step_id, py_id)


def _line_angle(points: FloatArray) -> float:
    """Direction of the least-squares line through image points, as the angle from the image's
    y axis (radians): total least squares via the principal axis."""
    # Plain floats: a line has a handful of lights, where numpy's call overhead dominates.
    xs, ys = points[:, 0].tolist(), points[:, 1].tolist()
    mean_x, mean_y = sum(xs) / len(xs), sum(ys) / len(ys)
    sxx = sum((x - mean_x) ** 2 for x in xs)
    syy = sum((y - mean_y) ** 2 for y in ys)
    sxy = sum((x - mean_x) * (y - mean_y) for x, y in zip(xs, ys, strict=True))
    # Principal axis of the 2 x 2 scatter matrix, measured from the y axis.
    return 0.5 * math.atan2(2.0 * sxy, syy - sxx)


def _root(function: Callable[[float], float], guess: float) -> float:
    result = root_scalar(function, x0=guess, x1=guess + 1e-4, method="secant", xtol=1e-13,
                         maxiter=100)
    if not result.converged or not math.isfinite(result.root):
        raise ArithmeticError(f"equation did not converge ({result.flag})")
    return float(result.root)


def _slope(function: Callable[[float], float], value: float,
           step_rad: float = 1e-7) -> tuple[float, float]:
    """(f'(value), f(value)): a forward difference, f(value) evaluated last (the equations
    remember the camera roll of their last evaluation) and returned for the first step. The
    equations are nearly linear in their unknown, so one slope serves every sweep (a chord
    method); it sets how fast the steps converge, not where to."""
    ahead = function(value + step_rad)
    here = function(value)
    slope = (ahead - here) / step_rad
    if slope == 0.0 or not math.isfinite(slope):
        raise ArithmeticError("the equation does not depend on its unknown in this pose set")
    return slope, here


def _relaxed_step(function: Callable[[float], float], value: float, slope: float,
                  here: float | None = None) -> tuple[float, float]:
    """(value - RELAXATION f(value) / slope, f(value)); `here`: f(value) already known."""
    if here is None:
        here = function(value)
    if not math.isfinite(here):
        raise ArithmeticError("the equation gave a non-finite residual")
    return value - RELAXATION * here / slope, here


@dataclass
class _RollCoupling:
    """The camera's roll as the body's line fit gives it, linear in the horizontal axes'
    misalignments: `roll_rad + gain @ (x - x_rad)` for the values x of `names`.

    Why: the horizontal axes take the camera's roll from the body's line fit, and that fit
    depends on them (an outboard twist turns the camera in the body's pictures too). A light
    on the image centre hardly sees the roll, but lights across the view (neighbours) do, and
    then sweeping body and horizontals in turn converges slowly, alternating. With the roll
    following the trial misalignments inside the horizontal equations, each sweep lands
    close to where the sweeps are going; at convergence x is the body's own, so the solution
    is the same. The gain is taken by finite differences once, then corrected by each sweep's
    body solve (Broyden's rank-one update)."""

    names: tuple[str, ...]
    x_rad: FloatArray
    roll_rad: float
    gain: FloatArray

    def values(self, model: RobotModel) -> FloatArray:
        return np.array([model.parameter(name) for name in self.names])

    def roll_at(self, model: RobotModel) -> float:
        return self.roll_rad + float(self.gain @ (self.values(model) - self.x_rad))

    def update(self, model: RobotModel, roll_rad: float) -> None:
        """The body's new solution: the gain made to explain the roll's change, re-centred."""
        x = self.values(model)
        moved = x - self.x_rad
        if moved @ moved > 0.0:
            self.gain = self.gain + (roll_rad - self.roll_at(model)) / (moved @ moved) * moved
        self.x_rad, self.roll_rad = x, roll_rad


class ThesisSolver:
    """Sequential, base-out solution of the thesis's equations for one session."""

    def __init__(self, nominal: RobotModel, rig: Rig, plan: Plan,
                 observations: Mapping[str, Observation]) -> None:
        self.nominal = nominal
        self.rig = rig
        self.plan = plan
        self.geometry = _Geometry(rig, observations)
        self.mount = rig.mount
        self._last_roll: dict[str, float] = {}
        self._slopes: dict[str, tuple[float, float]] = {}
        self._roll_coupling: _RollCoupling | None = None
        self._picture_ids: dict[tuple[str, str, tuple[str, ...]], tuple[str, ...]] = {}

    def _with(self, model: RobotModel, axis: str, twist: float, skew: float) -> RobotModel:
        twist_name, skew_name = _parameter_names(model, axis)
        return model.with_parameters({
            twist_name: self.nominal.parameter(twist_name) + twist,
            skew_name: self.nominal.parameter(skew_name) + skew,
        })

    def _targets(self, step_id: str) -> list[str]:
        return list(self.plan.step(step_id).targets)

    def _pictures(self, axis: str, kind: str, roles: tuple[str, ...]) -> tuple[str, ...]:
        """The step ids of an equation's pictures, as the plan names them."""
        key = (axis, kind, roles)
        if key not in self._picture_ids:
            self._picture_ids[key] = tuple(self.plan.picture_id(axis, kind, role)
                                           for role in roles)
        return self._picture_ids[key]

    # --- body: two z-equations, line fit and PY at each reference --------------------
    def _body_residual(self, model: RobotModel, kind: str) -> float:
        vertical_id, first_id, second_id = self._pictures("body", kind,
                                                          ("vertical", "first", "second"))
        line_ids = self._targets(vertical_id)
        # The thesis records one light; every light seen in both pictures adds an equation
        # (4-5) and the residual is their mean.
        lights = [i for i in self.geometry.seen(first_id, self._targets(first_id))
                  if i in self.geometry.observations[second_id].targets]
        if not lights:
            raise KeyError(f"no light of line {line_ids[0][:-1]} was seen in both {first_id} and "
                           f"{second_id}")
        mount = self._body_mount(model, kind)
        self._last_roll[kind] = mount.roll
        differences = (self.geometry.reconstruct(model, mount, first_id, lights)[:, 2]
                       - self.geometry.reconstruct(model, mount, second_id, lights)[:, 2])
        return float(np.mean(differences))

    def _body_mount(self, model: RobotModel, kind: str) -> CameraMount:
        """The camera's roll, pitch and yaw from a body equation's line fit and PY."""
        vertical_id, first_id, second_id = self._pictures("body", kind,
                                                          ("vertical", "first", "second"))
        line_ids = self._targets(vertical_id)
        py_light = self._targets(first_id)[len(self._targets(first_id)) // 2]
        if py_light not in self.geometry.observations[vertical_id].targets:
            py_light = self.geometry.seen(vertical_id, line_ids)[0]
        return self.geometry.solve_roll_pitch_yaw(
            model, self.mount, vertical_id, line_ids, py_light,
            ((first_id, line_ids), (second_id, line_ids)))

    def _couple_roll(self, model: RobotModel) -> None:
        """After a body solve (the roll in self.mount): start or correct the roll coupling,
        when any horizontal picture records several lights (see _RollCoupling)."""
        if self._roll_coupling is not None:
            self._roll_coupling.update(model, self.mount.roll)
            return
        horizontal = [s for s in self.plan.captures() if s.axis not in ("body", "")]
        if not any(len(s.targets) > 1 for s in horizontal):
            return  # the thesis's pictures: centred lights, no coupling worth three fits
        names = tuple(name for axis in self._axes_in_plan() if axis != "body"
                      for name, kind in zip(_parameter_names(model, axis), ("twist", "skew"),
                                            strict=True)
                      if kind == "twist" or self._solves_skew(axis))
        # The roll of `model` itself: self.mount's is the body's last trial's, up to the
        # body's tolerance away, which is as large as the step.
        roll = self._body_mount(model, "twist").roll
        gain = np.array([
            (self._body_mount(model.with_parameter_deltas({name: _ROLL_GAIN_STEP_RAD}),
                              "twist").roll - roll) / _ROLL_GAIN_STEP_RAD
            for name in names])
        self._roll_coupling = _RollCoupling(names, np.array([model.parameter(n) for n in names]),
                                            roll, gain)

    # --- horizontal axes: y-equations with PY ----------------------------------------
    def _horizontal_residual(self, model: RobotModel, axis: str, kind: str) -> float:
        py_id, first_id, second_id = self._pictures(axis, kind, ("py", "first", "second"))
        coupling = self._roll_coupling
        mount = (self.mount if coupling is None
                 else replace(self.mount, roll=coupling.roll_at(model)))
        mount = self.geometry.solve_pitch_yaw(model, mount, py_id, self._lights_seen(py_id))
        # The thesis records one light per picture; every light of the line seen adds to the
        # mean (all hang on one vertical).
        lower, upper = (self._mean_reconstruction(model, mount, step_id)
                        for step_id in (first_id, second_id))
        # Base y for a line facing base x; in general the horizontal across the view.
        across = self._across_direction(model, mount, py_id)
        return float(np.dot(lower - upper, across))

    def _lights_seen(self, step_id: str) -> tuple[str, ...]:
        return self.geometry.seen(step_id, self._targets(step_id))

    def _mean_reconstruction(self, model: RobotModel, mount: CameraMount,
                             step_id: str) -> FloatArray:
        return np.asarray(self.geometry.reconstruct(model, mount, step_id,
                                                    self._lights_seen(step_id)).mean(axis=0))

    def _horizontal_equation(self, axis: str, kind: str) -> Callable[[RobotModel], float]:
        def equation(model: RobotModel) -> float:
            return self._horizontal_residual(model, axis, kind)

        return equation

    def _across_direction(self, model: RobotModel, mount: CameraMount, step_id: str) -> FloatArray:
        axis = self.geometry.pose(model, mount, step_id)[:3, 2]
        horizontal = np.array([-axis[1], axis[0], 0.0])
        return horizontal / np.linalg.norm(horizontal)

    def _residual_for_twist(self, equation: Callable[[RobotModel], float], model: RobotModel,
                            axis: str, skew: float, twist: float) -> float:
        return equation(self._with(model, axis, twist, skew))

    def _residual_for_skew(self, equation: Callable[[RobotModel], float], model: RobotModel,
                           axis: str, twist: float, skew: float) -> float:
        return equation(self._with(model, axis, twist, skew))

    def _gauss_seidel(self, axis: str, model: RobotModel,
                      twist_equation: Callable[[RobotModel], float],
                      skew_equation: Callable[[RobotModel], float] | None,
                      start: tuple[float, float] = (0.0, 0.0),
                      tolerance_rad: float = TOLERANCE_RAD) -> AxisSolution:
        twist, skew = start
        history: list[tuple[float, float]] = []
        change = math.inf
        first_residual: float | None = None  # the twist equation at the start, if evaluated
        if axis not in self._slopes:  # the chord slopes, once per axis
            twist_slope, first_residual = _slope(
                partial(self._residual_for_twist, twist_equation, model, axis, skew), twist)
            skew_slope = 1.0
            if skew_equation is not None:
                skew_slope, _ = _slope(
                    partial(self._residual_for_skew, skew_equation, model, axis, twist), skew)
            self._slopes[axis] = (twist_slope, skew_slope)
        twist_slope, skew_slope = self._slopes[axis]
        for _ in range(MAX_ITERATIONS):
            # One under-relaxed chord step per equation per sweep, each equation solved for its
            # own unknown with the latest value of the other (Gauss-Seidel).
            new_twist, twist_residual = _relaxed_step(
                partial(self._residual_for_twist, twist_equation, model, axis, skew), twist,
                twist_slope, first_residual)
            first_residual = None
            new_skew, skew_residual = skew, 0.0
            if skew_equation is not None:
                new_skew, skew_residual = _relaxed_step(
                    partial(self._residual_for_skew, skew_equation, model, axis, new_twist), skew,
                    skew_slope)
            change = max(abs(new_twist - twist), abs(new_skew - skew))
            twist, skew = new_twist, new_skew
            history.append((twist, skew))
            if change < tolerance_rad:
                break
        residuals = [twist_residual] + ([skew_residual] if skew_equation is not None else [])
        converged = bool(change < tolerance_rad)
        return AxisSolution(
            axis, twist, skew if skew_equation is not None else None, len(history), converged,
            "" if converged else f"Gauss-Seidel did not converge in {MAX_ITERATIONS} iterations "
            f"(last change {change:.2e} rad)", tuple(history), tuple(residuals))

    def _solves_skew(self, axis: str) -> bool:
        """Whether the plan has pictures for the axis's skew equation."""
        return self.plan.picture(axis, "skew", "py") is not None

    def _axes_in_plan(self) -> list[str]:
        return [axis for axis in ("body", "shoulder", "elbow", "wrist")
                if any(s.axis == axis and s.kind == "solve_axis" for s in self.plan.steps)]

    def solve_axis(self, axis: str, model: RobotModel) -> AxisSolution:
        """One axis's equations with every other axis held as it is in `model` (the thesis's
        single-axis procedure; `solve` runs it for every axis from the base out)."""
        return self._solve_axis(axis, model)

    def _solve_axis(self, axis: str, model: RobotModel, tolerance_rad: float = TOLERANCE_RAD,
                    couple_roll: bool = False) -> AxisSolution:
        """One axis with every other axis held at its current estimate in `model`, starting
        from this axis's estimate in `model`; `couple_roll` (the sweeps of `solve`): the body's
        solution also starts or corrects the roll coupling (_RollCoupling)."""
        twist_name, skew_name = _parameter_names(model, axis)
        start = (model.parameter(twist_name) - self.nominal.parameter(twist_name),
                 model.parameter(skew_name) - self.nominal.parameter(skew_name))
        held = self._with(model, axis, 0.0, 0.0)
        if axis == "body":
            solution = self._gauss_seidel(
                "body", held, lambda m: self._body_residual(m, "twist"),
                lambda m: self._body_residual(m, "skew"), start, tolerance_rad)
            # The roll of the last evaluation, at the converged misalignment: the camera's
            # roll for the horizontal axes, which face the same reference.
            self.mount = replace(self.mount, roll=self._last_roll["twist"])
            if couple_roll:
                self._couple_roll(self._with(held, "body", solution.twist_rad or 0.0,
                                             solution.skew_rad or 0.0))
            return solution
        has_skew = self._solves_skew(axis)
        return self._gauss_seidel(
            axis, held, self._horizontal_equation(axis, "twist"),
            self._horizontal_equation(axis, "skew") if has_skew else None,
            (start[0], start[1] if has_skew else 0.0), tolerance_rad)

    def solve(self) -> ThesisResult:
        """Base out, as the thesis does; then further sweeps with the outboard axes found,
        because an outboard misalignment moves the camera during the inboard axis's
        pictures (a block Gauss-Seidel over the axes, until no estimate changes)."""
        start = time.perf_counter()
        self._last_roll = {}
        self._roll_coupling = None
        model = self.nominal
        axes: dict[str, AxisSolution] = {}
        self.sweeps = 0
        history: list[FloatArray] = []
        ratio: float | None = None
        try:
            tolerance = FIRST_SWEEP_TOLERANCE_RAD
            for self.sweeps in range(1, MAX_SWEEPS + 1):
                change = 0.0
                for axis in self._axes_in_plan():
                    solution = self._solve_axis(axis, model, tolerance, couple_roll=True)
                    previous = axes.get(axis)
                    if previous is not None:
                        change = max(change, abs((solution.twist_rad or 0.0)
                                                 - (previous.twist_rad or 0.0)),
                                     abs((solution.skew_rad or 0.0) - (previous.skew_rad or 0.0)))
                    else:
                        change = math.inf
                    axes[axis] = solution
                    model = self._with(model, axis, solution.twist_rad or 0.0,
                                       solution.skew_rad or 0.0)
                if change < SWEEP_TOLERANCE_RAD:
                    break
                history.append(_estimates(axes))
                model, ratio = self._relaxed(model, axes, history, ratio)
                # Each axis need only be solved a little more finely than the sweeps still
                # move it.
                tolerance = max(TOLERANCE_RAD, 0.05 * change)
        except (ArithmeticError, KeyError, ValueError) as error:
            return ThesisResult(False, f"the thesis solver failed: {error}", model, axes,
                                self.mount.roll, time.perf_counter() - start,
                                len(self.geometry.observations), float("nan"))
        finally:
            self._roll_coupling = None  # solve_axis alone, the thesis's procedure, never couples
        not_converged = [a.axis for a in axes.values() if not a.converged]
        if change >= SWEEP_TOLERANCE_RAD:
            not_converged.append(f"the sweeps over the axes (last change {change:.1e} rad)")
        return ThesisResult(
            ok=not not_converged,
            reason=f"no convergence for {', '.join(not_converged)}" if not_converged else "",
            model=model, axes=axes, mount_roll_rad=self.mount.roll,
            solve_time_s=time.perf_counter() - start,
            images=len(self.geometry.observations),
            residual_rms_px=self._rms(model),
            unobservable={"shoulder.skew": SHOULDER_SKEW_REASON}, sweeps=self.sweeps)

    def _relaxed(self, model: RobotModel, axes: dict[str, AxisSolution],
                 history: list[FloatArray], ratio: float | None
                 ) -> tuple[RobotModel, float | None]:
        """The horizontal axes' equations see each other when their pictures show lights off
        the image centre (those see the roll an outboard twist gives the camera), and
        sweeping the axes one by one then converges slowly, alternating: each sweep moves
        their estimates by about `ratio` (negative) times the sweep before. Once three sweeps
        give the ratio, every later sweep's move of them is stretched by 1 / (1 - ratio), the
        sum of the geometric series, so that it lands where the sweeps are going. The body's
        estimates converge on their own and are left as swept. Updates `axes` and
        `history[-1]` in place; returns the model to sweep from and the ratio (0: none)."""
        outboard = np.array([axis != "body" for axis in axes for _ in ("twist", "skew")])
        if ratio is None and len(history) >= 3:
            last = (history[-1] - history[-2])[outboard]
            before = (history[-2] - history[-3])[outboard]
            if before @ before > 0:
                estimate = float(last @ before / (before @ before))
                ratio = (estimate if -_MAX_EXTRAPOLATED_RATIO < estimate < -_MIN_ALTERNATION
                         else 0.0)
        if not ratio or len(history) < 2:
            return model, ratio
        target = history[-1].copy()
        target[outboard] = (history[-2][outboard]
                            + (history[-1] - history[-2])[outboard] / (1.0 - ratio))
        history[-1] = target
        for index, (axis, solution) in enumerate(list(axes.items())):
            twist, skew = float(target[2 * index]), float(target[2 * index + 1])
            axes[axis] = replace(solution,
                                 twist_rad=None if solution.twist_rad is None else twist,
                                 skew_rad=None if solution.skew_rad is None else skew)
            model = self._with(model, axis, twist, skew)
        return model, ratio

    def measures_body_offset(self) -> bool:
        """Whether the plan has the elbow's twist and skew PY pictures (the body offset's
        equation, `body_offset_residual`)."""
        return (self.plan.picture("elbow", "twist", "py") is not None
                and self.plan.picture("elbow", "skew", "py") is not None)

    def body_offset_residual(self, model: RobotModel) -> float:
        """The camera's turn about the vertical between the elbow's twist and skew PY
        pictures (rad), as the two PY solutions give it: zero when `model` puts the arm
        where it is about the body axis.

        Why: the camera sits on the arm with the same wrist joints in both pictures, so PY
        should find the same mount. A turn of the whole arm about the body axis (a body joint
        offset, or a shoulder skew, which is the same) turns the camera and moves it across
        the view by its distance from the body axis times the turn; PY takes the move for a
        turn of the camera, by the move over the distance to the light. The camera is about
        200 mm nearer the body axis at the skew pose (upper arm vertical) than at the twist
        pose (arm stretched out), so the two PY solutions differ by the turn times that
        difference over the distance to the lights (about 0.07 of it)."""
        frames, mounts = [], []
        for kind in ("twist", "skew"):
            py_id = self.plan.picture_id("elbow", kind, "py")
            mount = self.geometry.solve_pitch_yaw(model, self.mount, py_id,
                                                  self._lights_seen(py_id))
            rotation = mount.transform()[:3, :3]
            mounts.append(rotation)
            frames.append(self.geometry.tool(model, py_id)[:3, :3] @ rotation)
        turn = mounts[0].T @ mounts[1]  # the skew picture's mount in the twist picture's
        vector = 0.5 * np.array([turn[2, 1] - turn[1, 2], turn[0, 2] - turn[2, 0],
                                 turn[1, 0] - turn[0, 1]])
        return float(vector @ (frames[0].T @ np.array([0.0, 0.0, 1.0])))

    def _rms(self, model: RobotModel) -> float:
        """RMS of measured minus predicted pixels of the PY pictures with the final model."""
        errors = []
        for step in self.plan.captures():
            if step.role != "py" or step.id not in self.geometry.observations:
                continue
            seen = self.geometry.seen(step.id, step.targets)
            mount = self.geometry.solve_pitch_yaw(model, self.mount, step.id, seen)
            predicted = self.geometry.predicted(model, mount, step.id, seen)
            for target_id, pixel in zip(seen, predicted, strict=True):
                errors.append(pixel - self.geometry.measured(step.id, target_id))
        return float(np.sqrt(np.mean(np.square(errors)))) if errors else 0.0


def _estimates(axes: Mapping[str, AxisSolution]) -> FloatArray:
    """Every axis's (twist, skew) in radians, in order (an unobservable one as 0)."""
    return np.array([v or 0.0 for a in axes.values() for v in (a.twist_rad, a.skew_rad)])


def to_result(result: ThesisResult, nominal: RobotModel) -> CalibrationResult:
    """The `CalibrationResult` of a thesis solution (no sigmas: the equations give none)."""
    misalignments: dict[str, dict[str, float | None]] = {}
    for role in AXIS_NAMES:
        solution = result.axes.get(role)
        if solution is None:
            continue
        misalignments[role_axis_name(nominal, role)] = {
            "twist": degrees_or_none(solution.twist_rad),
            "skew": degrees_or_none(solution.skew_rad)}
    shoulder = role_axis_name(nominal, "shoulder")
    if shoulder in misalignments:
        misalignments[shoulder]["skew"] = None
    unobservable = {f"{role_axis_name(nominal, key.split('.')[0])}.{key.split('.')[1]}": text
                    for key, text in result.unobservable.items()}
    if not is_thesis_arm(nominal):
        # The thesis's pictures are of the first three axes; the others are not in them.
        for axis in axis_names(nominal):
            if axis not in misalignments:
                misalignments[axis] = {"twist": None, "skew": None}
                for kind in ("twist", "skew"):
                    unobservable[f"{axis}.{kind}"] = (
                        "not in the thesis's pictures (its procedure measures the first three "
                        "axes); --method lsq measures it from designed pictures")
    parameters = []
    for name in nominal.parameter_names():
        angular = is_angular(name)
        scale = math.degrees(1.0) if angular else 1.0
        parameters.append(ParameterEstimate(
            name=name, nominal=nominal.parameter(name) * scale,
            value=result.model.parameter(name) * scale, sigma=None,
            unit="deg" if angular else "mm",
            identifiable=name != _parameter_names(nominal, "shoulder")[1]))
    return CalibrationResult(
        method=METHOD, ok=result.ok, reason=result.reason, misalignments=misalignments,
        unobservable=unobservable, parameters=tuple(parameters),
        residual_rms_px=result.residual_rms_px, images=result.images,
        mount_roll_deg=math.degrees(result.mount_roll_rad),
        solver={
            axis: {"iterations": s.iterations, "converged": s.converged, "reason": s.reason,
                   "residuals_mm": list(s.residuals_mm),
                   "history_deg": [[math.degrees(t), math.degrees(k)] for t, k in s.history]}
            for axis, s in result.axes.items()
        },
        solve_time_s=result.solve_time_s, robot_fingerprint=robot_fingerprint(nominal))


BODY_OFFSET_STEP_RAD: Final = 1e-5
# The body offset is solved only when the elbow's equations leave its equation this share of
# its own sensitivity (the re-solved axes answer an offset too; the thesis camera's plan
# leaves about 2 %: the skew equation then reads almost the same combination).
BODY_OFFSET_MIN_CONDITION: Final = 0.5


def body_offset_name(nominal: RobotModel) -> str:
    return f"{nominal.links[0].name}.theta_offset"


def solve_with_body_offset(nominal: RobotModel, rig: Rig, plan: Plan,
                           observations: Mapping[str, Observation]) -> ThesisResult:
    """The thesis's solution with the body joint's offset found too.

    A shoulder skew cannot be told from an offset of the body joint (SHOULDER_SKEW_REASON),
    and neither is in the thesis's equations; but either turns the whole arm about the body
    axis, and the equations see that turn: the elbow skew's (about 2 % of it, hd plan: its
    two lights are not symmetric about the elbow's height, so the camera's move across the
    view reads as a skew) and, with the body axis tilted, every horizontal axis's (the plumb
    lines then look tilted by the turn times the tilt; the shoulder twist reads that one to
    one). One more equation finds the turn: the elbow's twist and skew PY pictures must give
    the camera the same mount (`ThesisSolver.body_offset_residual`). The axes are solved
    again with the body offset put into the model until that holds (a secant on the offset,
    three solutions); where the re-solved axes cancel most of the equation's answer
    (BODY_OFFSET_MIN_CONDITION) the offset stays nominal, as in the thesis."""
    name = body_offset_name(nominal)
    solver = ThesisSolver(nominal, rig, plan, observations)
    first = solver.solve()
    if not first.ok or not solver.measures_body_offset():
        return first
    start = time.perf_counter() - first.solve_time_s
    try:
        here = solver.body_offset_residual(first.model)
        direct = (solver.body_offset_residual(first.model.with_parameter_deltas(
            {name: BODY_OFFSET_STEP_RAD})) - here) / BODY_OFFSET_STEP_RAD
        offsets, residuals = [0.0], [here]
        offset = -here / direct
        result = first
        for attempt in range(2):
            trial = nominal.with_parameter_deltas({name: offset})
            trial_solver = ThesisSolver(trial, rig, plan, observations)
            result = trial_solver.solve()
            if not result.ok:
                return first
            residual = trial_solver.body_offset_residual(result.model)
            slope = (residual - residuals[-1]) / (offset - offsets[-1])
            if attempt == 0 and abs(slope) < BODY_OFFSET_MIN_CONDITION * abs(direct):
                return first
            offsets.append(offset)
            residuals.append(residual)
            offset -= residual / slope
    except (ArithmeticError, KeyError, ValueError):
        return first
    return replace(result, body_offset_rad=offsets[-1],
                   solve_time_s=time.perf_counter() - start)


class ThesisMethod:
    """The `Solver` by the thesis's equations, axis by axis from the base out."""

    method = METHOD

    def solve(self, nominal: RobotModel, rig: Rig, plan: Plan,
              observations: Mapping[str, Observation]) -> CalibrationResult:
        return to_result(solve_with_body_offset(nominal, rig, plan, observations), nominal)

"""The thesis plan's prediction of its horizontal equations: each equation linearised in the
measured pixels (`HorizontalLinearisation`), its sensitivity to every unknown, and the
covariance of the misalignments from the pixel noise and the taped positions' errors (the
plan builder chooses pictures' lights and decoupling tilts with these)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from armcal.base.transforms import FloatArray
from armcal.model.camera import CameraMount, world_to_camera
from armcal.model.kinematics import forward
from armcal.model.rig import Rig
from armcal.model.robot import RobotModel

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
        return self.response(light_moves(model, truth, rig, self.pictures, step))

    def noise_mm(self, pixel_sigma_px: float) -> float:
        """The equation's standard deviation (mm) from independent pixel noise."""
        return pixel_sigma_px * math.sqrt(sum(float(np.sum(w ** 2)) for w in self.weights))


def light_moves(model: RobotModel, truth: RobotModel, rig: Rig,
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
    the solver's own equation in tests/procedure/test_thesis_plan.py."""
    return HorizontalLinearisation.at(model, rig, pictures, step).sensitivity(model, rig,
                                                                              parameter, step)


@dataclass(frozen=True)
class EquationTerms:
    """One horizontal equation for one choice of lights: its sensitivity to each unknown
    (mm per rad), its variance from pixel noise (mm^2) and its response to each taped
    quantity's error (mm per sigma)."""

    sensitivities: FloatArray
    pixel_variance: float
    tape: FloatArray


def tape_errors(rig: Rig, ids: Sequence[str]) -> list[dict[str, np.ndarray]]:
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


def equation_terms(model: RobotModel, rig: Rig, pictures: HorizontalPictures,
                    unknowns: Sequence[str], pixel_sigma_px: float,
                    tape: list[dict[str, np.ndarray]], step: float = 1e-6) -> EquationTerms:
    linear = HorizontalLinearisation.at(model, rig, pictures, step)
    sensitivities = np.array([linear.sensitivity(model, rig, name, step) for name in unknowns])
    responses = np.array([linear.response(light_moves(model, model, rig, linear.pictures, step,
                                                       shift)) for shift in tape])
    return EquationTerms(sensitivities, linear.noise_mm(pixel_sigma_px) ** 2, responses)


def equations_covariance(terms: Sequence[EquationTerms]) -> FloatArray:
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
    tape = tape_errors(rig, ids)
    return equations_covariance([
        equation_terms(model, rig, pictures, unknowns, pixel_sigma_px, tape)
        for pictures in equations])


"""Validation of a calibration (beyond the thesis, which compared its readings with known shim
tilts only).

(a) Held-out pictures: the session's pictures are split, the least-squares identification runs
    on one part, and the calibrated model (robot, camera mount, lights) predicts where the
    lights appear in the other part. Residuals near the centroid noise mean the model explains
    pictures it was not fitted to.
(b) Tool position over the workspace, in simulation: random joint vectors within the limits,
    the tool point of the nominal model (before) and of the calibrated model (after) against
    the truth model's, in mm.

What the pictures cannot tell, and how (b) treats it: the identification holds unobservable
parameters at nominal, and an equivalent combination of others absorbs them. Some of those
equivalences hold for the tool point too: a shoulder skew (`link1.gamma`) is exactly a body
joint offset (`link1.theta_offset`) for every frame after it, so the calibrated body offset
carries the true shoulder skew and the tool point is right. Others hold only for the camera:
the wrist's offsets and skews are absorbed by the camera mount, which is fitted but is not part
of the tool chain, and the link lengths are not identified by default. So the tool point after
calibration keeps the errors of the wrist joint offsets and of the lengths (up to 0.1 deg and
0.2 mm in random_truth): that is the honest figure, reported as `tool`. The `camera` figures
compare the frame the pictures calibrate (the camera: calibrated model and mount against the
truth model and the true mount): the mount absorbs the wrist there, but only as far as the
pictures exercised the wrist (the thesis plan never turns the wrist roll, so a fitted
combination can extrapolate badly over the whole workspace). The `wrist_centre` figures
compare where the equivalences of the misalignments hold and nothing else enters: the origin
of the wrist-pitch frame (the end of the forearm, link 3), which the body, shoulder and elbow
geometry alone place (a link's twist and skew come after its length, so even the wrist
pitch axis's own orientation does not move it). The 10x of the calibration's aim is judged
there, for two calibrated models: `after_mm` the full LsqResult.model (every identified
parameter, including joint offsets of the parallel horizontal joints that the far lights show
only through parallax and that the thesis camera leaves uncertain by degrees), and
`after_misalignments_mm` the nominal model corrected by the identified misalignments only (as
the thesis's procedure updates the model), which is what the calibration is for.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from armcal.base.transforms import FloatArray
from armcal.imaging.observation import Observation
from armcal.model.kinematics import forward_batch
from armcal.model.rig import Rig
from armcal.model.robot import RobotModel, Tool, axis_parameters
from armcal.solve.lsq import LsqOptions, LsqResult, LsqSolver

WRIST_CENTRE_LINKS = 3  # body, shoulder, elbow: the wrist-pitch frame's origin ends link 3


def split_pictures(ids: Sequence[str], held_out_every: int = 3, start: int = 0
                   ) -> tuple[list[str], list[str]]:
    """(fitting pictures, held-out pictures): every `held_out_every`-th picture from `start` is
    held out, so both parts span the sequence."""
    held = [i for n, i in enumerate(ids) if n % held_out_every == start % held_out_every]
    return [i for i in ids if i not in held], held


def held_out_residuals(nominal: RobotModel, rig: Rig, observations: Mapping[str, Observation],
                       held_out: Sequence[str], options: LsqOptions | None = None
                       ) -> dict[str, Any]:
    """Solve on the pictures not in `held_out`, predict the held-out ones (px)."""
    if not held_out:
        raise ValueError("no picture is held out")
    fit = {k: v for k, v in observations.items() if k not in held_out}
    test = {k: v for k, v in observations.items() if k in held_out}
    result = LsqSolver(nominal, rig, fit, options).solve()
    problem = LsqSolver(nominal, rig, test, options).problem
    if tuple(problem.names) != result.names:
        raise ValueError("the held-out pictures give another set of unknowns")
    residuals = problem.predict(result.values) - problem.measured
    normalised = residuals / problem.sigma
    return {
        "ok": result.ok, "fitted_pictures": result.images, "held_out_pictures": len(test),
        "fit_residual_rms_px": result.residual_rms_px,
        "held_out_residual_rms_px": float(np.sqrt(np.mean(np.square(residuals)))),
        "held_out_max_px": float(np.max(np.abs(residuals))) if residuals.size else 0.0,
        # Near 1 when the held-out pictures are predicted to within their noise (plus the
        # small uncertainty of the fitted parameters).
        "held_out_rms_over_sigma": float(np.sqrt(np.mean(np.square(normalised)))),
        "result": result,
    }


def workspace_joints(model: RobotModel, count: int, rng: np.random.Generator) -> FloatArray:
    """Random joint vectors, uniform within the joint limits."""
    limits = model.limits_rad
    return rng.uniform(limits[:, 0], limits[:, 1], (count, model.dof))


def _rotation_error_deg(a: FloatArray, b: FloatArray) -> FloatArray:
    relative = np.einsum("nji,njk->nik", a[:, :3, :3], b[:, :3, :3])
    cosine = np.clip((np.trace(relative, axis1=1, axis2=2) - 1) / 2, -1.0, 1.0)
    return np.degrees(np.arccos(cosine))


def workspace_errors(nominal: RobotModel, truth: RobotModel, result: LsqResult,
                     true_rig: Rig, joints: FloatArray) -> dict[str, Any]:
    """RMS errors over `joints` before (nominal model) and after calibration (result.model):
    the tool point (mm) and the camera frame (mm and deg; after: with the fitted mount)."""
    true_tool = forward_batch(truth, joints)
    before_tool = forward_batch(nominal, joints)
    after_tool = forward_batch(result.model, joints)
    true_camera = true_tool @ true_rig.mount.transform()
    before_camera = before_tool @ true_rig.mount.transform()  # before: the mount as it is
    after_camera = after_tool @ result.mount.transform()

    def rms(values: FloatArray) -> float:
        return float(np.sqrt(np.mean(np.square(values))))

    def distance(a: FloatArray, b: FloatArray) -> FloatArray:
        return np.asarray(np.linalg.norm(a[:, :3, 3] - b[:, :3, 3], axis=1), dtype=float)

    tool_before = rms(distance(before_tool, true_tool))
    tool_after = rms(distance(after_tool, true_tool))
    wrist = WRIST_CENTRE_LINKS
    names = [n for pair in axis_parameters(nominal).values() for n in pair]
    index = {n: i for i, n in enumerate(result.names)}
    corrected = nominal.with_parameters({n: float(result.values[index[n]]) for n in names
                                         if n in index and result.identifiable[index[n]]})
    centres = [forward_batch(replace(m, links=m.links[:wrist], tool=Tool()), joints[:, :wrist])
               for m in (truth, nominal, result.model, corrected)]
    centre_before = rms(distance(centres[1], centres[0]))
    centre_after = rms(distance(centres[2], centres[0]))
    centre_corrected = rms(distance(centres[3], centres[0]))
    return {
        "poses": len(joints),
        "wrist_centre": {"rms_before_mm": centre_before, "rms_after_mm": centre_after,
                         "rms_after_misalignments_mm": centre_corrected,
                         "ratio": centre_before / centre_after if centre_after > 0 else math.inf,
                         "ratio_misalignments": centre_before / centre_corrected
                         if centre_corrected > 0 else math.inf},
        "tool": {"rms_before_mm": tool_before, "rms_after_mm": tool_after,
                 "ratio": tool_before / tool_after if tool_after > 0 else math.inf},
        "camera": {
            "rms_before_mm": rms(distance(before_camera, true_camera)),
            "rms_after_mm": rms(distance(after_camera, true_camera)),
            "rms_orientation_before_deg": rms(_rotation_error_deg(before_camera, true_camera)),
            "rms_orientation_after_deg": rms(_rotation_error_deg(after_camera, true_camera)),
        },
    }

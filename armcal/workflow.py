"""The steps of one calibration that the command line and the GUI share: load the set-up,
make the plan, build the simulated rig, solve a session. Qt-free; the GUI runs these on a
worker thread."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np

from armcal.camera import camera_preset
from armcal.errors import InputError
from armcal.lsq import LsqOptions, LsqSolver
from armcal.lsq import result_document as lsq_document
from armcal.observation import Observation
from armcal.plan import Plan, PlanOptions, make_plan
from armcal.rig import Rig
from armcal.robot import RobotModel
from armcal.simulation import MOUNT_SIGMA_MM, MOUNT_SIGMA_RAD, Mechanics, SimWorld, perturbed_rig
from armcal.thesis_solver import ThesisSolver
from armcal.thesis_solver import result_document as thesis_document

RESOURCES: Final = Path(__file__).resolve().parent.parent / "resources"
DEFAULT_ROBOT: Final = RESOURCES / "robots" / "rm101.json"
DEFAULT_RIG: Final = RESOURCES / "rigs" / "rm101.json"
TRUTH_EXAMPLE: Final = RESOURCES / "robots" / "rm101-truth-example.json"
RIGS: Final = {"thesis": RESOURCES / "rigs" / "rm101.json",
               "hd": RESOURCES / "rigs" / "rm101-hd.json"}
CENTROID_SIGMA_PX: Final = {"thesis": 0.25, "hd": 0.02}
# One frame's centroid repeatability (x, y) of the detector on each preset's pictures, px:
# the thesis's reported 0.20 / 0.32 px, and the hd benchmark's 0.01 px per axis.
CAMERA_NOISE_PX: Final = {"thesis": (0.20, 0.32), "hd": (0.01, 0.01)}
METHODS: Final = ("thesis", "lsq")
# What is known of a real arm and rig before calibrating, as the least-squares priors: link
# lengths to a machining tolerance (1 sigma), the camera mounted by eye. Without them a length
# held at nominal biases the misalignments, most with designed poses that see it strongly
# (a 0.15 mm length error moved a designed plan's shoulder twist by 70 sigma).
LENGTH_SIGMA_MM: Final = 0.2
THESIS_FRAMES: Final = PlanOptions().frames_per_picture  # the thesis averaged ten frames
# Frames a calibration's picture averages: with the binary camera's spots fitted, the frame
# noise dominates; over rendered thesis-camera arms the elbow skew's RMS error was 0.025 deg
# with 10 frames (200 arms), 0.0185 with 20 (300 arms, one at 0.0601 deg, beyond the thesis's
# 0.06) and 0.016 with 30 (400 arms, largest 0.053).
CALIBRATION_FRAMES: Final = 30


class SetupError(InputError):
    """A set-up the user asked for that cannot be built (unknown preset, method, ...)."""


@dataclass(frozen=True)
class Setup:
    nominal: RobotModel
    rig: Rig
    camera: str
    # The files it was read from, so a later change can keep the rest; "" for one built
    # otherwise (a session's copy, an edited rig).
    robot_file: str = ""
    rig_file: str = ""


def load_setup(robot: str | Path | None, rig: str | Path | None, camera: str | None) -> Setup:
    """The nominal model and the rig; `camera` picks the preset (and its default rig)."""
    robot_file = Path(robot or DEFAULT_ROBOT)
    nominal = RobotModel.load(robot_file)
    if rig is None:
        name = camera or "thesis"
        if name not in RIGS:
            raise SetupError(f"unknown camera {name!r}; choose thesis or hd")
        return Setup(nominal, Rig.load(RIGS[name]), name, str(robot_file), str(RIGS[name]))
    loaded = Rig.load(rig)
    if camera is not None:
        loaded = loaded.with_camera(camera_preset(camera), camera)
    return Setup(nominal, loaded, loaded.camera_preset or loaded.camera.name, str(robot_file),
                 str(rig))


def plan_for(setup: Setup, *, neighbours: bool = True, frames: int = CALIBRATION_FRAMES) -> Plan:
    """The calibration plan for the setup: the thesis's poses, whose horizontal pictures also
    record the line's other lights in view where that lowers the errors (PlanOptions.neighbours;
    `neighbours=False`: one light each, as the thesis), each picture averaging `frames`."""
    if frames < 1:
        raise SetupError(f"a picture averages at least one frame, not {frames}")
    sigma = CENTROID_SIGMA_PX.get(setup.camera, 0.25)
    return make_plan(setup.nominal, setup.rig,
                     PlanOptions(centroid_sigma_px=sigma, neighbours=neighbours,
                                 frames_per_picture=frames))


def thesis_plan_for(setup: Setup) -> Plan:
    """The thesis's own pictures: its poses, one light each, ten frames averaged (the shim
    study, the Monte Carlo study and the pose design's reference)."""
    return plan_for(setup, neighbours=False, frames=THESIS_FRAMES)


def make_world(truth: RobotModel, rig: Rig, seed: int, options: dict[str, Any]) -> SimWorld:
    """The simulated rig: the truth arm, and the rig as it really is (the camera mounted a bit
    off, the lights where they really hang), both drawn from `seed`. `options` may hold
    `backlash_deg` and `steps_per_deg` (a session's options)."""
    true_rig = perturbed_rig(rig, np.random.default_rng(seed))
    mechanics = Mechanics(
        backlash_rad=math.radians(options.get("backlash_deg") or 0.0),
        steps_per_rad=(math.degrees(1.0) * options["steps_per_deg"]
                       if options.get("steps_per_deg") else None),
    )
    return SimWorld(truth, true_rig, mechanics=mechanics, seed=seed)


def lsq_options(nominal: RobotModel) -> LsqOptions:
    """The least-squares options of a calibration: every link's r and l identified with the
    LENGTH_SIGMA_MM prior, the mount with the by-eye prior."""
    lengths = tuple(f"{link.name}.{p}" for link in nominal.links for p in ("r", "l"))
    return LsqOptions(lengths=lengths, length_sigma_mm=LENGTH_SIGMA_MM,
                      mount_sigma=(MOUNT_SIGMA_MM, MOUNT_SIGMA_RAD))


@dataclass(frozen=True)
class SolveOutcome:
    """A solved session: the result document (armcal.result/1), or why the solve failed."""

    document: dict[str, Any]
    ok: bool
    reason: str
    seconds: float
    # Least squares: each measured light's residual, predicted minus measured (px).
    residuals: tuple[PictureResidual, ...] = ()


@dataclass(frozen=True)
class PictureResidual:
    step_id: str
    target_id: str
    dx_px: float
    dy_px: float


def solve_observations(nominal: RobotModel, rig: Rig, plan: Plan,
                       observations: dict[str, Observation], method: str = "thesis"
                       ) -> SolveOutcome:
    """Solve the pictures of a session by the thesis's equations or by least squares."""
    if method not in METHODS:
        raise SetupError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
    if method == "lsq":
        solver = LsqSolver(nominal, rig, observations, lsq_options(nominal))
        lsq = solver.solve()
        residuals: tuple[PictureResidual, ...] = ()
        if lsq.ok:
            problem = solver.problem
            offsets = problem.predict(lsq.values) - problem.measured
            residuals = tuple(
                PictureResidual(problem.observations[int(p)].step_id,
                                problem.target_ids[int(t)], float(d[0]), float(d[1]))
                for p, t, d in zip(problem.picture, problem.target, offsets, strict=True))
        return SolveOutcome(lsq_document(lsq, nominal), lsq.ok, lsq.reason, lsq.solve_time_s,
                            residuals)
    result = ThesisSolver(nominal, rig, plan, observations).solve()
    return SolveOutcome(thesis_document(result, nominal), result.ok, result.reason,
                        result.solve_time_s)

"""Pose design (beyond the thesis): the robot poses whose pictures determine the joint-axis
misalignments best, for a given number of pictures.

The thesis chose its 15 poses by the sensitivity rules of chapter 3 (twists by rotations near
0 deg, skews near +-90 deg), one axis at a time. The least-squares identification (armcal.lsq)
uses every picture for every unknown at once, so the poses can be chosen for the whole problem:

1. Candidates: random joint vectors within the joint limits (shoulder, elbow and wrist roll
   drawn at random, around the thesis plan's configurations and over the whole range), each
   aimed by the body and the wrist pitch so that a random point of one plumb line lands at a
   random place in the image; a candidate keeps the lights of that line which the nominal
   model puts inside the image, `margin` px from its edge (so the true arm, off by up to a
   degree, still sees them; the runner re-aims in any case). The thesis plan's own poses are
   candidates too.
2. Information: the pictures the nominal arm would take at every candidate (synthetic
   observations at zero noise, as `armcal predict` builds them) give LsqSolver's residual
   Jacobian; each candidate's rows are its Fisher information, J_c^T J_c (the residuals are
   already divided by the camera's centroid sigma over the picture's frames). The taped
   targets' priors are information every design has.
3. Selection: greedy, then exchange, on the weighted A-criterion sum_k C_kk / goal_k^2 over the
   misalignments of interest (body twist and skew, shoulder twist, elbow twist and skew),
   C the covariance of every identifiable unknown: the other unknowns (joint offsets, the
   wrist, the camera mount, the lights' positions) are nuisance parameters, marginalised by
   taking the misalignment block of the full inverse. Rank-r updates (Woodbury) make each
   trial a few small matrix products.
4. Plan and prediction: the chosen poses become a Plan of move and capture steps (each
   picture its own centring group, corrected by the body and the wrist pitch like the body
   pictures of the thesis plan), and the predicted sigmas are those of `armcal predict` for
   it, the Cramer-Rao bound at nominal.

The comparison is with the thesis's own pose set at the same picture count: its 15 pictures
taken in turn until the count is reached (60 pictures: each thesis pose four times).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np

from armcal.camera import world_to_camera
from armcal.commands.calibration import CAMERA_NOISE_PX, predicted_document
from armcal.kinematics import forward_batch
from armcal.lsq import LsqOptions, LsqSolver, identify
from armcal.observation import Observation
from armcal.plan import WRIST_PITCH, Plan, PlanError, Step
from armcal.rig import Rig
from armcal.robot import RobotModel, axis_parameters
from armcal.simulation import SimWorld, synthetic_observation
from armcal.transforms import FloatArray

DESIGN_FORMAT: Final = "armcal.design/1"
# The misalignments a design is for, with the sigma each should reach (deg): the weights of
# the A-criterion. The shoulder skew is not observable (it equals a body joint offset).
INTEREST: Final = (("body", "twist", 0.01), ("body", "skew", 0.01), ("shoulder", "twist", 0.005),
                   ("elbow", "twist", 0.005), ("elbow", "skew", 0.01))
MARGIN_FRACTION: Final = 0.08  # lights at least this share of the smaller image side inside
_BODY, _SHOULDER, _ELBOW, _ROLL = 0, 1, 2, 4
_DIFFERENCE_STEP: Final = 1e-6  # rad or mm: central differences of the residuals
_RIDGE: Final = 1e-9  # relative, keeps the information of a few pictures invertible


@dataclass(frozen=True)
class DesignOptions:
    pictures: int = 15
    frames: int = 10
    candidates: int = 1500
    seed: int = 0
    margin_px: float | None = None  # None: MARGIN_FRACTION of the smaller image side
    exchange_passes: int = 4


@dataclass(frozen=True)
class Candidate:
    """A pose (radians) and the lights of one line the nominal camera sees from it."""

    joints: FloatArray
    reference: str
    targets: tuple[str, ...]
    origin: str  # "thesis" or "random"


@dataclass
class Design:
    plan: Plan
    candidates: list[Candidate]
    chosen: list[int]
    prediction: dict[str, Any]  # predicted_document of the plan
    criterion: float
    explanations: list[str] = field(default_factory=list)


def _pixels(model: RobotModel, rig: Rig, joints: FloatArray, point: FloatArray) -> FloatArray:
    """Nominal pixels of one world point for N joint vectors, (N, 2)."""
    poses = forward_batch(model, joints) @ rig.mount.transform()
    in_camera = np.einsum("nji,nj->ni", poses[:, :3, :3], point[None, :] - poses[:, :3, 3])
    pixels = rig.camera.project(in_camera)
    return np.where(in_camera[:, 2:3] > 0, pixels, np.nan)


def aim(model: RobotModel, rig: Rig, joints: FloatArray, point: FloatArray,
        goal_px: FloatArray, iterations: int = 12) -> FloatArray:
    """Turn the body and the wrist pitch of N joint vectors so that `point` (mm) lands at
    `goal_px` (N, 2) in the nominal camera (Newton's method; NaN rows where it fails)."""
    joints = np.array(joints, dtype=float)
    columns = (_BODY, WRIST_PITCH)
    for _ in range(iterations):
        here = _pixels(model, rig, joints, point)
        jacobian = np.zeros((len(joints), 2, 2))
        for position, joint in enumerate(columns):
            moved = joints.copy()
            moved[:, joint] += 1e-6
            jacobian[:, :, position] = (_pixels(model, rig, moved, point) - here) / 1e-6
        bad = ~np.all(np.isfinite(jacobian.reshape(len(joints), -1)), axis=1) \
            | (np.abs(np.linalg.det(np.nan_to_num(jacobian))) < 1e-9)
        jacobian[bad] = np.eye(2)
        step = np.linalg.solve(jacobian, np.nan_to_num(goal_px - here)[:, :, None])[:, :, 0]
        step = np.clip(step, -0.3, 0.3)
        joints[:, columns[0]] += step[:, 0]
        joints[:, columns[1]] += step[:, 1]
        joints[bad] = np.nan
    final = _pixels(model, rig, np.nan_to_num(joints), point)
    joints[~(np.linalg.norm(final - goal_px, axis=1) < 1e-3)] = np.nan
    return joints


def lights_in_view(model: RobotModel, rig: Rig, joints: FloatArray, reference: str,
                   margin_px: float) -> tuple[str, ...]:
    """The lights of `reference` the nominal camera sees at `joints`, `margin_px` inside."""
    targets = rig.reference(reference).targets
    pose = forward_batch(model, joints[None, :])[0] @ rig.mount.transform()
    points = world_to_camera(pose, np.array([t.position_mm for t in targets]))
    pixels = rig.camera.project(points)
    inside = rig.camera.intrinsics.contains(np.nan_to_num(pixels, nan=-1e9), margin_px)
    return tuple(t.id for t, ok, p in zip(targets, inside, points, strict=True)
                 if ok and p[2] > 0)


def default_margin(rig: Rig) -> float:
    k = rig.camera.intrinsics
    return MARGIN_FRACTION * min(k.width_px, k.height_px)


def candidate_poses(model: RobotModel, rig: Rig, count: int, rng: np.random.Generator,
                    margin_px: float, seeds: Sequence[FloatArray] = ()) -> list[Candidate]:
    """About `count` aimed random poses within the limits seeing at least two lights of a
    line, half drawn around `seeds` (e.g. the thesis plan's poses), half over the range."""
    limits = model.limits_rad
    k = rig.camera.intrinsics
    size = np.array([k.width_px, k.height_px], dtype=float)
    candidates: list[Candidate] = []
    for reference in rig.references:
        line = np.array([t.position_mm for t in reference.vertical_targets or reference.targets])
        draws = 3 * count // max(len(rig.references), 1)
        joints = rng.uniform(limits[:, 0], limits[:, 1], (draws, model.dof))
        # Keep the arm in front of its body: the camera must look out at the line.
        joints[:, _SHOULDER] = rng.uniform(math.radians(-45), math.radians(100), draws)
        joints[:, _ELBOW] = rng.uniform(math.radians(-120), math.radians(60), draws)
        if seeds:
            near = np.arange(draws) % 2 == 0
            picks = np.array(seeds)[rng.integers(0, len(seeds), draws)]
            spread = np.radians([0.0, 15.0, 15.0, 0.0, 90.0])[: model.dof]
            jittered = picks + rng.normal(0.0, 1.0, picks.shape) * spread
            joints[near] = jittered[near]
        joints[:, _ROLL] = rng.uniform(-math.pi, math.pi, draws)
        azimuth = math.atan2(line[0, 1], line[0, 0])
        joints[:, _BODY] = azimuth
        joints[:, WRIST_PITCH] = -(joints[:, _SHOULDER] + joints[:, _ELBOW])
        low, high = line[:, 2].min(), line[:, 2].max()
        point_z = rng.uniform(low, high, draws)
        goal = rng.uniform(0.1, 0.9, (draws, 2)) * (size - 1)
        for z in np.unique(np.round(point_z, -1)):
            rows = np.flatnonzero(np.round(point_z, -1) == z)
            point = np.array([line[0, 0], line[0, 1], z])
            joints[rows] = aim(model, rig, joints[rows], point, goal[rows])
        for row in joints:
            if not np.all(np.isfinite(row)) or model.limit_violations(row):
                continue
            ids = lights_in_view(model, rig, row, reference.name, margin_px)
            if len(ids) >= 2:
                candidates.append(Candidate(row, reference.name, ids, "random"))
    rng.shuffle(candidates)
    return candidates[:count]


def information_blocks(model: RobotModel, rig: Rig, candidates: Sequence[Candidate],
                       noise_px: tuple[float, float], frames: int
                       ) -> tuple[FloatArray, FloatArray, list[str], np.ndarray]:
    """(per-candidate scaled Jacobian rows (n, r, p), prior information (p, p), the names of
    the p identifiable unknowns, their mask over every unknown)."""
    world = SimWorld(model, rig, seed=None)
    observations: dict[str, Observation] = {}
    for index, candidate in enumerate(candidates):
        step_id = f"c{index}"
        observations[step_id] = synthetic_observation(world, step_id, candidate.joints,
                                                      candidate.targets, (0.0, 0.0), frames)
    solver = LsqSolver(model, rig, observations,
                       LsqOptions(pixel_sigma_px=noise_px, frames=frames))
    problem = solver.problem
    names = list(problem.names)
    at = np.array(problem.nominal_values, dtype=float)
    jacobian = problem.jacobian(at, np.full(len(names), _DIFFERENCE_STEP))
    identifiable, _ = identify(jacobian, names, model)
    jacobian = jacobian[:, identifiable]
    measurements = len(problem.measured)
    data, prior = jacobian[: 2 * measurements], jacobian[2 * measurements:]
    order = {o.step_id: i for i, o in enumerate(problem.observations)}
    picture = np.array([int(problem.observations[p].step_id[1:]) for p in problem.picture])
    rows_of: list[list[int]] = [[] for _ in candidates]
    for m, c in enumerate(picture):
        rows_of[c] += [2 * m, 2 * m + 1]
    width = max(len(r) for r in rows_of)
    blocks = np.zeros((len(candidates), width, jacobian.shape[1]))
    for c, rows in enumerate(rows_of):
        if rows and f"c{c}" in order:
            blocks[c, : len(rows)] = data[rows]
    kept = [n for n, ok in zip(names, identifiable, strict=True) if ok]
    return blocks, prior.T @ prior, kept, identifiable


def _criterion(covariance: FloatArray, interest: np.ndarray, weights: FloatArray) -> float:
    return float(np.sum(weights * np.diag(covariance)[interest]))


def _gains(covariance: FloatArray, blocks: FloatArray, interest: np.ndarray,
           weights: FloatArray, sign: float = 1.0) -> FloatArray:
    """Decrease of the criterion when each block is added (sign +1) or removed (-1)."""
    g = blocks @ covariance  # (n, r, p)
    s = sign * np.eye(blocks.shape[1])[None] + g @ blocks.transpose(0, 2, 1)
    gi = g[:, :, interest]  # (n, r, k)
    solved = np.linalg.solve(s, gi)
    return sign * np.einsum("nrk,nrk,k->n", gi, solved, weights)


def _update(covariance: FloatArray, block: FloatArray, sign: float) -> FloatArray:
    """Covariance after adding (+1) or removing (-1) one picture's rows (Woodbury)."""
    g = block @ covariance
    s = sign * np.eye(block.shape[0]) + g @ block.T
    result: FloatArray = covariance - g.T @ np.linalg.solve(s, g)
    return 0.5 * (result + result.T)


def select(blocks: FloatArray, prior: FloatArray, interest: np.ndarray, weights: FloatArray,
           count: int, passes: int = 4) -> list[int]:
    """`count` distinct candidates minimising the weighted A-criterion: greedy, then
    exchanges of one chosen picture for a better candidate until none improves it."""
    information = prior + _RIDGE * np.diag(np.einsum("nrp,nrp->p", blocks, blocks))
    covariance: FloatArray = np.asarray(np.linalg.inv(information), dtype=float)
    chosen: list[int] = []
    available = np.ones(len(blocks), dtype=bool)
    for _ in range(min(count, len(blocks))):
        gains = np.where(available, _gains(covariance, blocks, interest, weights), -np.inf)
        best = int(np.argmax(gains))
        chosen.append(best)
        available[best] = False
        covariance = _update(covariance, blocks[best], 1.0)
    for _ in range(passes):
        improved = False
        for position in range(len(chosen)):
            current = _criterion(covariance, interest, weights)
            out = chosen[position]
            without = _update(covariance, blocks[out], -1.0)
            gains = np.where(available, _gains(without, blocks, interest, weights), -np.inf)
            best = int(np.argmax(gains))
            if _criterion(without, interest, weights) - gains[best] < current * (1 - 1e-9):
                chosen[position] = best
                available[best], available[out] = False, True
                covariance = _update(without, blocks[best], 1.0)
                improved = True
        if not improved:
            break
    return chosen


def repeated_plan(plan: Plan, pictures: int) -> Plan:
    """`plan`'s pictures taken in turn until there are `pictures` of them (each repeat a new
    capture at the same pose): the thesis pose set at a given picture count."""
    captures = plan.captures()
    steps: list[Step] = []
    for number in range(pictures):
        capture = captures[number % len(captures)]
        move = plan.step(capture.depends_on[0])
        suffix = "" if number < len(captures) else f".r{number // len(captures)}"
        steps.append(Step(move.id + suffix, "move", move.explanation, axis=move.axis,
                          joints_deg=move.joints_deg))
        steps.append(Step(capture.id + suffix, "capture", capture.explanation, axis=capture.axis,
                          targets=capture.targets, reference=capture.reference,
                          frames=capture.frames, depends_on=(move.id + suffix,),
                          role=capture.role, min_targets=capture.min_targets))
    return Plan(plan.robot, plan.camera, tuple(steps), {**plan.options, "repeated": pictures})


def _describe_pose(model: RobotModel, candidate: Candidate) -> str:
    degrees = np.degrees(candidate.joints)
    joints = ", ".join(f"{name} {value:.1f}" for name, value in
                       zip(model.joint_names, degrees, strict=True))
    return (f"{joints} deg; sees {', '.join(candidate.targets)} of line {candidate.reference}"
            f" ({'around a thesis pose' if candidate.origin == 'thesis' else 'random draw'})")


def design_poses(model: RobotModel, rig: Rig, camera: str, thesis: Plan,
                 options: DesignOptions,
                 report: Callable[[str], None] = lambda line: None) -> Design:
    """The designed plan for `options.pictures` pictures, with its prediction."""
    if options.pictures < 1:
        raise PlanError(f"a design needs at least one picture, not {options.pictures}")
    if model.dof < 5:
        raise PlanError(f"pose design needs a body, shoulder, elbow, wrist pitch and roll; "
                        f"robot '{model.name}' has {model.dof} joints")
    rng = np.random.default_rng(options.seed)
    margin = default_margin(rig) if options.margin_px is None else options.margin_px
    noise = CAMERA_NOISE_PX.get(camera, CAMERA_NOISE_PX["thesis"])
    seeds = [np.radians(thesis.step(s.depends_on[0]).joints_deg) for s in thesis.captures()]
    thesis_candidates = []
    for s, joints in zip(thesis.captures(), seeds, strict=True):
        ids = lights_in_view(model, rig, joints, s.reference, margin) if s.reference else ()
        if ids:
            thesis_candidates.append(Candidate(joints, s.reference, ids, "thesis"))
    report(f"drawing {options.candidates} candidate poses")
    candidates = thesis_candidates + candidate_poses(
        model, rig, options.candidates, rng, margin, seeds)
    if len(candidates) < options.pictures:
        raise PlanError(f"only {len(candidates)} candidate poses see two lights of a line; "
                        "check the rig")
    report(f"{len(candidates)} candidates; the information of each picture")
    blocks, prior, names, _ = information_blocks(model, rig, candidates, noise, options.frames)
    axes = axis_parameters(model)
    interest_names = [axes[a][kind == "skew"] for a, kind, _ in INTEREST]
    present = [i for i, n in enumerate(interest_names) if n in names]
    interest = np.array([names.index(interest_names[i]) for i in present])
    weights = np.array([1.0 / math.radians(INTEREST[i][2]) ** 2 for i in present])
    report(f"choosing {options.pictures} of them (greedy, then exchanges)")
    chosen = select(blocks, prior, interest, weights, options.pictures, options.exchange_passes)
    information = prior + _RIDGE * np.diag(np.einsum("nrp,nrp->p", blocks, blocks))
    for c in chosen:
        information += blocks[c].T @ blocks[c]
    covariance: FloatArray = np.asarray(np.linalg.inv(information), dtype=float)
    explanations = []
    for c in chosen:
        without = _update(covariance, blocks[c], -1.0)
        loss = np.sqrt(np.diag(without)[interest] / np.diag(covariance)[interest]) - 1
        worst = int(np.argmax(loss))
        axis, kind, _ = INTEREST[present[worst]]
        explanations.append(
            f"Chosen by the A-optimal design (misalignment sigmas weighted by their goals, the "
            f"other unknowns as nuisance): without this picture the predicted sigma of the "
            f"{axis} {kind} would be {100 * loss[worst]:.1f} % larger, of the others at most "
            f"{100 * float(np.sort(loss)[-2] if len(loss) > 1 else 0.0):.1f} %.")
    plan = designed_plan(model, rig, [candidates[c] for c in chosen], explanations,
                         options.frames, camera)
    prediction = predicted_document(model, rig, plan, camera)
    return Design(plan, candidates, chosen, prediction,
                  _criterion(covariance, interest, weights), explanations)


def designed_plan(model: RobotModel, rig: Rig, poses: Sequence[Candidate],
                  explanations: Sequence[str], frames: int, camera: str) -> Plan:
    """Move and capture steps for the runner: each picture its own centring group (the body
    and the wrist pitch re-aim it, as for the thesis plan's body pictures)."""
    steps: list[Step] = []
    for number, (pose, why) in enumerate(zip(poses, explanations, strict=True), start=1):
        capture_id = f"design.p{number:02d}.picture"
        steps.append(Step(f"{capture_id}.move", "move",
                          f"Designed pose {number}: {_describe_pose(model, pose)}.",
                          axis="body",
                          joints_deg=tuple(float(v) for v in np.degrees(pose.joints))))
        steps.append(Step(capture_id, "capture", why, axis="body", targets=pose.targets,
                          reference=pose.reference, frames=frames,
                          depends_on=(f"{capture_id}.move",), role="design"))
    return Plan(model.name, rig.camera.name, tuple(steps),
                {"frames_per_picture": frames, "designed": True, "camera_preset": camera})


def comparison(designed: dict[str, Any], thesis: dict[str, Any]) -> dict[str, Any]:
    """Per misalignment: designed and thesis predicted sigma (deg) and thesis / designed."""
    table: dict[str, Any] = {}
    for axis, kind, goal in INTEREST:
        mine = designed["misalignment_sigma_deg"].get(axis, {}).get(kind)
        theirs = thesis["misalignment_sigma_deg"].get(axis, {}).get(kind)
        table[f"{axis}.{kind}"] = {
            "designed_deg": mine, "thesis_deg": theirs, "goal_deg": goal,
            "ratio": (theirs / mine) if mine and theirs else None,
            "meets_goal": mine is not None and mine <= goal}
    return table

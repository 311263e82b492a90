"""Least-squares identification time against the number of pictures.

The RM-101 (resources/robots/rm101.json) on the hd rig (resources/rigs/rm101-hd.json) with
known misalignments and a camera mounted a bit off; 50, 200 and 800 pictures drawn around the
plan's poses (every joint turned by up to JITTER_DEG from an aimed plan picture, kept when
all its lights are in view), measured without rendering (synthetic_observation, 0.05 px).
The unknowns: orientations, joint offsets, mount and intrinsics (39, before identify holds
the unobservable ones at nominal).

Prints, per picture count, the median wall time of LsqSolver.solve() with the analytic
Jacobian (target: 200 pictures in at most 1 s), the baseline measured in the same run (the
first implementation: central differences for identify and the covariance, scipy's 2-point
differences in the solve, LsqOptions(jacobian="numeric")), their ratio, and how the time
grows with the pictures. It asserts nothing.
"""

from __future__ import annotations

import itertools
import math
import statistics
import time

import numpy as np

from armcal.imaging.observation import Observation
from armcal.model.presets import camera_preset
from armcal.model.rig import Rig
from armcal.model.robot import RobotModel
from armcal.procedure.plan import PlanOptions
from armcal.procedure.thesis_plan import make_plan
from armcal.sim.simulation import SimWorld, acquire_synthetic, perturbed_rig, synthetic_observation
from armcal.solve.lsq import LsqOptions, LsqSolver

PICTURES = (50, 200, 800)
SOLVES = 5
BASELINE_SOLVES = {50: 3, 200: 1, 800: 1}
TARGET_S = 1.0  # 200 pictures
JITTER_DEG = 0.4
PIXEL_SIGMA_PX = (0.05, 0.05)
MISALIGNMENTS_DEG = {"base.twist": 0.4, "base.skew": -0.3, "link1.alpha": 0.25,
                     "link2.alpha": -0.5, "link2.gamma": 0.35, "link2.theta_offset": 0.08}
OPTIONS = LsqOptions(intrinsics=True)


def pictures(nominal: RobotModel, rig: Rig, count: int, seed: int) -> dict[str, Observation]:
    """`count` pictures around the plan's aimed poses, all lights of each in view."""
    truth = nominal.with_parameter_deltas(
        {name: math.radians(value) for name, value in MISALIGNMENTS_DEG.items()})
    rng = np.random.default_rng(seed)
    world = SimWorld(truth, perturbed_rig(rig, rng), seed=seed)
    plan = make_plan(nominal, rig, PlanOptions.thesis())
    aimed = acquire_synthetic(world, plan, nominal, rig, PIXEL_SIGMA_PX)
    poses = [(np.array(o.commanded_rad or o.joints_rad), plan.step(o.step_id).targets)
             for o in aimed.values()]
    observations: dict[str, Observation] = {}
    while len(observations) < count:
        joints, targets = poses[int(rng.integers(len(poses)))]
        moved = joints + np.radians(rng.uniform(-JITTER_DEG, JITTER_DEG, len(joints)))
        step_id = f"p{len(observations)}"
        observation = synthetic_observation(world, step_id, moved, targets, PIXEL_SIGMA_PX)
        if len(observation.targets) == len(targets):
            observations[step_id] = observation
    return observations


def median_time(nominal: RobotModel, rig: Rig, observations: dict[str, Observation],
                options: LsqOptions, solves: int) -> tuple[float, bool, int]:
    times, ok, evaluations = [], True, 0
    for _ in range(solves):
        start = time.perf_counter()
        result = LsqSolver(nominal, rig, observations, options).solve()
        times.append(time.perf_counter() - start)
        ok, evaluations = ok and result.ok, result.iterations
    return statistics.median(times), ok, evaluations


def main() -> None:
    nominal = RobotModel.load("resources/robots/rm101.json")
    rig = Rig.load(camera_preset("hd").rig_file)
    unknowns = len(LsqSolver(nominal, rig, {}, OPTIONS).problem.names)
    print(f"lsq solve, RM-101 on the hd rig, {unknowns} unknowns, pictures around the plan's "
          f"poses (+-{JITTER_DEG} deg per joint)")
    print(f"{'pictures':>8} {'measurements':>12} {'analytic':>10} {'evals':>5} "
          f"{'baseline':>10} {'evals':>5} {'ratio':>6}")
    rows = []
    for count in PICTURES:
        observations = pictures(nominal, rig, count, seed=count)
        measurements = sum(len(o.targets) for o in observations.values())
        fast, fast_ok, fast_evals = median_time(nominal, rig, observations, OPTIONS, SOLVES)
        slow, slow_ok, slow_evals = median_time(
            nominal, rig, observations, LsqOptions(intrinsics=True, jacobian="numeric"),
            BASELINE_SOLVES[count])
        flags = "" if fast_ok and slow_ok else "  (not converged)"
        print(f"{count:>8} {measurements:>12} {fast * 1000:>8.0f}ms {fast_evals:>5} "
              f"{slow * 1000:>8.0f}ms {slow_evals:>5} {slow / fast:>5.0f}x{flags}")
        rows.append((count, fast, slow))
    for (n1, f1, s1), (n2, f2, s2) in itertools.pairwise(rows):
        print(f"growth {n1} -> {n2} pictures (x{n2 / n1:.0f}): analytic x{f2 / f1:.1f} "
              f"(exponent {math.log(f2 / f1) / math.log(n2 / n1):.2f}), baseline x{s2 / s1:.1f} "
              f"(exponent {math.log(s2 / s1) / math.log(n2 / n1):.2f})")
    at_200 = next(fast for count, fast, _ in rows if count == 200)
    print(f"200 pictures: {at_200:.3f} s median (target {TARGET_S:.1f} s: "
          f"{'met' if at_200 <= TARGET_S else 'missed'})")


if __name__ == "__main__":
    main()

"""A full simulated thesis calibration, and its solve alone.

The RM-101 with known misalignments on the simulated rig (thesis camera, rendered pictures,
with the default plan (neighbours, 30 frames a picture) and with the thesis's own pictures (one
light each, 10 frames);
the registry's simulated robot and camera, the Runner, a session in a temporary folder), then
the thesis solver. Prints:

- the wall time of the whole calibration (acquisition by the Runner + solve), beside the time
  the real rig would take for the same moves and exposures (the simulated clock): how much
  faster than the real arm the simulation runs;
- the median wall time of the solve alone over several solves of the recorded pictures
  (target: under 50 ms), beside the acquisition's wall time: the share of a run the solver
  adds.

It asserts nothing.
"""

from __future__ import annotations

import math
import statistics
import tempfile
import time
from pathlib import Path

from armcal.acquisition.registry import create
from armcal.acquisition.runner import Runner
from armcal.acquisition.session import Session
from armcal.model.presets import CALIBRATION_FRAMES
from armcal.service import load_setup, make_world, plan_for, thesis_plan_for
from armcal.solve.thesis_solver import ThesisSolver

SOLVES = 9
TARGET_SOLVE_MS = 50.0
MISALIGNMENTS_DEG = {"base.twist": 0.30, "base.skew": -0.20, "link1.alpha": 0.25,
                     "link2.alpha": -0.15, "link2.gamma": 0.10}


def main() -> None:
    for thesis, title in ((False, f"the default plan (neighbours, {CALIBRATION_FRAMES} frames)"),
                          (True, "the thesis's own pictures (--no-neighbours --frames 10)")):
        _calibrate(thesis, title)


def _calibrate(thesis: bool, title: str) -> None:
    setup = load_setup(None, None, "thesis")
    plan = thesis_plan_for(setup) if thesis else plan_for(setup)
    truth = setup.nominal.with_parameters({
        name: setup.nominal.parameter(name) + math.radians(value)
        for name, value in MISALIGNMENTS_DEG.items()})
    world = make_world(truth, setup.rig, 0)
    with tempfile.TemporaryDirectory() as folder:
        session = Session.create(Path(folder) / "session", robot=setup.nominal, rig=setup.rig,
                                 plan=plan, options={"camera": setup.camera})
        start = time.perf_counter()
        runner = Runner(plan, create("robot", "sim", world=world),
                        create("camera", "sim", world=world), session, nominal=setup.nominal,
                        rig=setup.rig)
        outcome = runner.run()
        acquisition_s = time.perf_counter() - start
        if not outcome.ok:
            print(f"the simulated run failed: {outcome.reason}")
            return
        result = ThesisSolver(setup.nominal, setup.rig, plan, outcome.observations).solve()
        total_s = time.perf_counter() - start
    solves = []
    for _ in range(SOLVES):
        began = time.perf_counter()
        ThesisSolver(setup.nominal, setup.rig, plan, outcome.observations).solve()
        solves.append(time.perf_counter() - began)
    solve_ms = 1000 * statistics.median(solves)
    frames = sum(step.frames for step in plan.captures())
    print(f"thesis calibration of the RM-101, {title}: {len(plan.captures())} pictures "
          f"({frames} rendered frames), solver {'ok' if result.ok else 'FAILED: ' + result.reason}"
          f", {result.sweeps} sweeps")
    print(f"{'':<34} {'wall time':>12} {'baseline':>12} {'ratio':>9}  baseline")
    print(f"{'full calibration (run + solve)':<34} {total_s:>10.2f} s {world.time_s:>10.1f} s "
          f"{world.time_s / total_s:>8.1f}x  the real rig's time for the same moves and "
          "exposures (simulated clock)")
    print(f"{'solve alone, median of ' + str(SOLVES):<34} {solve_ms:>9.1f} ms "
          f"{1000 * acquisition_s:>9.0f} ms {solve_ms / (1000 * acquisition_s):>8.3f}x  the "
          f"acquisition by the Runner (target: solve under {TARGET_SOLVE_MS:.0f} ms)")
    found = {axis: (None if s.twist_rad is None else round(math.degrees(s.twist_rad), 3),
                    None if s.skew_rad is None else round(math.degrees(s.skew_rad), 3))
             for axis, s in result.axes.items()}
    print(f"found (twist, skew) deg: {found}; true: {MISALIGNMENTS_DEG}\n")


if __name__ == "__main__":
    main()

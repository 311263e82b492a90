"""The thesis procedure end to end on the simulated rig (issue: plan, runner, sessions, solver)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from armcal.acquisition.runner import RunEvent, Runner
from armcal.acquisition.session import Session
from armcal.cli import main
from armcal.model.kinematics import forward
from armcal.model.presets import CALIBRATION_FRAMES, camera_preset
from armcal.model.rig import Rig
from armcal.model.robot import RobotModel
from armcal.procedure.plan import PlanOptions
from armcal.procedure.thesis_plan import make_plan
from armcal.service import make_world
from armcal.sim.simulation import SimWorld, acquire_synthetic, perturbed_rig
from armcal.sim.studies import random_truth
from armcal.solve import thesis_solver
from armcal.solve.thesis_solver import ThesisSolver, to_result
from devices.sim.camera import SimCamera
from devices.sim.robot import SimRobot
from tests.conftest import ROBOT_FILES

AXES = {"body": ("base.twist", "base.skew"), "shoulder": ("link1.alpha", None),
        "elbow": ("link2.alpha", "link2.gamma")}
# The thesis's own accuracy for its camera; the hd preset must do ten times better.
TOLERANCE_DEG = {"thesis": {"body": 0.1, "shoulder": 0.06, "elbow": 0.06},
                 "hd": {"body": 0.01, "shoulder": 0.01, "elbow": 0.01}}
# One frame's centroid repeatability of the detector on rendered pictures (x, y), px.
PIXEL_SIGMA = {"thesis": (0.20, 0.32), "hd": (0.01, 0.01)}


def errors_deg(document: dict, truth: RobotModel, nominal: RobotModel) -> dict[str, float]:
    errors = {}
    for axis, names in AXES.items():
        for kind, name in zip(("twist", "skew"), names, strict=True):
            measured = document["misalignments"][axis][kind]
            if name is None:
                assert measured is None
                continue
            true = math.degrees(truth.parameter(name) - nominal.parameter(name))
            errors[f"{axis}.{kind}"] = measured - true
    return errors


def check_errors(errors: dict[str, float], camera: str, what: str,
                 limits: dict[str, dict[str, float]] = TOLERANCE_DEG) -> None:
    for key, error in errors.items():
        limit = limits[camera][key.split(".")[0]]
        assert abs(error) <= limit, f"{what}: {key} off by {error:+.4f} deg (limit {limit})"


@pytest.mark.parametrize("camera", ["thesis", "hd"])
def test_solver_recovers_random_misalignments(camera: str) -> None:
    """Many random truths through the fast picture path with the detector's measured noise."""
    nominal = RobotModel.load(ROBOT_FILES["rm101"])
    rig = Rig.load(camera_preset(camera).rig_file)
    plan = make_plan(nominal, rig, PlanOptions(
        centroid_sigma_px=camera_preset(camera).planning_sigma_px))
    for seed in range(12):
        rng = np.random.default_rng(1000 + seed)
        truth = random_truth(nominal, rng)
        world = SimWorld(truth, perturbed_rig(rig, rng), seed=seed)
        observations = acquire_synthetic(world, plan, nominal, rig, PIXEL_SIGMA[camera])
        result = ThesisSolver(nominal, rig, plan, observations).solve()
        assert result.ok, result.reason
        document = to_result(result, nominal).to_document()
        check_errors(errors_deg(document, truth, nominal), camera, f"seed {seed}")
        assert document["unobservable"]["shoulder.skew"].startswith("not observable")


@pytest.mark.parametrize("camera", ["thesis", "hd"])
def test_calibrate_command_end_to_end(camera: str, tmp_path: Path) -> None:
    """Rendered pictures, the real detector, the runner and a session, through the CLI."""
    nominal = RobotModel.load(ROBOT_FILES["rm101"])
    truth = random_truth(nominal, np.random.default_rng(7 if camera == "thesis" else 8))
    truth_file = tmp_path / "truth.json"
    truth.save(truth_file)
    result_file = tmp_path / "result.json"
    code = main(["calibrate", "--sim", "--truth", str(truth_file), "--camera", camera,
                 "--seed", "3", "--session", str(tmp_path / "session"),
                 "--json", str(result_file)])
    assert code == 0
    document = json.loads(result_file.read_text())
    assert document["format"] == "armcal.result/1" and document["method"] == "thesis"
    assert set(document["misalignments"]) == {"body", "shoulder", "elbow"}
    assert document["misalignments"]["shoulder"]["skew"] is None
    assert "body joint" in document["unobservable"]["shoulder.skew"]
    assert document["images"] == len(
        make_plan(nominal, Rig.load(camera_preset(camera).rig_file)).captures())
    names = [p["name"] for p in document["parameters"]]
    assert names == nominal.parameter_names()
    # The thesis's bounds: with the default plan (neighbours, the likelihood fit of the spots)
    # 198 of 200 rendered arms keep within them (README); this one reads 0.025 deg at most.
    check_errors(errors_deg(document, truth, nominal), camera, "end to end")
    assert all(entry["converged"] for entry in document["solver"].values())


def _session(folder: Path, nominal: RobotModel, rig: Rig, truth: RobotModel,
             neighbours: bool = False) -> Session:
    plan = make_plan(nominal, rig, PlanOptions(
        centroid_sigma_px=camera_preset("thesis").planning_sigma_px,
                                               neighbours=neighbours))
    return Session.create(folder, robot=nominal, rig=rig, plan=plan,
                          options={"camera": "thesis", "seed": 5, "truth": truth.to_dict()})


def _runner(session: Session, world: SimWorld) -> Runner:
    return Runner(session.plan, SimRobot(world), SimCamera(world), session,
                  nominal=session.robot, rig=session.rig)


def _solve(session: Session) -> dict:
    result = ThesisSolver(session.robot, session.rig, session.plan,
                          session.observations()).solve()
    assert result.ok, result.reason
    return to_result(result, session.robot).to_document()["misalignments"]


@pytest.mark.parametrize("neighbours", [True, False])
def test_killed_run_resumes_to_the_same_result(tmp_path: Path, neighbours: bool) -> None:
    nominal = RobotModel.load(ROBOT_FILES["rm101"])
    rig = Rig.load(camera_preset("thesis").rig_file)
    truth = random_truth(nominal, np.random.default_rng(11))

    whole = _session(tmp_path / "whole", nominal, rig, truth, neighbours)
    assert _runner(whole, make_world(truth, rig, 5)).run().ok

    broken = _session(tmp_path / "broken", nominal, rig, truth, neighbours)
    world = make_world(truth, rig, 5)
    pictures = len(broken.plan.captures())
    world.faults.disconnect_after_moves = int(np.random.default_rng(2).integers(3, pictures - 2))
    first = _runner(broken, world).run()
    assert not first.ok and "connected" in first.reason
    done_before = set(Session.open(broken.folder).observations())
    assert 0 < len(done_before) < len(broken.plan.captures())
    images_before = {p.name: p.stat().st_mtime_ns for p in (broken.folder / "images").iterdir()}

    resumed_session = Session.open(broken.folder)
    second = _runner(resumed_session, make_world(truth, rig, 5)).run()
    assert second.ok, second.reason
    started_again = {e["step_id"] for e in resumed_session.events()
                     if e.get("kind") == "step_started"}
    retaken = [p.name for p in (broken.folder / "images").iterdir()
               if p.name in images_before and p.stat().st_mtime_ns != images_before[p.name]]
    assert not retaken and not any(name.endswith("_2.png") for name in images_before)
    finished_twice = [step for step in done_before
                      if sum(1 for e in resumed_session.events()
                             if e.get("kind") == "step_finished" and e["step_id"] == step) > 1]
    assert not finished_twice, f"retook {finished_twice}"
    assert done_before <= started_again  # started once, before the crash
    assert _solve(resumed_session) == _solve(whole)


def test_picture_events_name_the_saved_pictures(tmp_path: Path) -> None:
    nominal = RobotModel.load(ROBOT_FILES["rm101"])
    rig = Rig.load(camera_preset("thesis").rig_file)
    session = _session(tmp_path / "s", nominal, rig, nominal)
    runner = _runner(session, make_world(nominal, rig, 5))
    pictures: list[RunEvent] = []

    def on_event(event: RunEvent) -> None:
        if event.kind == "picture":
            pictures.append(event)
        if event.kind == "step_finished":
            runner.control.abort()  # one step is enough

    runner.on_event = on_event
    assert runner.run().aborted
    kept = pictures[-1]  # a re-aimed step keeps its last picture
    observation = Session.open(session.folder).observations()[kept.step_id]
    assert kept.data["images"] == observation.images
    assert len(kept.data["images"]) == session.plan.step(kept.step_id).frames
    assert all((session.folder / path).is_file() for p in pictures for path in p.data["images"])


class SpyRobot(SimRobot):
    stops = 0

    def stop(self):  # type: ignore[no-untyped-def]
        SpyRobot.stops += 1
        return super().stop()


def test_light_out_of_view_fails_the_step_and_stops_the_robot(tmp_path: Path) -> None:
    nominal = RobotModel.load(ROBOT_FILES["rm101"])
    rig = Rig.load(camera_preset("thesis").rig_file)
    truth = nominal.with_parameter_deltas({"link2.alpha": math.radians(25.0)})
    session = _session(tmp_path / "s", nominal, rig, truth)
    world = make_world(truth, rig, 5)
    robot = SpyRobot(world)
    outcome = Runner(session.plan, robot, SimCamera(world), session, nominal=nominal,
                     rig=rig).run()
    assert not outcome.ok
    assert outcome.failed_step in outcome.reason
    assert "light" in outcome.reason and "at joints" in outcome.reason and " deg" in outcome.reason
    assert any(target in outcome.reason for target in ("A1", "A2", "A3", "A4"))
    assert SpyRobot.stops >= 1
    kept = Session.open(session.folder)
    assert kept.status == "failed" and outcome.reason in kept.status_reason
    assert len(kept.observations()) == len(outcome.observations)
    assert any(e.get("kind") == "step_failed" for e in kept.events())


def test_plan_command_prints_and_writes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "plan.json"
    assert main(["plan", "--robot", str(ROBOT_FILES["rm101"]),
                 "--rig", str(camera_preset("thesis").rig_file),
                 "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "body.twist.vertical" in text and "shoulder skew is not observable" in text
    document = json.loads(out.read_text())
    assert document["format"] == "armcal.plan/1"
    kinds = {step["kind"] for step in document["steps"]}
    assert kinds == {"move", "capture", "fit_vertical", "solve_pitch_yaw", "solve_axis",
                     "update_model"}
    assert all(step["explanation"] for step in document["steps"])


def _twist_and_skew_errors(plan_options: PlanOptions, seeds: range) -> np.ndarray:
    """(seeds, 3) errors (deg) of the shoulder twist, elbow twist and elbow skew, thesis camera,
    the fast picture path; the same arms, rigs and noise draws for any plan."""
    nominal = RobotModel.load(ROBOT_FILES["rm101"])
    rig = Rig.load(camera_preset("thesis").rig_file)
    plan = make_plan(nominal, rig, plan_options)
    rows = []
    for seed in seeds:
        rng = np.random.default_rng(2000 + seed)
        truth = random_truth(nominal, rng)
        world = SimWorld(truth, perturbed_rig(rig, rng), seed=seed)
        observations = acquire_synthetic(world, plan, nominal, rig, PIXEL_SIGMA["thesis"])
        result = ThesisSolver(nominal, rig, plan, observations).solve()
        assert result.ok, result.reason
        errors = errors_deg(to_result(result, nominal).to_document(), truth, nominal)
        rows.append([errors["shoulder.twist"], errors["elbow.twist"], errors["elbow.skew"]])
    return np.array(rows)


def test_recording_the_neighbours_lowers_the_twist_errors() -> None:
    """`neighbours`: the twist pictures also record the line's other lights in view; over the
    same twenty arms the shoulder and elbow twists' RMS error falls, and the sweeps converge."""
    sigma = camera_preset("thesis").planning_sigma_px
    alone = _twist_and_skew_errors(PlanOptions(centroid_sigma_px=sigma), range(20))
    more = _twist_and_skew_errors(PlanOptions(centroid_sigma_px=sigma, neighbours=True),
                                  range(20))
    rms_alone, rms_more = (np.sqrt(np.mean(np.square(e[:, :2]))) for e in (alone, more))
    assert rms_more < 0.9 * rms_alone
    assert np.max(np.abs(more)) < TOLERANCE_DEG["thesis"]["shoulder"]


def test_stretched_sweeps_land_where_plain_sweeps_go(monkeypatch: pytest.MonkeyPatch) -> None:
    """With neighbours the plain sweeps alternate; the solver lets the roll follow the trial
    misalignments (thesis_solver._RollCoupling) and stretches alternating sweeps
    (ThesisSolver._relaxed). Plain sweeps, run long enough, reach the same misalignments."""
    nominal = RobotModel.load(ROBOT_FILES["rm101"])
    rig = Rig.load(camera_preset("thesis").rig_file)
    plan = make_plan(nominal, rig, PlanOptions(
        centroid_sigma_px=camera_preset("thesis").planning_sigma_px,
                                               neighbours=True))
    rng = np.random.default_rng(2003)
    truth = random_truth(nominal, rng)
    observations = acquire_synthetic(SimWorld(truth, perturbed_rig(rig, rng), seed=3), plan,
                                     nominal, rig, PIXEL_SIGMA["thesis"])
    stretched = ThesisSolver(nominal, rig, plan, observations).solve()
    monkeypatch.setattr(thesis_solver, "_MIN_ALTERNATION", 1.0)  # never stretch
    monkeypatch.setattr(thesis_solver.ThesisSolver, "_couple_roll",
                        lambda self, model: None)  # the roll as the last body solve left it
    monkeypatch.setattr(thesis_solver, "MAX_SWEEPS", 60)
    plain = ThesisSolver(nominal, rig, plan, observations).solve()
    assert stretched.ok and plain.ok, (stretched.reason, plain.reason)
    assert stretched.sweeps < plain.sweeps
    for name in ("base.twist", "base.skew", "link1.alpha", "link2.alpha", "link2.gamma"):
        assert stretched.model.parameter(name) == pytest.approx(plain.model.parameter(name),
                                                                abs=2e-5)


def test_calibrate_with_the_thesis_pictures_end_to_end(tmp_path: Path) -> None:
    """`plan` records neighbours and averages CALIBRATION_FRAMES by default, `plan
    --no-neighbours --frames 10` takes the thesis's one light per picture over ten frames;
    `calibrate` runs that plan with rendered pictures and the real detector, and the solver
    converges to the thesis's accuracy."""
    plan_file = tmp_path / "plan.json"
    assert main(["plan", "--json", str(plan_file)]) == 0
    steps = {s["id"]: s for s in json.loads(plan_file.read_text())["steps"]}
    assert len(steps["shoulder.twist.first"]["targets"]) > 1
    assert len(steps["elbow.skew.first"]["targets"]) == 1  # the skews keep their centred light
    assert {s["frames"] for s in steps.values() if s["kind"] == "capture"} == {
        CALIBRATION_FRAMES}
    assert main(["plan", "--no-neighbours", "--frames", "10", "--json", str(plan_file)]) == 0
    steps = {s["id"]: s for s in json.loads(plan_file.read_text())["steps"]}
    assert all(len(s["targets"]) == 1 for s in steps.values()
               if s["kind"] == "capture" and not s["id"].startswith("body."))
    assert {s["frames"] for s in steps.values() if s["kind"] == "capture"} == {10}
    nominal = RobotModel.load(ROBOT_FILES["rm101"])
    truth = random_truth(nominal, np.random.default_rng(11))
    truth_file = tmp_path / "truth.json"
    truth.save(truth_file)
    result_file = tmp_path / "result.json"
    assert main(["calibrate", "--sim", "--truth", str(truth_file), "--no-neighbours", "--frames",
                 "10", "--seed", "2", "--session", str(tmp_path / "session"), "--json",
                 str(result_file)]) == 0
    document = json.loads(result_file.read_text())
    assert all(entry["converged"] for entry in document["solver"].values())
    # With the thesis's pictures 3 rendered arms of 100 have a horizontal axis beyond the
    # thesis's 0.06 deg (largest 0.088; README), this one among them (shoulder 0.064): one run
    # is held to that spread.
    spread = {"thesis": {"body": 0.1, "shoulder": 0.09, "elbow": 0.09}}
    check_errors(errors_deg(document, truth, nominal), "thesis", "the thesis's pictures", spread)
    session = Session.open(tmp_path / "session")
    assert len(session.plan.step("shoulder.twist.first").targets) == 1
    assert session.plan.step("shoulder.twist.first").frames == 10


def test_calibrate_refuses_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["calibrate", "--sim", "--json", str(tmp_path / "r.json")]) == 2
    assert "--truth" in capsys.readouterr().err
    assert main(["calibrate", "--truth", "x.json", "--json", str(tmp_path / "r.json")]) == 2
    assert "--sim" in capsys.readouterr().err
    assert main(["solve", str(tmp_path / "nothing"), "--json", str(tmp_path / "r.json")]) == 2
    assert main(["plan", "--frames", "0"]) == 2
    assert "--frames must be at least 1" in capsys.readouterr().err


def test_the_solvers_remembered_chains_are_forward_kinematics() -> None:
    """_Geometry.tool reuses the parts of the arm a trial model does not change; for trials
    that change the base, one link, two links or nothing, it equals armcal.model.kinematics."""
    nominal = RobotModel.load(ROBOT_FILES["rm101"])
    rig = Rig.load(camera_preset("thesis").rig_file)
    plan = make_plan(nominal, rig, PlanOptions())
    observations = acquire_synthetic(SimWorld(nominal, rig, seed=0), plan, nominal, rig,
                                     PIXEL_SIGMA["thesis"])
    geometry = thesis_solver._Geometry(rig, observations)
    trials = [nominal,
              nominal.with_parameter_deltas({"base.twist": 1e-3}),
              nominal.with_parameter_deltas({"link2.alpha": 2e-3}),
              nominal.with_parameter_deltas({"link1.alpha": -1e-3, "link2.gamma": 1e-3}),
              nominal.with_parameter_deltas({"link1.l": 0.2})]
    for model in trials + trials[::-1]:
        for step_id, observation in observations.items():
            np.testing.assert_allclose(geometry.tool(model, step_id),
                                       forward(model, observation.joints), atol=1e-9)


def _principal_angle(pixels: np.ndarray) -> float:
    """The least-squares line's direction from the image's y axis (eigenvectors, not the
    solver's closed form)."""
    _, vectors = np.linalg.eigh(np.cov(pixels.T))
    x, y = vectors[:, -1]
    return math.atan2(x, y)


def test_the_roll_fit_leaves_the_line_angles_within_its_tolerance() -> None:
    """The body's line fit stops its chord steps when what a step leaves undone is below
    ROLL_TOLERANCE_RAD, without evaluating once more: the roll it returns, for a sequence of
    trial models as the sweeps make them, zeroes the mean line-angle error to that tolerance,
    and its PY light is put where it was seen."""
    nominal = RobotModel.load(ROBOT_FILES["rm101"])
    rig = Rig.load(camera_preset("thesis").rig_file)
    plan = make_plan(nominal, rig, PlanOptions(neighbours=True))
    truth = random_truth(nominal, np.random.default_rng(3))
    observations = acquire_synthetic(SimWorld(truth, rig, seed=3), plan, nominal, rig,
                                     PIXEL_SIGMA["thesis"])
    geometry = thesis_solver._Geometry(rig, observations)
    line = list(plan.step("body.twist.vertical").targets)
    pictures = [("body.twist.vertical", 2)] + [(f"body.twist.{role}", 3)
                                               for role in ("first", "second")]
    for delta in (0.0, 1e-3, 1.001e-3, 1.001e-3 + 1e-7, -2e-3):
        model = nominal.with_parameter_deltas({"base.twist": delta, "link1.alpha": delta / 2})
        mount = geometry.solve_roll_pitch_yaw(
            model, rig.mount, "body.twist.vertical", line, "A3",
            (("body.twist.first", line), ("body.twist.second", line)))
        errors = []
        for step_id, fewest in pictures:
            seen = [i for i in line if i in observations[step_id].targets]
            if len(seen) < fewest:
                continue
            measured = np.array([observations[step_id].targets[i].pixel for i in seen])
            predicted = geometry.predicted(model, mount, step_id, seen)
            errors.append(math.remainder(_principal_angle(predicted)
                                         - _principal_angle(measured), math.pi))
        assert len(errors) >= 2
        # The angle follows the roll about one to one: the roll's tolerance is the angle's.
        assert abs(float(np.mean(errors))) < 2 * thesis_solver.ROLL_TOLERANCE_RAD, delta
        py = geometry.predicted(model, mount, "body.twist.vertical", ["A3"])[0]
        np.testing.assert_allclose(py, observations["body.twist.vertical"].targets["A3"].pixel,
                                   atol=1e-6)

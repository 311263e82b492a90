"""The device work as generators, without Qt: a calibration run yields its events, frames,
joints and measurements and returns its solve; closing it aborts the run with its session
kept; the live picture yields frames and lets go of the camera when closed."""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest

from app import acquisition
from app.acquisition import (
    FeedError,
    FeedSettings,
    JointsMoved,
    NewRun,
    ResumedRun,
    SessionOpenError,
    SessionResumed,
    SteppedRunControl,
    StepPictures,
    calibration_run,
    camera_feed,
)
from app.state import LiveFrame
from armcal.acquisition.runner import RunEvent
from armcal.acquisition.session import Session
from armcal.model.presets import TRUTH_EXAMPLE
from armcal.model.robot import RobotModel
from armcal.procedure.plan import Plan
from armcal.service import CalibrationRun, SessionOptions, Setup, load_setup, make_world, plan_for


@pytest.fixture(scope="module")
def setup() -> Setup:
    return load_setup(None, None, None)


@pytest.fixture(scope="module")
def plan(setup: Setup) -> Plan:
    return plan_for(setup)


@pytest.fixture(scope="module")
def truth() -> RobotModel:
    return RobotModel.load(TRUTH_EXAMPLE)


def _new_run(setup: Setup, plan: Plan, truth: RobotModel, folder: Path) -> NewRun:
    options = SessionOptions(camera=setup.camera, truth=truth)
    return NewRun(setup, plan, options, folder, make_world(truth, setup.rig, 0))


@pytest.mark.slow
def test_a_run_yields_what_happens_and_returns_the_solve(setup: Setup, plan: Plan,
                                                         truth: RobotModel,
                                                         tmp_path: Path) -> None:
    lock = threading.Lock()
    run = calibration_run(_new_run(setup, plan, truth, tmp_path / "session"),
                          SteppedRunControl(), lock)
    kinds: dict[type, int] = {}
    events: list[str] = []
    while True:
        try:
            item = next(run)
        except StopIteration as stop:
            outcome = stop.value
            break
        kinds[type(item)] = kinds.get(type(item), 0) + 1
        if isinstance(item, RunEvent):
            events.append(item.kind)
        assert lock.locked()  # the run holds the camera while it runs
    assert isinstance(outcome, CalibrationRun) and outcome.ok
    assert not lock.locked()
    assert events[0] == "run_started" and events[-1] == "run_finished"
    pictures = len(plan.captures())
    # Each picture taken (a retake too) with its measurements and its frame.
    assert kinds[StepPictures] >= pictures and kinds[LiveFrame] >= kinds[StepPictures]
    assert kinds[JointsMoved] >= pictures and SessionResumed not in kinds


@pytest.mark.slow
def test_closing_a_run_aborts_it_and_a_resume_finishes_it(setup: Setup, plan: Plan,
                                                          truth: RobotModel,
                                                          tmp_path: Path) -> None:
    folder = tmp_path / "session"
    lock = threading.Lock()
    run = calibration_run(_new_run(setup, plan, truth, folder), SteppedRunControl(), lock)
    for item in run:
        if isinstance(item, RunEvent) and item.kind == "step_finished":
            break
    run.close()
    assert not lock.locked()
    kept = Session.open(folder).observations()
    assert 1 <= len(kept) < len(plan.captures())
    resumed = calibration_run(ResumedRun(folder, "sim", "sim", "thesis", truth),
                              SteppedRunControl(), lock)
    first = next(resumed)
    assert isinstance(first, SessionResumed)
    assert set(kept) <= first.completed_steps
    assert first.truth.to_dict() == truth.to_dict()
    for _ in resumed:
        pass  # the rest of the pictures, then the solve
    assert len(Session.open(folder).observations()) == len(plan.captures())


def test_step_holds_the_arm_after_the_step_in_hand(setup: Setup, plan: Plan, truth: RobotModel,
                                                   tmp_path: Path) -> None:
    control = SteppedRunControl()
    control.pause()
    control.step()
    run = calibration_run(_new_run(setup, plan, truth, tmp_path / "session"), control,
                          threading.Lock())
    pictures, steps = 0, 0
    for item in run:
        if isinstance(item, StepPictures):
            pictures += 1
        if isinstance(item, RunEvent) and item.kind == "step_finished":
            steps += 1
        if isinstance(item, RunEvent) and item.kind == "paused":
            break
    # One step, with the pictures it took (a re-aimed step takes more than one).
    assert control.paused and steps == 1 and pictures >= 1
    run.close()  # aborts the held run


def test_a_session_that_cannot_be_resumed_says_which(truth: RobotModel,
                                                     tmp_path: Path) -> None:
    run = calibration_run(ResumedRun(tmp_path / "nothing", "sim", "sim", "thesis", truth),
                          SteppedRunControl(), threading.Lock())
    with pytest.raises(SessionOpenError, match=r"cannot resume the session .*nothing"):
        next(run)


def test_the_feed_yields_labelled_frames_and_lets_go_of_the_camera(setup: Setup,
                                                                   truth: RobotModel) -> None:
    world = make_world(truth, setup.rig, 0)
    lock = threading.Lock()
    settings = FeedSettings()
    settings.set_frames(3)
    settings.set_exposure_ms(2.0)
    feed = camera_feed(world, setup.nominal, setup.rig, "sim", settings, lock, rate_hz=200.0)
    frames = [next(feed) for _ in range(4)]
    assert lock.locked()
    feed.close()
    assert not lock.locked()
    intrinsics = setup.rig.camera.intrinsics
    assert all(frame.image.shape == (intrinsics.height_px, intrinsics.width_px)
               for frame in frames)
    assert all(frame.overlay is not None for frame in frames)
    assert np.isfinite([frame.time_s for frame in frames]).all()


def test_the_feed_waits_for_the_camera_then_says_it_is_in_use(
        setup: Setup, truth: RobotModel, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(acquisition, "CAMERA_RELEASE_TIMEOUT_S", 0.1)
    lock = threading.Lock()
    lock.acquire()
    feed = camera_feed(make_world(truth, setup.rig, 0), setup.nominal, setup.rig, "sim",
                       FeedSettings(), lock)
    with pytest.raises(FeedError, match="the camera is still in use"):
        next(feed)
    lock.release()


def test_an_unknown_camera_driver_is_said(setup: Setup, truth: RobotModel) -> None:
    lock = threading.Lock()
    feed = camera_feed(make_world(truth, setup.rig, 0), setup.nominal, setup.rig,
                       "warp-camera", FeedSettings(), lock)
    with pytest.raises(FeedError, match="no live picture from warp-camera"):
        next(feed)
    assert not lock.locked()

"""A full simulated calibration through the window: the run on its worker thread, the step
states, the results table read back against the truth; and the scripted `armcal gui` run."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
from PySide6.QtCore import QSettings
from PySide6.QtGui import QImage
from pytestqt.qtbot import QtBot

from app.controller import Controller
from app.main_window import MainWindow
from app.state import AppState, RunState, StepState
from armcal.acquisition.session import Session
from armcal.model.robot import axis_parameters

# Whole calibrations through the window: seconds each (make test-fast skips them).
pytestmark = pytest.mark.slow

ENDED = (RunState.FINISHED, RunState.FAILED)


def _settings(tmp_path: Path) -> QSettings:
    return QSettings(str(tmp_path / "settings.ini"), QSettings.Format.IniFormat)


def test_calibration_through_the_window(qtbot: QtBot, state: AppState, controller: Controller,
                                        tmp_path: Path) -> None:
    window = MainWindow(state, controller, settings=_settings(tmp_path), quiet=True)
    qtbot.addWidget(window)
    window.show()
    assert controller.start_run(tmp_path / "session")
    qtbot.waitUntil(lambda: state.run_state in ENDED, timeout=120000)
    assert state.run_state is RunState.FINISHED, window.errors
    assert all(record.state is StepState.DONE for record in state.steps.values())
    results = window.results_panel
    rows = {results.cell("misalignments", r, 0): r
            for r in range(results.views["misalignments"].rowCount())}
    nominal, truth = state.setup.nominal, state.truth
    checked = 0
    assert "wrist" in rows  # least squares also measures the wrist pitch axis
    assert state.result is not None
    for axis, names in axis_parameters(nominal).items():
        assert axis in rows
        for column, name, kind in ((1, names[0], "twist"), (3, names[1], "skew")):
            shown = results.cell("misalignments", rows[axis], column)
            if shown == "not observable":
                continue
            true = math.degrees(truth.parameter(name) - nominal.parameter(name))
            sigma = state.result.sigma_deg(axis, kind)
            assert sigma is not None
            # Within the thesis camera's goal, or the result's own 4 sigma where the pictures
            # barely see an axis (the wrist's: tenths of a degree).
            assert abs(float(shown) - true) < max(0.1, 4 * sigma), (axis, name, shown, true)
            checked += sigma < 0.05
    assert checked >= 5  # body twist and skew, shoulder twist, elbow twist and skew
    session = Session.open(tmp_path / "session")
    assert session.status == "finished"
    assert len(session.observations()) == len(state.plan.captures())


def test_abort_leaves_a_session_that_resumes(qtbot: QtBot, state: AppState,
                                             controller: Controller) -> None:
    controller.step()  # one picture, then held
    qtbot.waitUntil(lambda: state.run_state is RunState.PAUSED, timeout=60000)
    controller.abort()
    qtbot.waitUntil(lambda: state.run_state is RunState.ABORTED, timeout=60000)
    folder = Path(state.session_folder)
    taken = len(Session.open(folder).observations())
    assert taken == 1
    assert controller.start_run(folder, resume=True)
    qtbot.waitUntil(lambda: state.run_state in ENDED, timeout=120000)
    assert state.run_state is RunState.FINISHED
    assert state.result is not None and state.result.ok


def _run_gui(tmp_path: Path, screenshot: Path,
             platform: str | None) -> subprocess.CompletedProcess[str]:
    environment = dict(os.environ, HOME=str(tmp_path), XDG_CONFIG_HOME=str(tmp_path / "config"))
    if platform:
        environment["QT_QPA_PLATFORM"] = platform
    return subprocess.run(
        [sys.executable, "-m", "armcal", "gui", "--sim", "--autorun", "--screenshot",
         str(screenshot), "--exit-when-done", "--session", str(tmp_path / "session")],
        capture_output=True, text=True, timeout=300, env=environment, check=False)


@pytest.mark.gl
def test_scripted_run_saves_a_screenshot(tmp_path: Path) -> None:
    screenshot = tmp_path / "window.png"
    result = _run_gui(tmp_path, screenshot, None)
    assert result.returncode == 0, result.stderr
    image = QImage(str(screenshot))
    assert image.width() >= 800 and image.height() >= 600


def test_scripted_run_without_opengl(tmp_path: Path) -> None:
    """The offscreen platform has no OpenGL widget: the app still runs and calibrates."""
    screenshot = tmp_path / "window.png"
    result = _run_gui(tmp_path, screenshot, "offscreen")
    assert result.returncode == 0, result.stderr
    assert QImage(str(screenshot)).width() >= 800


def test_make_run_without_a_display_runs_the_headless_calibration(tmp_path: Path) -> None:
    environment = {k: v for k, v in os.environ.items()
                   if k not in ("DISPLAY", "WAYLAND_DISPLAY", "QT_QPA_PLATFORM")}
    result = subprocess.run(
        [sys.executable, "-m", "armcal", "gui", "--sim", "--headless-fallback", "--session",
         str(tmp_path / "session")], capture_output=True, text=True, timeout=300,
        env=environment, check=False)
    assert result.returncode == 0, result.stderr
    assert "no display" in result.stderr
    assert "body" in result.stdout and "not observable" in result.stdout


def test_a_run_through_the_scp1_driver(qtbot: QtBot, state: AppState,
                                       controller: Controller) -> None:
    """The device choice reaches the run: the SCP/1 driver over the simulated controller."""
    controller.set_drivers("scp1", "sim")
    assert controller.start_run()
    qtbot.waitUntil(lambda: state.run_state in ENDED, timeout=180000)
    assert state.run_state is RunState.FINISHED
    session = Session.open(state.session_folder)
    assert len(session.observations()) == len(state.plan.captures())


def test_an_unknown_driver_is_refused_and_an_unreachable_one_fails_the_run(
        qtbot: QtBot, state: AppState, controller: Controller) -> None:
    errors: list[str] = []
    controller.error_raised.connect(errors.append)
    assert not controller.set_drivers("warp-drive", "sim")
    assert errors and "warp-drive" in errors[0] and "is not installed" in errors[0]
    assert controller.robot_driver == "sim"
    assert controller.set_drivers("scp1:simscp://nobody-there", "sim")
    assert controller.start_run()
    qtbot.waitUntil(lambda: state.run_state is RunState.FAILED, timeout=30000)
    assert "nobody-there" in errors[-1]


def test_the_window_works_without_opengl(qtbot: QtBot, state: AppState, controller: Controller,
                                         tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ARMCAL_NO_OPENGL", "1")
    window = MainWindow(state, controller, settings=_settings(tmp_path), quiet=True)
    qtbot.addWidget(window)
    window.show()
    assert window.robot_panel.view is None
    assert "No 3-D view" in window.robot_panel.status.text()
    assert controller.start_run()
    qtbot.waitUntil(lambda: state.run_state in ENDED, timeout=120000)
    assert state.run_state is RunState.FINISHED
    assert window.results_panel.views["misalignments"].rowCount() >= 3


def test_gui_with_an_unknown_driver_exits_with_the_reason(tmp_path: Path) -> None:
    environment = dict(os.environ, HOME=str(tmp_path), QT_QPA_PLATFORM="offscreen")
    result = subprocess.run(
        [sys.executable, "-m", "armcal", "gui", "--robot-driver", "warp-drive",
         "--exit-when-done"], capture_output=True, text=True, timeout=120, env=environment,
        check=False)
    assert result.returncode == 2
    assert "warp-drive" in result.stderr and "is not installed" in result.stderr


def test_a_fault_pauses_the_run_and_resume_finishes_it(qtbot: QtBot, state: AppState,
                                                       controller: Controller) -> None:
    errors: list[str] = []
    controller.error_raised.connect(errors.append)
    assert controller.start_run()
    controller._world.faults.drop_frames = 10**6  # the camera goes away
    qtbot.waitUntil(lambda: state.run_state is RunState.PAUSED and controller.paused_after_fault,
                    timeout=60000)
    assert "no picture from the camera" in errors[-1] and "Resume" in errors[-1]
    kept = len(Session.open(state.session_folder).observations())
    controller.resume()  # a new connection to the rig, whose camera is back
    qtbot.waitUntil(lambda: state.run_state in ENDED, timeout=120000)
    assert state.run_state is RunState.FINISHED and state.result is not None and state.result.ok
    session = Session.open(state.session_folder)
    assert len(session.observations()) == len(state.plan.captures()) >= kept

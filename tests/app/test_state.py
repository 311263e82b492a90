"""The application's model without Qt: importing it loads no Qt, its states are enums, every
change is told by its signal, and it refuses a change from another thread. Nothing here
imports PySide6 (the GUI tests' plugins load it in this process anyway, hence the
subprocess)."""

from __future__ import annotations

import subprocess
import sys
import threading
from typing import Any

import numpy as np
import pytest

from app.state import AppState, LiveFrame, RunState, StepState, WrongThreadError
from armcal.model.presets import CALIBRATION_FRAMES
from armcal.procedure.plan import Plan
from armcal.service import Setup, load_setup, plan_for
from armcal.views.flowchart import run_controls

QT_FREE_MODULES = ("app.state", "app.tasks", "app.acquisition")


@pytest.fixture(scope="module")
def setup() -> Setup:
    return load_setup(None, None, None)


@pytest.fixture(scope="module")
def plan(setup: Setup) -> Plan:
    return plan_for(setup)


@pytest.fixture
def model(setup: Setup, plan: Plan) -> AppState:
    return AppState(setup, plan, setup.nominal)


def _recorder(model: AppState) -> list[tuple[str, tuple[Any, ...]]]:
    """Every signal of `model` as (name, arguments), in the order emitted."""
    heard: list[tuple[str, tuple[Any, ...]]] = []
    for name in ("setup_changed", "plan_changed", "step_changed", "selected_step_changed",
                 "frame_changed", "joints_changed", "result_changed", "run_state_changed",
                 "progress_changed", "message_logged", "method_changed", "what_if_changed",
                 "study_changed", "teaching_changed"):
        getattr(model, name).connect(
            lambda *args, name=name: heard.append((name, args)), check_nargs=False)
    return heard


def test_the_model_and_the_work_import_no_qt() -> None:
    imports = "; ".join(f"import {module}" for module in QT_FREE_MODULES)
    check = (f"import sys; {imports}; "
             "loaded = sorted(m for m in sys.modules if m.split('.')[0] in "
             "('PySide6', 'shiboken6', 'pyqtgraph')); "
             "assert not loaded, loaded")
    result = subprocess.run([sys.executable, "-c", check], capture_output=True, text=True,
                            timeout=120, check=False)
    assert result.returncode == 0, result.stderr


def test_the_states_are_the_flowcharts() -> None:
    assert [state.value for state in StepState] == ["pending", "running", "done", "failed"]
    for state in RunState:
        run_controls(state.value)  # raises for a state the flowchart does not know
    assert {state for state in RunState if state.active} == {RunState.RUNNING,
                                                             RunState.PAUSED}


def test_a_new_model_is_idle_with_every_step_pending(model: AppState, plan: Plan) -> None:
    assert model.run_state is RunState.IDLE
    assert list(model.steps) == [step.id for step in plan.steps]
    assert all(record.state is StepState.PENDING for record in model.steps.values())
    assert model.neighbours and model.frames == CALIBRATION_FRAMES


def test_run_and_step_states_are_told(model: AppState) -> None:
    heard = _recorder(model)
    step_id = model.plan.captures()[0].id
    model.set_run_state(RunState.RUNNING)
    model.set_step_state(step_id, StepState.RUNNING, "taking the picture")
    model.set_step_state(step_id, StepState.DONE)
    assert heard == [("run_state_changed", (RunState.RUNNING,)),
                     ("step_changed", (step_id,)), ("step_changed", (step_id,))]
    assert model.steps[step_id].state is StepState.DONE
    assert model.steps[step_id].message == "taking the picture"  # kept without a new one
    with pytest.raises(ValueError, match="bogus"):
        model.set_step_state(step_id, "bogus")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="bogus"):
        model.set_run_state("bogus")  # type: ignore[arg-type]


def test_a_new_set_up_resets_the_steps_the_result_and_the_arm(model: AppState,
                                                               setup: Setup) -> None:
    model.set_step_state(model.plan.steps[0].id, StepState.DONE)
    model.select_step(model.plan.steps[0].id)
    model.set_joints(np.ones(setup.nominal.dof))
    heard = _recorder(model)
    wrist = plan_for(setup, neighbours=False, frames=3)
    model.set_setup(setup, wrist)
    assert [name for name, _ in heard] == ["setup_changed", "plan_changed", "result_changed",
                                          "joints_changed"]
    assert model.plan is wrist and not model.neighbours and model.frames == 3
    assert all(record.state is StepState.PENDING for record in model.steps.values())
    assert model.selected_step == "" and model.result is None
    np.testing.assert_array_equal(model.joints_rad, np.zeros(setup.nominal.dof))


def test_pictures_frames_and_joints_are_kept_and_told(model: AppState) -> None:
    heard = _recorder(model)
    step_id = model.plan.captures()[0].id
    model.record_picture(step_id, ["images/a.png"], {"A1": (1.0, 2.0)})
    frame = LiveFrame(np.zeros((4, 6), dtype=np.uint8), None, step_id, 1.5)
    model.set_frame(frame)
    joints = np.array([0.1, 0.2, 0.3, 0.4, 0.5])
    model.set_joints(joints)
    joints[0] = 9.0  # the model keeps its own copy
    assert model.steps[step_id].images == ["images/a.png"]
    assert model.steps[step_id].measured == {"A1": (1.0, 2.0)}
    assert model.frame is frame and model.joints_rad[0] == 0.1
    assert [name for name, _ in heard] == ["step_changed", "frame_changed", "joints_changed"]


def test_the_rest_of_the_window_state_is_told(model: AppState) -> None:
    heard = _recorder(model)
    model.set_method("lsq")
    model.set_progress(3, 15, "picture")
    model.log_message("solved")
    model.set_study({"runs": 2})
    model.set_teaching(True)
    model.set_session_folder("/tmp/session")
    assert heard == [("method_changed", ("lsq",)), ("progress_changed", (3, 15, "picture")),
                     ("message_logged", ("solved",)), ("study_changed", ()),
                     ("teaching_changed", (True,))]
    assert (model.method, model.log, model.study, model.teaching, model.session_folder) == (
        "lsq", ["solved"], {"runs": 2}, True, "/tmp/session")


def test_a_change_from_another_thread_is_refused(model: AppState) -> None:
    heard = _recorder(model)
    errors: list[BaseException] = []

    def change() -> None:
        try:
            model.set_run_state(RunState.RUNNING)
        except WrongThreadError as error:
            errors.append(error)

    worker = threading.Thread(target=change, name="not-the-gui")
    worker.start()
    worker.join()
    assert len(errors) == 1 and "not-the-gui" in str(errors[0])
    assert model.run_state is RunState.IDLE and heard == []

"""The application's model: what the window shows, with a signal per change. Qt-free (psygnal
signals, as napari's components): it knows no widget and no thread; each panel takes it in its
constructor and subscribes. Values are the core's own objects (Setup, Plan, PictureOverlay,
CalibrationResult, ...).

psygnal calls the subscribers on the thread that changes the model, so the model is changed on
the thread that made it only (the GUI thread); work on other threads reaches it through the
controller's one bridge (app.worker.Worker). A change from another thread is refused."""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np
from psygnal import Signal

from armcal.base.transforms import FloatArray
from armcal.model.presets import THESIS_FRAMES
from armcal.model.robot import RobotModel
from armcal.procedure.plan import Plan
from armcal.service import DEFAULT_METHOD, Setup
from armcal.solve.result import CalibrationResult
from armcal.views.overlay import PictureOverlay
from armcal.views.teaching import WhatIf


class StepState(StrEnum):
    """Where a plan step is in a run (the sequence panel's node colours); the values are
    armcal.views.flowchart's step states."""

    PENDING = "pending"
    RUNNING = "running"
    DONE = "done"
    FAILED = "failed"


class RunState(StrEnum):
    """Where the calibration run is; the values are armcal.views.flowchart's run states (a
    StrEnum, so that code reading the state as text, e.g. benchmarks/gui.py, still can)."""

    IDLE = "idle"
    RUNNING = "running"
    PAUSED = "paused"
    FINISHED = "finished"
    FAILED = "failed"
    ABORTED = "aborted"

    @property
    def active(self) -> bool:
        """A run holds the devices (running, or paused with its session open)."""
        return self in (RunState.RUNNING, RunState.PAUSED)


@dataclass(frozen=True)
class LiveFrame:
    """One picture for the camera panel: the image, what was found in it, which step."""

    image: np.ndarray
    overlay: PictureOverlay | None = None
    step_id: str = ""
    time_s: float = 0.0


@dataclass
class StepRecord:
    """What the sequence panel shows on a node's click: its state, pictures, measurements."""

    state: StepState = StepState.PENDING
    message: str = ""
    images: list[str] = field(default_factory=list)
    measured: dict[str, tuple[float, float]] = field(default_factory=dict)


class WrongThreadError(RuntimeError):
    """The model was changed from a thread other than the one that made it."""


class AppState:
    setup_changed = Signal()
    plan_changed = Signal()
    step_changed = Signal(str)  # step id
    selected_step_changed = Signal(str)
    frame_changed = Signal()
    joints_changed = Signal()
    result_changed = Signal()
    run_state_changed = Signal(RunState)
    progress_changed = Signal(int, int, str)  # pictures done, pictures in the plan, message
    message_logged = Signal(str)
    method_changed = Signal(str)
    what_if_changed = Signal()
    study_changed = Signal()
    teaching_changed = Signal(bool)

    def __init__(self, setup: Setup, plan: Plan, truth: RobotModel) -> None:
        self._owner_thread = threading.get_ident()
        self.setup = setup
        self.plan = plan
        self.truth = truth  # the simulated arm's true geometry
        self.method = DEFAULT_METHOD
        self.steps: dict[str, StepRecord] = {s.id: StepRecord() for s in plan.steps}
        self.selected_step = ""
        self.frame: LiveFrame | None = None
        self.joints_rad: FloatArray = np.zeros(setup.nominal.dof)
        self.result: CalibrationResult | None = None
        # A simulated run's true misalignments (deg), shown beside the measured ones.
        self.result_truth_deg: dict[str, dict[str, float]] | None = None
        self.run_state = RunState.IDLE
        self.session_folder = ""
        self.what_if: WhatIf | None = None
        self.study: dict[str, Any] | None = None
        self.teaching = False
        self.log: list[str] = []

    def _changing(self) -> None:
        """Refuse a change from another thread: its subscribers (widgets) would run there."""
        if threading.get_ident() != self._owner_thread:
            raise WrongThreadError(
                f"the AppState was changed from thread {threading.current_thread().name!r}; "
                "change it on the thread that made it (hand the value to the GUI thread "
                "through the worker's signals)")

    # --- set-up ---------------------------------------------------------------------
    @property
    def neighbours(self) -> bool:
        """Whether the plan in use records the line's other lights (PlanOptions.neighbours)."""
        return bool(self.plan.options.get("neighbours", False))

    @property
    def frames(self) -> int:
        """Frames each picture of the plan in use averages (PlanOptions.frames_per_picture)."""
        return int(self.plan.options.get("frames_per_picture", THESIS_FRAMES))

    def set_setup(self, setup: Setup, plan: Plan, truth: RobotModel | None = None) -> None:
        self._changing()
        self.setup, self.plan = setup, plan
        if truth is not None:
            self.truth = truth
        self.steps = {s.id: StepRecord() for s in plan.steps}
        self.selected_step = ""
        self.result = None
        self.joints_rad = np.zeros(setup.nominal.dof)
        self.setup_changed.emit()
        self.plan_changed.emit()
        self.result_changed.emit()
        self.joints_changed.emit()

    def set_method(self, method: str) -> None:
        self._changing()
        self.method = method
        self.method_changed.emit(method)

    # --- a run ----------------------------------------------------------------------
    def reset_steps(self) -> None:
        self._changing()
        self.steps = {s.id: StepRecord() for s in self.plan.steps}
        self.plan_changed.emit()

    def set_step_state(self, step_id: str, state: StepState, message: str = "") -> None:
        self._changing()
        record = self.steps.setdefault(step_id, StepRecord())
        record.state, record.message = StepState(state), message or record.message
        self.step_changed.emit(step_id)

    def record_picture(self, step_id: str, images: list[str],
                       measured: dict[str, tuple[float, float]]) -> None:
        self._changing()
        record = self.steps.setdefault(step_id, StepRecord())
        record.images, record.measured = list(images), dict(measured)
        self.step_changed.emit(step_id)

    def select_step(self, step_id: str) -> None:
        self._changing()
        self.selected_step = step_id
        self.selected_step_changed.emit(step_id)

    def set_frame(self, frame: LiveFrame) -> None:
        self._changing()
        self.frame = frame
        self.frame_changed.emit()

    def set_joints(self, joints_rad: FloatArray) -> None:
        self._changing()
        self.joints_rad = np.array(joints_rad, dtype=float)
        self.joints_changed.emit()

    def set_result(self, result: CalibrationResult | None,
                   truth_deg: dict[str, dict[str, float]] | None = None) -> None:
        """The result shown; `truth_deg`: a simulated run's true misalignments (deg)."""
        self._changing()
        self.result = result
        self.result_truth_deg = truth_deg if result is not None else None
        self.result_changed.emit()

    def set_run_state(self, state: RunState) -> None:
        self._changing()
        self.run_state = RunState(state)
        self.run_state_changed.emit(self.run_state)

    def set_session_folder(self, folder: str) -> None:
        self._changing()
        self.session_folder = folder

    def set_progress(self, done: int, total: int, message: str) -> None:
        self._changing()
        self.progress_changed.emit(done, total, message)

    def log_message(self, text: str) -> None:
        self._changing()
        self.log.append(text)
        self.message_logged.emit(text)

    # --- teaching and studies -------------------------------------------------------------
    def set_what_if(self, what_if: WhatIf | None) -> None:
        self._changing()
        self.what_if = what_if
        self.what_if_changed.emit()

    def set_study(self, document: dict[str, Any] | None) -> None:
        self._changing()
        self.study = document
        self.study_changed.emit()

    def set_teaching(self, on: bool) -> None:
        self._changing()
        self.teaching = on
        self.teaching_changed.emit(on)

"""The application's model: what the window shows, with a signal per change. It knows no
widget; each panel takes it in its constructor and subscribes (napari's split). Values are
the core's own objects (Setup, Plan, PictureOverlay, CalibrationResult, ...)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np
from PySide6.QtCore import QObject, Signal

from armcal.base.transforms import FloatArray
from armcal.model.presets import THESIS_FRAMES
from armcal.model.robot import RobotModel
from armcal.procedure.plan import Plan
from armcal.service import Setup
from armcal.solve.result import CalibrationResult
from armcal.views.overlay import PictureOverlay
from armcal.views.teaching import WhatIf

STEP_STATES: Final = ("pending", "running", "done", "failed")
RUN_STATES: Final = ("idle", "running", "paused", "finished", "failed", "aborted")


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

    state: str = "pending"
    message: str = ""
    images: list[str] = field(default_factory=list)
    measured: dict[str, tuple[float, float]] = field(default_factory=dict)


class AppState(QObject):
    setup_changed = Signal()
    plan_changed = Signal()
    step_changed = Signal(str)  # step id
    selected_step_changed = Signal(str)
    frame_changed = Signal()
    joints_changed = Signal()
    result_changed = Signal()
    run_state_changed = Signal(str)
    progress_changed = Signal(int, int, str)  # pictures done, pictures in the plan, message
    message_logged = Signal(str)
    what_if_changed = Signal()
    study_changed = Signal()
    teaching_changed = Signal(bool)

    def __init__(self, setup: Setup, plan: Plan, truth: RobotModel) -> None:
        super().__init__()
        self.setup = setup
        self.plan = plan
        self.truth = truth  # the simulated arm's true geometry
        self.method = "thesis"
        self.steps: dict[str, StepRecord] = {s.id: StepRecord() for s in plan.steps}
        self.selected_step = ""
        self.frame: LiveFrame | None = None
        self.joints_rad: FloatArray = np.zeros(setup.nominal.dof)
        self.result: CalibrationResult | None = None
        self.run_state = "idle"
        self.session_folder = ""
        self.what_if: WhatIf | None = None
        self.study: dict[str, Any] | None = None
        self.teaching = False
        self.log: list[str] = []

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
        self.method = method

    # --- a run ----------------------------------------------------------------------
    def reset_steps(self) -> None:
        self.steps = {s.id: StepRecord() for s in self.plan.steps}
        self.plan_changed.emit()

    def set_step_state(self, step_id: str, state: str, message: str = "") -> None:
        if state not in STEP_STATES:
            raise ValueError(f"unknown step state {state!r}")
        record = self.steps.setdefault(step_id, StepRecord())
        record.state, record.message = state, message or record.message
        self.step_changed.emit(step_id)

    def record_picture(self, step_id: str, images: list[str],
                       measured: dict[str, tuple[float, float]]) -> None:
        record = self.steps.setdefault(step_id, StepRecord())
        record.images, record.measured = list(images), dict(measured)
        self.step_changed.emit(step_id)

    def select_step(self, step_id: str) -> None:
        self.selected_step = step_id
        self.selected_step_changed.emit(step_id)

    def set_frame(self, frame: LiveFrame) -> None:
        self.frame = frame
        self.frame_changed.emit()

    def set_joints(self, joints_rad: FloatArray) -> None:
        self.joints_rad = np.array(joints_rad, dtype=float)
        self.joints_changed.emit()

    def set_result(self, result: CalibrationResult | None) -> None:
        self.result = result
        self.result_changed.emit()

    def set_run_state(self, state: str) -> None:
        if state not in RUN_STATES:
            raise ValueError(f"unknown run state {state!r}")
        self.run_state = state
        self.run_state_changed.emit(state)

    def set_progress(self, done: int, total: int, message: str) -> None:
        self.progress_changed.emit(done, total, message)

    def log_message(self, text: str) -> None:
        self.log.append(text)
        self.message_logged.emit(text)

    # --- teaching and studies -------------------------------------------------------------
    def set_what_if(self, what_if: WhatIf | None) -> None:
        self.what_if = what_if
        self.what_if_changed.emit()

    def set_study(self, document: dict[str, Any] | None) -> None:
        self.study = document
        self.study_changed.emit()

    def set_teaching(self, on: bool) -> None:
        self.teaching = on
        self.teaching_changed.emit(on)

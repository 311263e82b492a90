"""The controller: turns the window's requests into core calls and threads, and the threads'
reports into changes of the AppState. Device I/O and solving happen on worker threads only."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from PySide6.QtCore import QObject, QThread, Signal

from app.state import AppState, LiveFrame, RunState, StepState
from app.worker import CameraFeed, RunRequest, RunWorker
from armcal.acquisition.registry import DriverKind, available
from armcal.acquisition.runner import RunControl, RunEvent, RunResult
from armcal.base.errors import InputError
from armcal.base.transforms import FloatArray
from armcal.model.presets import TRUTH_EXAMPLE
from armcal.model.rig import Rig
from armcal.model.robot import RobotModel
from armcal.service import (
    Calibration,
    DriverSpec,
    SessionOptions,
    Setup,
    load_setup,
    make_world,
    new_session_folder,
    plan_for,
)
from armcal.service import resume as resume_calibration
from armcal.sim.simulation import SimWorld
from armcal.solve.result import CalibrationResult
from armcal.views.teaching import what_if


class Controller(QObject):
    error_raised = Signal(str)  # a problem the user must see (bad file, failed run, ...)

    def __init__(self, state: AppState, *, seed: int = 0, realtime_factor: float = 0.0,
                 live_feed: bool = True) -> None:
        super().__init__()
        self.state = state
        self.seed = seed
        self.realtime_factor = realtime_factor
        self.live_feed = live_feed
        self.session_root = Path(tempfile.gettempdir())
        self._fault_session = ""  # the session of a run paused by a fault
        self.robot_driver = "sim"  # DRIVER[:ADDRESS] (armcal devices lists them)
        self.camera_driver = "sim"
        self._thread: QThread | None = None
        self._worker: RunWorker | None = None
        self._control: RunControl | None = None
        self._feed: CameraFeed | None = None
        self._world = self._new_world()

    # --- set-up -----------------------------------------------------------------------
    @classmethod
    def initial_state(cls, robot: str | None = None, rig: str | None = None,
                      camera: str | None = None, truth: str | None = None) -> AppState:
        setup = load_setup(robot, rig, camera)
        truth_model = RobotModel.load(truth) if truth else _example_truth(setup)
        return AppState(setup, plan_for(setup), truth_model)

    def _new_world(self) -> SimWorld:
        return make_world(self.state.truth, self.state.setup.rig, self.seed)

    def change_setup(self, robot: str | None = None, rig: str | None = None,
                     camera: str | None = None, truth: str | None = None) -> bool:
        """Load another robot, rig, camera preset or truth; False (and the reason reported)
        when a file cannot be used. Not while a run holds the devices."""
        if self.running:
            self.error_raised.emit("stop the run before changing the set-up")
            return False
        try:
            setup = load_setup(robot, rig, camera)
            truth_model = RobotModel.load(truth) if truth else (
                self.state.truth if self.state.truth.dof == setup.nominal.dof
                else setup.nominal)
            plan = plan_for(setup, neighbours=self.state.neighbours, frames=self.state.frames)
        except (InputError, OSError, ValueError) as error:
            self.error_raised.emit(str(error))
            return False
        self.stop_feed()
        self.state.set_setup(setup, plan, truth_model)
        self._world = self._new_world()
        self.start_feed()
        return True

    def set_method(self, method: str) -> None:
        self.state.set_method(method)

    def set_neighbours(self, on: bool) -> bool:
        """Make the plan again with (or without) the horizontal pictures recording the line's
        other lights in view (PlanOptions.neighbours); False (and the reason reported) when
        it cannot be made. Not while a run holds the devices."""
        return self._replan(on, self.state.frames, f"with neighbours {'on' if on else 'off'}")

    def set_frames(self, frames: int) -> bool:
        """Make the plan again with each picture averaging `frames` frames; False (and the
        reason reported) when it cannot be made. Not while a run holds the devices."""
        return self._replan(self.state.neighbours, frames, f"of {frames} frames a picture")

    def _replan(self, neighbours: bool, frames: int, what: str) -> bool:
        if self.running:
            self.error_raised.emit("stop the run before changing the plan")
            return False
        try:
            plan = plan_for(self.state.setup, neighbours=neighbours, frames=frames)
        except InputError as error:
            self.error_raised.emit(f"no plan {what}: {error}")
            return False
        self.state.set_setup(self.state.setup, plan)
        return True

    def change_rig(self, rig: Rig) -> bool:
        """Use a rig given as an object (the set-up panel's editor) with the robot and truth
        in use; False (and the reason reported) when no plan can be made for it. Not while a
        run holds the devices."""
        if self.running:
            self.error_raised.emit("stop the run before changing the set-up")
            return False
        old = self.state.setup
        setup = Setup(old.nominal, rig, rig.camera_preset or rig.camera.name, old.robot_file)
        try:
            plan = plan_for(setup, neighbours=self.state.neighbours, frames=self.state.frames)
        except InputError as error:
            self.error_raised.emit(f"the edited rig cannot be used: {error}")
            return False
        self.stop_feed()
        self.state.set_setup(setup, plan)
        self._world = self._new_world()
        self.start_feed()
        return True

    def set_drivers(self, robot: str, camera: str) -> bool:
        """The drivers of the next run and the live picture, as DRIVER[:ADDRESS]; False (and
        the reason reported) for one that is not installed or failed to load. Not during a
        run."""
        if self.running:
            self.error_raised.emit("stop the run before changing the drivers")
            return False
        chosen: tuple[tuple[DriverKind, str], ...] = (("robot", robot), ("camera", camera))
        for kind, spec in chosen:
            name = spec.partition(":")[0]
            drivers = {info.name: info for info in available(kind)}
            info = drivers.get(name)
            if info is None or not info.loaded:
                why = f"failed to load: {info.reason}" if info is not None else \
                    f"is not installed (installed: {', '.join(sorted(drivers)) or 'none'})"
                self.error_raised.emit(f"the {kind} driver {name!r} {why}")
                return False
        restart = self.feed_running and camera != self.camera_driver
        if restart:
            self.stop_feed()
        self.robot_driver, self.camera_driver = robot, camera
        if restart:
            self.start_feed()
        return True

    # --- the live picture -------------------------------------------------------------
    def start_feed(self) -> None:
        if not self.live_feed or self._feed is not None or self.running:
            return
        self._feed = CameraFeed(self._world, self.state.setup.nominal, self.state.setup.rig,
                                camera_driver=self.camera_driver)
        self._feed.frame.connect(self._on_frame)
        self._feed.failed.connect(self.error_raised)
        self._feed.start()

    @property
    def feed_running(self) -> bool:
        return self._feed is not None

    def stop_feed(self) -> None:
        if self._feed is not None:
            self._feed.stop()
            self._feed = None

    def set_exposure_ms(self, exposure_ms: float) -> None:
        if self._feed is not None:
            self._feed.set_exposure_ms(exposure_ms)

    def set_averaging(self, frames: int) -> None:
        if self._feed is not None:
            self._feed.frames = max(1, int(frames))

    def move_idle_arm(self, step_id: str) -> None:
        """Show the picture a step takes: move the simulated arm there while no run is on."""
        if self.running:
            return
        step = self.state.plan.step(step_id)
        move = step if step.kind == "move" else next(
            (self.state.plan.step(d) for d in step.depends_on
             if self.state.plan.step(d).kind == "move"), None)
        if move is None:
            return
        joints = np.radians(move.joints_deg)
        self._world.command(joints)
        self.state.set_joints(joints)

    # --- a run ------------------------------------------------------------------------
    @property
    def running(self) -> bool:
        return self._thread is not None

    def start_run(self, session_folder: str | Path | None = None, resume: bool = False) -> bool:
        if self.running:
            return False
        self._fault_session = ""
        state = self.state
        if resume:
            if session_folder is None:
                self.error_raised.emit("choose the session folder to resume")
                return False
            calibration: Calibration | None
            try:
                calibration = resume_calibration(
                    session_folder, robot_driver=self.robot_driver,
                    camera_driver=self.camera_driver, method=state.method)
            except (InputError, OSError) as error:
                self.error_raised.emit(str(error))
                return False
            options = calibration.options
            truth = options.truth or state.truth
            state.set_setup(calibration.setup, calibration.plan, truth)
            for step_id in calibration.session.completed_steps(strict=False):
                state.set_step_state(step_id, StepState.DONE)
            folder = Path(session_folder)
        else:
            calibration = None
            folder = Path(session_folder) if session_folder else new_session_folder(
                self.session_root)
            options = SessionOptions(
                camera=state.setup.camera, seed=self.seed, method=state.method,
                truth=state.truth, robot_driver=DriverSpec.parse(self.robot_driver),
                camera_driver=DriverSpec.parse(self.camera_driver))
            state.reset_steps()
        self.stop_feed()
        state.set_result(None)
        state.session_folder = str(folder)
        self._world = make_world(state.truth, state.setup.rig, options.seed,
                                 backlash_deg=options.backlash_deg,
                                 steps_per_deg=options.steps_per_deg)
        request = RunRequest(state.setup, state.plan, options, folder, calibration,
                             self.realtime_factor)
        self._control = RunControl()
        self._worker = RunWorker(request, self._world, self._control)
        self._thread = QThread()
        self._worker.moveToThread(self._thread)
        self._thread.started.connect(self._worker.run)
        self._worker.run_event.connect(self._on_event)
        self._worker.frame.connect(self._on_frame)
        self._worker.joints.connect(self._on_joints)
        self._worker.step_pictures.connect(self._on_pictures)
        self._worker.solved.connect(self._on_solved)
        self._worker.finished.connect(self._on_finished)
        state.set_run_state(RunState.RUNNING)
        state.log_message(f"run started; session {folder}")
        self._thread.start()
        return True

    def pause(self) -> None:
        if self._control is not None:
            self._control.pause()

    def resume(self) -> None:
        """Go on: a paused run continues; a run paused by a fault is resumed from its session
        (the drivers reconnect, finished pictures are not taken again)."""
        if self._control is not None:
            self._control.resume()
            self.state.set_run_state(RunState.RUNNING)
        elif self.paused_after_fault:
            folder, self._fault_session = self._fault_session, ""
            self.start_run(folder, resume=True)

    def step(self) -> None:
        """Take the next picture, then hold."""
        if self._worker is None or self._control is None:
            self.start_run()
            if self._worker is None:
                return
        assert self._worker is not None and self._control is not None
        self._worker.pause_after_step = True
        self._control.resume()
        self.state.set_run_state(RunState.RUNNING)

    def abort(self) -> None:
        if self._control is not None:
            self._control.abort()
        elif self.paused_after_fault:
            self._fault_session = ""
            self.state.set_run_state(RunState.ABORTED)

    @property
    def paused_after_fault(self) -> bool:
        """The last run stopped at a fault with its session kept: Resume continues it."""
        return bool(self._fault_session) and not self.running

    def shutdown(self) -> None:
        """Leave nothing running: abort a run (the robot is stopped by the runner), stop the
        feed and join the threads."""
        self.abort()
        if self._thread is not None:
            self._thread.quit()
            self._thread.wait(30000)
        self.stop_feed()

    # --- reports from the threads (queued to the GUI thread: slots of this QObject) ----
    def _on_event(self, event: RunEvent) -> None:
        state = self.state
        if event.kind == "step_started":
            state.set_step_state(event.step_id, StepState.RUNNING, event.message)
            step = state.plan.step(event.step_id)
            for move_id in step.depends_on:
                if move_id in state.steps:
                    state.set_step_state(move_id, StepState.DONE)
        elif event.kind == "step_finished":
            state.set_step_state(event.step_id, StepState.DONE, event.message)
        elif event.kind == "step_failed":
            state.set_step_state(event.step_id, StepState.FAILED, event.message)
        elif event.kind == "paused":
            state.set_run_state(RunState.PAUSED)
        elif event.kind == "resumed":
            state.set_run_state(RunState.RUNNING)
        if event.message and event.kind not in ("picture",):
            state.log_message(f"[{event.done}/{event.total}] {event.kind} {event.step_id}: "
                              f"{event.message}")
        state.set_progress(event.done, event.total, f"{event.kind} {event.step_id}")

    def _on_frame(self, frame: LiveFrame) -> None:
        self.state.set_frame(frame)

    def _on_joints(self, joints_rad: FloatArray) -> None:
        self.state.set_joints(joints_rad)

    def _on_pictures(self, step_id: str, images: Any, measured: Any) -> None:
        self.state.record_picture(step_id, list(images), dict(measured))

    def _on_solved(self, outcome: CalibrationResult) -> None:
        state = self.state
        for step in state.plan.steps:
            if step.kind != "capture" and step.kind != "move":
                state.set_step_state(step.id, StepState.DONE if outcome.ok else StepState.FAILED,
                                     "" if outcome.ok else outcome.reason)
        state.set_result(outcome)
        state.log_message("solved" if outcome.ok else f"the solver failed: {outcome.reason}")

    def _on_finished(self, outcome: RunResult) -> None:
        state = self.state
        if self._thread is not None:
            self._thread.quit()
            self._thread.wait(30000)
        self._thread, self._worker, self._control = None, None, None
        if outcome.ok:
            state.set_run_state(RunState.FINISHED)
        elif outcome.aborted:
            state.set_run_state(RunState.ABORTED)
            state.log_message(f"aborted; resume the session {state.session_folder}")
        elif outcome.failed_step:
            # A fault in mid-run: the arm was told to stop, every picture is in the session.
            self._fault_session = state.session_folder
            state.set_run_state(RunState.PAUSED)
            self.error_raised.emit(f"the run is paused at {outcome.failed_step}: "
                                   f"{outcome.reason} (session kept in {state.session_folder}; "
                                   "fix the cause and press Resume)")
        else:
            state.set_run_state(RunState.FAILED)
            self.error_raised.emit(f"the run stopped: {outcome.reason} (session kept in "
                                   f"{state.session_folder}; resume it from File)")
        self.start_feed()

    # --- teaching -----------------------------------------------------------------------
    def inject(self, step_id: str, axis: str, twist_deg: float, skew_deg: float) -> None:
        """The what-if: the step's light paths with a misalignment injected."""
        state = self.state
        try:
            result = what_if(state.setup.nominal, state.setup.rig, state.plan, step_id, axis,
                             twist_deg, skew_deg)
        except KeyError as error:
            self.error_raised.emit(str(error))
            return
        state.set_what_if(result)


def _example_truth(setup: Setup) -> RobotModel:
    example = RobotModel.load(TRUTH_EXAMPLE)
    return example if example.dof == setup.nominal.dof else setup.nominal


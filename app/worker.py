"""The threads of the window. The one way to run long work: a generator that yields its
progress and returns its result, run on a thread of its own by a Worker (napari's
thread_worker / GeneratorWorker); the jobs (studies, curves, exports) run so, their generators
Qt-free (app.tasks). Still on their own QThreads, reporting through Qt signals: a run of the
plan on the devices and the idle camera feed."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Generator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Final

import numpy as np
from PySide6.QtCore import QObject, QThread, Signal

from app.state import LiveFrame
from armcal.acquisition.device_interfaces import (
    Camera,
    CameraSettings,
    DeviceResult,
    Frame,
    JointReading,
    MoveStatus,
    Robot,
)
from armcal.acquisition.runner import RunControl, RunEvent, RunResult, label_by_shift
from armcal.base.transforms import FloatArray
from armcal.imaging.detection import average_detections, detect_spots
from armcal.model.rig import Rig
from armcal.model.robot import RobotModel
from armcal.procedure.plan import Plan
from armcal.service import (
    Calibration,
    DriverSpec,
    SessionOptions,
    Setup,
    open_device,
    run,
    start,
)
from armcal.sim.simulation import SimWorld
from armcal.views.overlay import expected_pixels, picture_overlay

JOIN_TIMEOUT_S: Final = 10.0  # a shutdown's bounded wait for a worker asked to stop

Work = Generator[Any, None, Any]


class Worker(QObject):
    """Runs one generator on its own thread. Each value it yields is emitted as `yielded`,
    the value it returns as `returned`, an exception it raises as `errored`; `finished`
    comes last whatever happened. `quit()` asks it to stop: the generator is closed at its
    next yield (its `finally` blocks run) and `aborted` is emitted instead of `returned`.

    Every signal is emitted on the thread that made the worker (the GUI thread): the work's
    reports cross over by one queued Qt signal, so a slot connected right after `start()`
    misses nothing, and slots may change the AppState."""

    yielded = Signal(object)
    returned = Signal(object)
    errored = Signal(object)  # the exception
    aborted = Signal()
    finished = Signal()
    _reported = Signal(str, object)  # (signal name, value), from the work's thread

    # Workers whose `finished` has not been emitted yet: Qt drops the reports still queued
    # for a worker that is deleted, so each keeps itself alive until the last one is out.
    _unfinished: ClassVar[set[Worker]] = set()
    _threads: ClassVar[list[threading.Thread]] = []  # for the tests' check that none is left

    def __init__(self, work: Work, name: str) -> None:
        super().__init__()
        self.name = name
        self._work = work
        self._quit = threading.Event()
        self._finished = False
        # A daemon: a worker stuck on a device past shutdown's bounded wait must not keep
        # the application from exiting.
        self._thread = threading.Thread(target=self._run, name=f"armcal-{name}", daemon=True)
        self._reported.connect(self._deliver)  # queued: this object lives on the GUI thread

    def start(self) -> None:
        Worker._unfinished.add(self)
        Worker._threads.append(self._thread)
        self._thread.start()

    def quit(self) -> None:
        """Ask the work to stop at its next yield; returns at once."""
        self._quit.set()

    @property
    def abort_requested(self) -> bool:
        return self._quit.is_set()

    @property
    def is_running(self) -> bool:
        """The work's thread has not ended."""
        return self._thread.is_alive()

    @property
    def is_finished(self) -> bool:
        """`finished` has been emitted."""
        return self._finished

    def join(self, timeout_s: float = JOIN_TIMEOUT_S) -> bool:
        """Wait at most `timeout_s` for the thread to end (shutdown only: never on a GUI
        path); True when it has."""
        if self._thread.ident is not None:
            self._thread.join(timeout_s)
        return not self._thread.is_alive()

    @classmethod
    def threads_alive(cls) -> list[str]:
        """The names of the worker threads still running (a test's leak check)."""
        cls._threads[:] = [thread for thread in cls._threads if thread.is_alive()]
        return [thread.name for thread in cls._threads]

    # --- the work's thread ----------------------------------------------------------------
    def _run(self) -> None:
        report = self._reported.emit
        try:
            while not self._quit.is_set():
                try:
                    value = next(self._work)
                except StopIteration as stop:
                    report("returned", stop.value)
                    return
                report("yielded", value)
            self._work.close()
            report("aborted", None)
        except Exception as error:  # reported to the GUI, never lost in the thread
            report("errored", error)
        finally:
            report("finished", None)

    # --- the GUI thread -------------------------------------------------------------------
    def _deliver(self, name: str, value: object) -> None:
        if name == "yielded":
            self.yielded.emit(value)
        elif name == "returned":
            self.returned.emit(value)
        elif name == "errored":
            self.errored.emit(value)
        elif name == "aborted":
            self.aborted.emit()
        else:
            self._finished = True
            try:
                self.finished.emit()
            finally:
                Worker._unfinished.discard(self)


Slot = Callable[..., object]


class WorkerGroup(QObject):
    """The workers one owner (the controller, a panel) has started: each started with its
    slots connected, forgotten once finished, and all stopped and joined at shutdown."""

    def __init__(self) -> None:
        super().__init__()
        self._workers: set[Worker] = set()

    def start(self, work: Work, name: str, *, yielded: Slot | None = None,
              returned: Slot | None = None, errored: Slot | None = None,
              aborted: Slot | None = None) -> Worker:
        worker = Worker(work, name)
        for signal, slot in ((worker.yielded, yielded), (worker.returned, returned),
                             (worker.errored, errored), (worker.aborted, aborted)):
            if slot is not None:
                signal.connect(slot)
        worker.finished.connect(self._forget)
        self._workers.add(worker)
        worker.start()
        return worker

    @property
    def count(self) -> int:
        """Workers not finished yet."""
        return len(self._workers)

    def _forget(self) -> None:
        sender = self.sender()
        if isinstance(sender, Worker):
            self._workers.discard(sender)

    def quit_all(self) -> None:
        """Ask every worker to stop at its next yield."""
        for worker in self._workers:
            worker.quit()

    def shutdown(self, timeout_s: float = JOIN_TIMEOUT_S, *, stop: bool = True) -> list[str]:
        """Wait for the workers, `timeout_s` in all, having asked them to stop (`stop`) or
        letting them finish; the names of those still running."""
        if stop:
            self.quit_all()
        deadline = time.monotonic() + timeout_s
        for worker in list(self._workers):
            if worker.join(max(0.0, deadline - time.monotonic())):
                self._workers.discard(worker)
        return sorted(worker.name for worker in self._workers)


class ReportingRobot:
    """A robot that tells the window where the arm is after each reading and move."""

    def __init__(self, robot: Robot, on_joints: Callable[[FloatArray], None]) -> None:
        self._robot = robot
        self._on_joints = on_joints
        self.name = robot.name

    def connect(self, timeout_s: float = 5.0) -> DeviceResult:
        return self._robot.connect(timeout_s)

    def joint_limits_rad(self) -> FloatArray:
        return self._robot.joint_limits_rad()

    def read_joints(self, timeout_s: float = 2.0) -> JointReading:
        reading = self._robot.read_joints(timeout_s)
        if reading.ok and reading.joints_rad is not None:
            self._on_joints(np.array(reading.joints_rad))
        return reading

    def move_to(self, joints_rad: FloatArray) -> MoveStatus:
        status = self._robot.move_to(joints_rad)
        status.add_callback(self._moved)
        return status

    def _moved(self, status: MoveStatus) -> None:
        if status.ok:
            self._on_joints(np.array(status.target_rad))

    def stop(self) -> DeviceResult:
        return self._robot.stop()

    def close(self) -> None:
        self._robot.close()


class ReportingCamera:
    """A camera that hands every grabbed frame to the window too."""

    def __init__(self, camera: Camera, on_frame: Callable[[np.ndarray], None]) -> None:
        self._camera = camera
        self._on_frame = on_frame
        self.name = camera.name
        self.last_image: np.ndarray | None = None

    def connect(self, timeout_s: float = 5.0) -> DeviceResult:
        return self._camera.connect(timeout_s)

    def settings(self) -> CameraSettings:
        return self._camera.settings()

    def apply_settings(self, settings: CameraSettings) -> DeviceResult:
        return self._camera.apply_settings(settings)

    def grab(self, timeout_s: float = 2.0) -> Frame:
        frame = self._camera.grab(timeout_s)
        if frame.ok and frame.image is not None:
            self.last_image = frame.image
            self._on_frame(frame.image)
        return frame

    def close(self) -> None:
        self._camera.close()


@dataclass(frozen=True)
class RunRequest:
    """A run for the worker: a new session from the set-up, plan and options, or
    `calibration` (a session already opened, to resume)."""

    setup: Setup
    plan: Plan
    options: SessionOptions
    session_folder: Path
    calibration: Calibration | None = None
    realtime_factor: float = 0.0


class RunWorker(QObject):
    """One run: take the pictures the session lacks, then solve. Emits every runner event,
    every frame with its overlay, the arm's joints, and the solve's outcome."""

    run_event = Signal(object)  # RunEvent
    frame = Signal(object)  # LiveFrame
    joints = Signal(object)  # joint angles, radians
    step_pictures = Signal(str, object, object)  # step id, image paths, {light: (x, y)}
    solved = Signal(object)  # CalibrationResult
    finished = Signal(object)  # RunResult

    def __init__(self, request: RunRequest, world: SimWorld, control: RunControl) -> None:
        super().__init__()
        self.request = request
        self.world = world
        self.control = control
        self.pause_after_step = False
        self._expected: dict[str, FloatArray] = {}
        self._camera: ReportingCamera | None = None
        self._last_frame_s = 0.0

    def run(self) -> None:
        request = self.request
        try:
            calibration = request.calibration or start(
                request.setup, request.plan, request.options, request.session_folder)
        except Exception as error:  # reported to the user, never lost in the thread
            self.finished.emit(RunResult(False, f"cannot open the session: {error}", {}))
            return
        try:
            outcome = run(calibration, world=self.world, on_event=self._on_event,
                          control=self.control, realtime_factor=request.realtime_factor,
                          wrap_devices=self._watch)
        except Exception as error:  # an unknown or broken driver: said, never lost
            self.finished.emit(RunResult(False, f"cannot run: {error}", {}))
            return
        if outcome.result is not None:
            self.solved.emit(outcome.result)
        self.finished.emit(outcome.run)

    def _watch(self, robot: Robot, camera: Camera) -> tuple[Robot, Camera]:
        self._camera = ReportingCamera(camera, self._frame_grabbed)
        return ReportingRobot(robot, self.joints.emit), self._camera

    def _frame_grabbed(self, image: np.ndarray) -> None:
        now = time.monotonic()
        if now - self._last_frame_s >= 1.0 / 30.0:  # the panel shows at most 30 frames/s
            self._last_frame_s = now
            self.frame.emit(LiveFrame(image, None, "", now))

    def _on_event(self, event: RunEvent) -> None:
        """Called on the run's thread, before the runner goes on: a pause asked for here
        holds the arm before the next picture."""
        if event.kind == "step_started":
            self._expected = dict(event.data.get("expected") or {})
        if event.kind == "picture" and self._camera is not None and \
                self._camera.last_image is not None:
            image = self._camera.last_image
            size = (image.shape[1], image.shape[0])
            overlay = picture_overlay(detect_spots(image), event.data.get("matched"),
                                      self._expected, size)
            self.frame.emit(LiveFrame(image, overlay, event.step_id, time.monotonic()))
            matched = event.data.get("matched") or {}
            self.step_pictures.emit(event.step_id, list(event.data.get("images", ())),
                                    {k: (float(s.x), float(s.y))
                                     for k, s in matched.items()})
        if event.kind == "step_finished" and self.pause_after_step:
            self.pause_after_step = False
            self.control.pause()
        self.run_event.emit(event)


class CameraFeed(QThread):
    """The live picture while no run holds the camera: grabs, detects and averages the
    last `frames` detections, at most `rate_hz` times a second."""

    frame = Signal(object)  # LiveFrame
    failed = Signal(str)  # why there is no live picture

    def __init__(self, world: SimWorld, nominal: RobotModel, rig: Rig,
                 rate_hz: float = 15.0, camera_driver: str = "sim") -> None:
        super().__init__()
        self.world = world
        self.camera_driver = camera_driver
        self.nominal = nominal
        self.rig = rig
        self.rate_hz = rate_hz
        self.frames = 1
        self._exposure_ms: float | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()

    def set_exposure_ms(self, exposure_ms: float) -> None:
        with self._lock:
            self._exposure_ms = exposure_ms

    def stop(self) -> None:
        self._stop.set()
        self.wait(5000)

    def run(self) -> None:
        try:
            camera = open_device("camera", DriverSpec.parse(self.camera_driver), self.world)
        except Exception as error:  # an unusable driver: said, and no live picture
            self.failed.emit(f"no live picture from {self.camera_driver}: {error}")
            return
        connected = camera.connect()
        if not connected.ok:
            self.failed.emit(f"no live picture from {self.camera_driver}: {connected.reason}")
            return
        recent: list[Any] = []
        try:
            while not self._stop.is_set():
                began = time.monotonic()
                with self._lock:
                    exposure, self._exposure_ms = self._exposure_ms, None
                if exposure is not None:
                    camera.apply_settings(CameraSettings(exposure_ms=exposure))
                grabbed = camera.grab()
                if grabbed.ok and grabbed.image is not None:
                    detection = detect_spots(grabbed.image)
                    recent = ([*recent, detection])[-max(self.frames, 1):]
                    averaged = average_detections(recent)
                    size = (grabbed.image.shape[1], grabbed.image.shape[0])
                    expected = expected_pixels(self.nominal, self.rig, self.world.readings())
                    labels, _ = label_by_shift(list(averaged.targets), expected, size)
                    overlay = picture_overlay(detection, labels, expected, size)
                    self.frame.emit(LiveFrame(grabbed.image, overlay, "", began))
                self._stop.wait(max(0.0, 1.0 / self.rate_hz - (time.monotonic() - began)))
        finally:
            camera.close()

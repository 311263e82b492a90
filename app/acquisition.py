"""The device work of the window as Qt-free generators for app.worker.Worker: the calibration
run (the service's run, its callbacks turned into yields) and the live picture while no run
holds the camera. Both hold `camera_lock` while they use the camera, so a run starts only
once the live picture has let go of it, without the GUI thread waiting for that."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Generator
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np

from app.state import LiveFrame
from app.tasks import Report, reports_of
from armcal.acquisition.device_interfaces import (
    Camera,
    CameraSettings,
    DeviceResult,
    Frame,
    JointReading,
    MoveStatus,
    Robot,
)
from armcal.acquisition.labelling import label_by_pattern
from armcal.acquisition.runner import RunControl, RunEvent, RunResult
from armcal.base.errors import InputError
from armcal.base.transforms import FloatArray
from armcal.imaging.detection import DetectionResult, average_detections, detect_spots
from armcal.model.rig import Rig
from armcal.model.robot import RobotModel
from armcal.procedure.plan import Plan
from armcal.service import (
    Calibration,
    CalibrationRun,
    DriverSpec,
    SessionOptions,
    Setup,
    make_world,
    open_device,
    resume,
    run,
    start,
)
from armcal.sim.simulation import SimWorld
from armcal.views.overlay import expected_pixels, picture_overlay

CAMERA_RELEASE_TIMEOUT_S: Final = 10.0  # the live picture lets go within one grab
RUN_FRAME_INTERVAL_S: Final = 1.0 / 30.0  # the camera panel shows at most 30 frames/s
FEED_RATE_HZ: Final = 15.0


class DeviceBusyError(InputError):
    """A device another piece of work still holds."""


class SessionOpenError(InputError):
    """A session that cannot be created or resumed; the message says which and why."""


class FeedError(InputError):
    """No live picture; the message says from which driver and why."""


# --- the devices, watched ------------------------------------------------------------------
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


# --- the calibration run ---------------------------------------------------------------------
class SteppedRunControl(RunControl):
    """The runner's pause, resume and abort, and the Step button: go on, and hold the arm
    again once the step in hand is finished."""

    def __init__(self) -> None:
        super().__init__()
        self._hold_after_step = threading.Event()

    def step(self) -> None:
        self._hold_after_step.set()
        self.resume()

    def step_finished(self) -> None:
        """Called on the run's thread before the runner goes on: a hold asked for by `step`
        holds the arm before the next picture."""
        if self._hold_after_step.is_set():
            self._hold_after_step.clear()
            self.pause()


@dataclass(frozen=True)
class NewRun:
    """A run of a new session from the set-up, plan and options, over `world`."""

    setup: Setup
    plan: Plan
    options: SessionOptions
    folder: Path
    world: SimWorld | None


@dataclass(frozen=True)
class ResumedRun:
    """A recorded session, to take the pictures it lacks with these drivers and method;
    `truth` is the simulated arm for a session that recorded none."""

    folder: Path
    robot_driver: str
    camera_driver: str
    method: str
    truth: RobotModel


RunRequest = NewRun | ResumedRun


@dataclass(frozen=True)
class SessionResumed:
    """A resumed session is open: its set-up, plan and truth, its finished steps and the
    simulated rig it runs over."""

    calibration: Calibration
    truth: RobotModel
    completed_steps: frozenset[str]
    world: SimWorld


@dataclass(frozen=True)
class JointsMoved:
    joints_rad: FloatArray


@dataclass(frozen=True)
class StepPictures:
    """A picture was taken: its saved images and each light's measured position (px)."""

    step_id: str
    images: tuple[str, ...]
    measured: dict[str, tuple[float, float]]


RunProgress = SessionResumed | RunEvent | LiveFrame | JointsMoved | StepPictures


class _RunWatch:
    """The run's callbacks, on the run's threads: runner events, frames and joints, reported
    as RunProgress items."""

    def __init__(self, control: SteppedRunControl, report: Report[RunProgress]) -> None:
        self.control = control
        self.report = report
        self._expected: dict[str, FloatArray] = {}
        self._camera: ReportingCamera | None = None
        self._last_frame_s = 0.0

    def wrap(self, robot: Robot, camera: Camera) -> tuple[Robot, Camera]:
        self._camera = ReportingCamera(camera, self._frame_grabbed)
        return ReportingRobot(robot, lambda joints: self.report(JointsMoved(joints))), \
            self._camera

    def _frame_grabbed(self, image: np.ndarray) -> None:
        now = time.monotonic()
        if now - self._last_frame_s >= RUN_FRAME_INTERVAL_S:
            self._last_frame_s = now
            self.report(LiveFrame(image, None, "", now))

    def on_event(self, event: RunEvent) -> None:
        if event.kind == "step_started":
            self._expected = dict(event.data.get("expected") or {})
        if event.kind == "picture" and self._camera is not None and \
                self._camera.last_image is not None:
            image = self._camera.last_image
            size = (image.shape[1], image.shape[0])
            matched = event.data.get("matched") or {}
            overlay = picture_overlay(detect_spots(image), event.data.get("matched"),
                                      self._expected, size)
            self.report(LiveFrame(image, overlay, event.step_id, time.monotonic()))
            self.report(StepPictures(event.step_id, tuple(event.data.get("images", ())),
                                     {k: (float(s.x), float(s.y)) for k, s in matched.items()}))
        if event.kind == "step_finished":
            self.control.step_finished()
        self.report(event)


def calibration_run(request: RunRequest, control: SteppedRunControl,
                    camera_lock: threading.Lock, *, realtime_factor: float = 0.0,
                    ) -> Generator[RunProgress, None, CalibrationRun]:
    """Open the session (a new one, or resume a recorded one: SessionResumed first), take
    the pictures it lacks, then solve. Yields every runner event, frame (with its overlay
    after each picture), the arm's joints and each picture's measurements. A run that
    cannot start on its devices is a failed CalibrationRun; closing the generator aborts
    the run (the runner leaves the robot stopped)."""
    world: SimWorld | None
    if isinstance(request, NewRun):
        calibration, world = _opened(request), request.world
    else:
        calibration, truth, world = _resumed(request)
        yield SessionResumed(calibration, truth,
                             frozenset(calibration.session.completed_steps(strict=False)), world)
    if not camera_lock.acquire(timeout=CAMERA_RELEASE_TIMEOUT_S):
        raise DeviceBusyError(f"the camera is still held by the live picture after "
                              f"{CAMERA_RELEASE_TIMEOUT_S:.0f} s; try the run again")
    try:
        def acquire_and_solve(report: Report[RunProgress]) -> CalibrationRun:
            watch = _RunWatch(control, report)
            try:
                return run(calibration, world=world, on_event=watch.on_event, control=control,
                           realtime_factor=realtime_factor, wrap_devices=watch.wrap)
            except Exception as error:  # an unknown or broken driver: said, as a failed run
                return CalibrationRun(RunResult(False, f"cannot run: {error}", {}), None)

        return (yield from reports_of(acquire_and_solve, name="run", on_close=control.abort))
    finally:
        camera_lock.release()


def _opened(request: NewRun) -> Calibration:
    try:
        return start(request.setup, request.plan, request.options, request.folder)
    except (InputError, OSError) as error:
        raise SessionOpenError(f"cannot open the session {request.folder}: {error}") from error


def _resumed(request: ResumedRun) -> tuple[Calibration, RobotModel, SimWorld]:
    """The recorded session, the simulated arm's truth and the simulated rig it runs over."""
    try:
        calibration = resume(request.folder, robot_driver=request.robot_driver,
                             camera_driver=request.camera_driver, method=request.method)
    except (InputError, OSError) as error:
        raise SessionOpenError(f"cannot resume the session {request.folder}: {error}") \
            from error
    options = calibration.options
    truth = options.truth or request.truth
    world = make_world(truth, calibration.setup.rig, options.seed,
                       backlash_deg=options.backlash_deg, steps_per_deg=options.steps_per_deg)
    return calibration, truth, world


# --- the live picture ---------------------------------------------------------------------
class FeedSettings:
    """What the camera panel sets for the live picture; kept across restarts of the feed and
    read on its thread."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._exposure_ms: float | None = None  # None: the camera's own
        self._frames = 1

    @property
    def exposure_ms(self) -> float | None:
        with self._lock:
            return self._exposure_ms

    def set_exposure_ms(self, exposure_ms: float) -> None:
        with self._lock:
            self._exposure_ms = exposure_ms

    @property
    def frames(self) -> int:
        """Detections averaged for the centroids."""
        with self._lock:
            return self._frames

    def set_frames(self, frames: int) -> None:
        with self._lock:
            self._frames = max(1, int(frames))


def camera_feed(world: SimWorld, nominal: RobotModel, rig: Rig, camera_driver: str,
                settings: FeedSettings, camera_lock: threading.Lock, *,
                rate_hz: float = FEED_RATE_HZ) -> Generator[LiveFrame, None, None]:
    """The live picture until closed: grab, detect, average the last `settings.frames`
    detections and label the lights, at most `rate_hz` times a second."""
    if not camera_lock.acquire(timeout=CAMERA_RELEASE_TIMEOUT_S):
        raise FeedError(f"no live picture from {camera_driver}: the camera is still in use")
    try:
        try:
            camera = open_device("camera", DriverSpec.parse(camera_driver), world)
        except Exception as error:  # an unusable driver: said, and no live picture
            raise FeedError(f"no live picture from {camera_driver}: {error}") from error
        try:
            connected = camera.connect()
            if not connected.ok:
                raise FeedError(f"no live picture from {camera_driver}: {connected.reason}")
            recent: list[DetectionResult] = []
            applied_exposure_ms: float | None = None
            while True:
                began = time.monotonic()
                exposure = settings.exposure_ms
                if exposure is not None and exposure != applied_exposure_ms:
                    camera.apply_settings(CameraSettings(exposure_ms=exposure))
                    applied_exposure_ms = exposure
                grabbed = camera.grab()
                frame = None
                if grabbed.ok and grabbed.image is not None:
                    recent = [*recent, detect_spots(grabbed.image)][-settings.frames:]
                    frame = _live_frame(grabbed.image, recent, world, nominal, rig, began)
                time.sleep(max(0.0, 1.0 / rate_hz - (time.monotonic() - began)))
                if frame is not None:
                    yield frame
        finally:
            camera.close()
    finally:
        camera_lock.release()


def _live_frame(image: np.ndarray, recent: list[DetectionResult], world: SimWorld,
                nominal: RobotModel, rig: Rig, time_s: float) -> LiveFrame:
    averaged = average_detections(recent)
    size = (image.shape[1], image.shape[0])
    expected = expected_pixels(nominal, rig, world.readings())
    labels, _ = label_by_pattern(list(averaged.targets), expected, size)
    return LiveFrame(image, picture_overlay(recent[-1], labels, expected, size), "", time_s)


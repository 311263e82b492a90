"""A camera through OpenCV's VideoCapture: a device index ("0"), a device path, a stream URL or
an image sequence ("pictures/frame_%03d.png").

Measurement needs fixed settings: exposure, gain, white balance and focus are set to manual
values at connect and read back; a setting that did not stick is kept as a warning (a webcam
that ignores manual exposure makes the light spots change brightness between pictures).
Cameras queue a few frames: after a pause (the arm moving) the stale frames are discarded so
that the picture shows the arm where it now stands."""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Final

import cv2
import numpy as np

from devices.cameras.base import NOT_CONNECTED, CameraBase
from devices.protocols import CameraSettings, DeviceResult, Frame

STALE_FRAMES: Final = 3
PAUSE_S: Final = 0.2  # a gap between grabs longer than this: flush the queue first
SETTING_TOLERANCE: Final = 0.05  # relative difference accepted when reading a setting back


def default_backend() -> int:
    """The capture backend of this operating system's cameras."""
    if sys.platform.startswith("linux"):
        return int(cv2.CAP_V4L2)
    if sys.platform == "win32":
        return int(cv2.CAP_MSMF)
    if sys.platform == "darwin":
        return int(cv2.CAP_AVFOUNDATION)
    return int(cv2.CAP_ANY)


@dataclass(frozen=True)
class CameraDevice:
    index: int
    width_px: int
    height_px: int


def list_devices(max_index: int = 8, backend: int | None = None) -> list[CameraDevice]:
    """The camera indices that open, with their default picture size."""
    found = []
    for index in range(max_index):
        capture = cv2.VideoCapture(index, default_backend() if backend is None else backend)
        try:
            if capture.isOpened():
                found.append(CameraDevice(index, int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)),
                                          int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT))))
        finally:
            capture.release()
    return found


class OpenCvCamera(CameraBase):
    def __init__(self, address: str = "0", *, exposure_ms: float = 10.0, gain_db: float = 0.0,
                 white_balance_k: float | None = 4500.0, focus: float | None = 0.0,
                 backend: int | None = None, grey: bool = True, name: str = "",
                 **_: Any) -> None:
        super().__init__(name or f"OpenCV camera {address}",
                         CameraSettings(exposure_ms=exposure_ms, gain_db=gain_db))
        self.address = address
        self.backend = backend
        self.grey = grey
        self.requested = {"exposure_ms": exposure_ms, "gain_db": gain_db,
                          "white_balance_k": white_balance_k, "focus": focus}
        self._capture: cv2.VideoCapture | None = None
        # The clock that times the pause between grabs, set here and not as a driver option
        # (`armcal devices` lists those for users): a test gives a fake one.
        self.clock: Callable[[], float] = time.monotonic
        self._last_grab_s = -math.inf

    def _source(self) -> tuple[Any, int]:
        if self.address.isdigit():
            return int(self.address), default_backend() if self.backend is None else self.backend
        if "%" in self.address:
            return self.address, int(cv2.CAP_IMAGES)
        return self.address, int(cv2.CAP_ANY) if self.backend is None else self.backend

    def connect(self, timeout_s: float = 5.0) -> DeviceResult:
        if self._capture is not None and self._capture.isOpened():
            return DeviceResult.success()
        source, backend = self._source()
        capture = cv2.VideoCapture(source, backend)
        if not capture.isOpened():
            capture.release()
            return DeviceResult.failure(f"cannot open camera {self.address!r}; "
                                        "`armcal devices` lists the cameras found")
        self._capture = capture
        self.apply_settings(self._settings)
        return DeviceResult.success()

    def _set(self, prop: int, value: float, what: str, unit: str = "") -> None:
        """Set one property and read it back; what did not stick becomes a warning."""
        assert self._capture is not None
        accepted = self._capture.set(prop, value)
        self._check_read_back(what, value, self._capture.get(prop), rel_tol=SETTING_TOLERANCE,
                              unit=unit, consequence="pictures may vary in brightness",
                              accepted=accepted)

    def _apply_to_device(self, settings: CameraSettings) -> None:
        if self._capture is None:
            return
        # Manual exposure: V4L2 takes 1 for manual, DirectShow 0.25; both are tried.
        self._capture.set(cv2.CAP_PROP_AUTO_EXPOSURE, 1)
        self._set(cv2.CAP_PROP_EXPOSURE, settings.exposure_ms, "exposure", " ms")
        self._set(cv2.CAP_PROP_GAIN, settings.gain_db, "gain", " dB")
        if self.requested["white_balance_k"] is not None:
            self._capture.set(cv2.CAP_PROP_AUTO_WB, 0)
            self._set(cv2.CAP_PROP_WB_TEMPERATURE, float(self.requested["white_balance_k"]),
                      "white balance", " K")
        if self.requested["focus"] is not None:
            self._capture.set(cv2.CAP_PROP_AUTOFOCUS, 0)
            self._set(cv2.CAP_PROP_FOCUS, float(self.requested["focus"]), "focus")

    def grab(self, timeout_s: float = 2.0) -> Frame:
        now = self.clock()
        if self._capture is None:
            return self._no_frame(now, NOT_CONNECTED)
        if now - self._last_grab_s > PAUSE_S:
            for _ in range(STALE_FRAMES):
                self._capture.grab()
        ok, image = self._capture.read()
        self._last_grab_s = self.clock()
        if not ok or image is None:
            return self._no_frame(now, f"no frame from camera {self.address!r}: "
                                       "unplugged or busy?")
        if self.grey and image.ndim == 3:
            image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        return self._frame(np.ascontiguousarray(image), now)

    def close(self) -> None:
        if self._capture is not None:
            self._capture.release()
            self._capture = None

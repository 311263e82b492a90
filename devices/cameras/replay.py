"""A camera that replays pictures from a folder in name order: a recorded session's images
(`<step id>_<frame>.png`) or any folder of PNG/TIFF pictures, e.g. to re-run the detection
and labelling of a session, or to calibrate from pictures taken by another program."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Final

import cv2

from devices.cameras.base import NOT_CONNECTED, CameraBase
from devices.protocols import CameraSettings, DeviceResult, Frame

SUFFIXES: Final = (".png", ".tif", ".tiff", ".bmp")


class ReplayCamera(CameraBase):
    def __init__(self, address: str, *, loop: bool = False, name: str = "",
                 **_: Any) -> None:
        folder = Path(address)
        super().__init__(name or f"replay of {folder}", CameraSettings(exposure_ms=0.0))
        self.folder = folder
        self.loop = loop
        self._files: list[Path] = []
        self._next = 0

    def connect(self, timeout_s: float = 5.0) -> DeviceResult:
        if not self.folder.is_dir():
            return DeviceResult.failure(f"{self.folder} is not a folder of pictures")
        images = self.folder / "images"
        root = images if images.is_dir() else self.folder
        self._files = sorted(p for p in root.iterdir() if p.suffix.lower() in SUFFIXES)
        if not self._files:
            return DeviceResult.failure(f"no pictures ({', '.join(SUFFIXES)}) in {root}")
        self._next = 0
        return DeviceResult.success()

    def apply_settings(self, settings: CameraSettings) -> DeviceResult:
        return DeviceResult.failure("a replayed picture cannot change its exposure")

    def grab(self, timeout_s: float = 2.0) -> Frame:
        now = time.monotonic()
        if not self._files:
            return self._no_frame(now, NOT_CONNECTED)
        if self._next >= len(self._files):
            if not self.loop:
                return self._no_frame(now, f"all {len(self._files)} pictures of {self.folder} "
                                           "replayed")
            self._next = 0
        path = self._files[self._next]
        self._next += 1
        image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if image is None:
            return self._no_frame(now, f"cannot read picture {path}")
        if image.ndim == 3:
            image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        return self._frame(image, now)

    def close(self) -> None:
        self._files = []

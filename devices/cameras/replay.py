"""A camera that replays pictures from a folder in name order: a recorded session's images
(`<step id>_<frame>.png`) or any folder of PNG/TIFF pictures, e.g. to re-run the detection
and labelling of a session, or to calibrate from pictures taken by another program."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Final

import cv2

from devices.protocols import CameraSettings, DeviceResult, Frame

SUFFIXES: Final = (".png", ".tif", ".tiff", ".bmp")


class ReplayCamera:
    def __init__(self, address: str, *, loop: bool = False, name: str = "",
                 **_: Any) -> None:
        self.folder = Path(address)
        self.loop = loop
        self.name = name or f"replay of {self.folder}"
        self._files: list[Path] = []
        self._next = 0
        self._settings = CameraSettings(exposure_ms=0.0)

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

    def settings(self) -> CameraSettings:
        return self._settings

    def apply_settings(self, settings: CameraSettings) -> DeviceResult:
        return DeviceResult.failure("a replayed picture cannot change its exposure")

    def grab(self, timeout_s: float = 2.0) -> Frame:
        now = time.monotonic()
        if not self._files:
            return Frame(None, now, self._settings, False, "camera not connected: connect it")
        if self._next >= len(self._files):
            if not self.loop:
                return Frame(None, now, self._settings, False,
                             f"all {len(self._files)} pictures of {self.folder} replayed")
            self._next = 0
        path = self._files[self._next]
        self._next += 1
        image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if image is None:
            return Frame(None, now, self._settings, False, f"cannot read picture {path}")
        if image.ndim == 3:
            image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        return Frame(image, now, self._settings)

    def close(self) -> None:
        self._files = []

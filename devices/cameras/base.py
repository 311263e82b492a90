"""The settings logic every camera driver shares (OpenCV, GenICam, replay, simulated): the
settings it was last given are what `settings()` reads back; new ones are checked before they
are kept and then applied to the device if it is open (a driver applies them again when it
connects); a setting the device did not take, or reads back otherwise, is kept as a warning."""

from __future__ import annotations

import math
from typing import Final

import numpy as np

from devices.checks import exposure_problem
from devices.protocols import CameraSettings, DeviceResult, Frame

NOT_CONNECTED: Final = "camera not connected: connect it"


class CameraBase:
    """A camera driver's settings and frames; the driver opens the device, grabs, and sets an
    open device in `_apply_to_device`."""

    def __init__(self, name: str, settings: CameraSettings) -> None:
        self.name = name
        self.warnings: list[str] = []
        self._settings = settings

    def settings(self) -> CameraSettings:
        return self._settings

    def apply_settings(self, settings: CameraSettings) -> DeviceResult:
        problem = exposure_problem(settings)
        if problem:
            return DeviceResult.failure(problem)
        self._settings = settings
        self._apply_to_device(settings)
        return DeviceResult.success()

    def _apply_to_device(self, settings: CameraSettings) -> None:
        """Set `settings` on the device if it is open (nothing to set on a rendered camera)."""

    def _check_read_back(self, what: str, asked: float, reads: float, *, rel_tol: float,
                         unit: str = "", consequence: str = "", accepted: bool = True) -> None:
        """Warn when the device refused a setting or reads back another value than asked."""
        if accepted and math.isclose(reads, asked, rel_tol=rel_tol, abs_tol=1e-6):
            return
        warning = (f"{self.name}: {what} did not stick (asked {asked:g}{unit}, "
                   f"reads {reads:g}{unit})")
        self.warnings.append(f"{warning}; {consequence}" if consequence else warning)

    def _frame(self, image: np.ndarray, timestamp_s: float) -> Frame:
        return Frame(image, timestamp_s, self._settings)

    def _no_frame(self, timestamp_s: float, reason: str) -> Frame:
        return Frame(None, timestamp_s, self._settings, False, reason)

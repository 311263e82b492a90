"""A GenICam (GigE Vision / USB3 Vision) machine-vision camera through `harvesters` and the
vendor's GenTL producer (.cti file). Optional: `pip install armcal[genicam]`.

address: the producer file; options: `device` (index in the producer's list, or the serial
number). Exposure (ExposureTime, microseconds on the wire) and gain are set and read back;
auto exposure and auto gain are switched off."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from devices.checks import exposure_problem
from devices.protocols import CameraSettings, DeviceResult, Frame


class GenicamCamera:
    def __init__(self, address: str, *, device: int | str = 0, exposure_ms: float = 10.0,
                 gain_db: float = 0.0, name: str = "", **_: Any) -> None:
        self.producer = address
        self.device = device
        self.name = name or f"GenICam camera {device}"
        self.warnings: list[str] = []
        self._settings = CameraSettings(exposure_ms=exposure_ms, gain_db=gain_db)
        self._harvester: Any = None
        self._acquirer: Any = None

    def connect(self, timeout_s: float = 5.0) -> DeviceResult:
        try:
            from harvesters.core import Harvester
        except ImportError:
            return DeviceResult.failure("the GenICam driver needs harvesters: "
                                        "pip install 'armcal[genicam]'")
        try:
            harvester = Harvester()
            harvester.add_file(self.producer, check_existence=True)
            harvester.update()
            selector = ({"serial_number": self.device} if isinstance(self.device, str)
                        else {"list_index": int(self.device)})
            acquirer = harvester.create(selector)
        except Exception as error:  # the producer's own errors, named for the user
            return DeviceResult.failure(f"cannot open GenICam device {self.device!r} with "
                                        f"{self.producer}: {type(error).__name__}: {error}")
        self._harvester, self._acquirer = harvester, acquirer
        nodes = acquirer.remote_device.node_map
        for node, value in (("ExposureAuto", "Off"), ("GainAuto", "Off")):
            if hasattr(nodes, node):
                getattr(nodes, node).value = value
        self.apply_settings(self._settings)
        acquirer.start()
        return DeviceResult.success()

    def settings(self) -> CameraSettings:
        return self._settings

    def apply_settings(self, settings: CameraSettings) -> DeviceResult:
        problem = exposure_problem(settings)
        if problem:
            return DeviceResult.failure(problem)
        self._settings = settings
        if self._acquirer is None:
            return DeviceResult.success()
        nodes = self._acquirer.remote_device.node_map
        for node, value in (("ExposureTime", settings.exposure_ms * 1000.0),
                            ("Gain", settings.gain_db)):
            if not hasattr(nodes, node):
                self.warnings.append(f"{self.name}: no {node} setting")
                continue
            getattr(nodes, node).value = value
            back = float(getattr(nodes, node).value)
            if not math.isclose(back, value, rel_tol=0.02, abs_tol=1e-6):
                self.warnings.append(f"{self.name}: {node} did not stick (asked {value:g}, "
                                     f"reads {back:g})")
        return DeviceResult.success()

    def grab(self, timeout_s: float = 2.0) -> Frame:
        now = time.monotonic()
        if self._acquirer is None:
            return Frame(None, now, self._settings, False, "camera not connected: connect it")
        try:
            with self._acquirer.fetch(timeout=timeout_s) as buffer:
                component = buffer.payload.components[0]
                image = np.array(component.data, copy=True).reshape(component.height,
                                                                   component.width)
        except Exception as error:  # a timeout or a lost device, named for the user
            return Frame(None, now, self._settings, False,
                         f"no frame from {self.name}: {type(error).__name__}: {error}")
        return Frame(image, now, self._settings)

    def close(self) -> None:
        if self._acquirer is not None:
            self._acquirer.stop()
            self._acquirer.destroy()
            self._acquirer = None
        if self._harvester is not None:
            self._harvester.reset()
            self._harvester = None

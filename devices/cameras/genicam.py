"""A GenICam (GigE Vision / USB3 Vision) machine-vision camera through `harvesters` and the
vendor's GenTL producer (.cti file). Optional: `pip install armcal[genicam]`.

address: the producer file; options: `device` (index in the producer's list, or the serial
number). Exposure (ExposureTime, microseconds on the wire) and gain are set and read back;
auto exposure and auto gain are switched off."""

from __future__ import annotations

import time
from typing import Any, Final

import numpy as np

from devices.cameras.base import NOT_CONNECTED, CameraBase
from devices.protocols import CameraSettings, DeviceResult, Frame

SETTING_TOLERANCE: Final = 0.02  # relative difference accepted when reading a setting back


class GenicamCamera(CameraBase):
    def __init__(self, address: str, *, device: int | str = 0, exposure_ms: float = 10.0,
                 gain_db: float = 0.0, name: str = "", **_: Any) -> None:
        super().__init__(name or f"GenICam camera {device}",
                         CameraSettings(exposure_ms=exposure_ms, gain_db=gain_db))
        self.producer = address
        self.device = device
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

    def _apply_to_device(self, settings: CameraSettings) -> None:
        if self._acquirer is None:
            return
        nodes = self._acquirer.remote_device.node_map
        for node, value in (("ExposureTime", settings.exposure_ms * 1000.0),
                            ("Gain", settings.gain_db)):
            if not hasattr(nodes, node):
                self.warnings.append(f"{self.name}: no {node} setting")
                continue
            getattr(nodes, node).value = value
            self._check_read_back(node, value, float(getattr(nodes, node).value),
                                  rel_tol=SETTING_TOLERANCE)

    def grab(self, timeout_s: float = 2.0) -> Frame:
        now = time.monotonic()
        if self._acquirer is None:
            return self._no_frame(now, NOT_CONNECTED)
        try:
            with self._acquirer.fetch(timeout=timeout_s) as buffer:
                component = buffer.payload.components[0]
                image = np.array(component.data, copy=True).reshape(component.height,
                                                                   component.width)
        except Exception as error:  # a timeout or a lost device, named for the user
            return self._no_frame(now, f"no frame from {self.name}: "
                                       f"{type(error).__name__}: {error}")
        return self._frame(image, now)

    def close(self) -> None:
        if self._acquirer is not None:
            self._acquirer.stop()
            self._acquirer.destroy()
            self._acquirer = None
        if self._harvester is not None:
            self._harvester.reset()
            self._harvester = None

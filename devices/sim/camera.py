"""The simulated camera: a `Camera` that renders what the true arm's camera sees."""

from __future__ import annotations

from armcal.sim.simulation import SimWorld, simulated_picture
from devices.checks import exposure_problem
from devices.protocols import CameraSettings, DeviceResult, Frame


class SimCamera:
    def __init__(self, world: SimWorld, *, noise: bool = True,
                 name: str = "simulated camera") -> None:
        self.name = name
        self.world = world
        self.noise = noise
        self._settings = CameraSettings(exposure_ms=world.camera.sensor.exposure_ms)
        self._connected = False

    def connect(self, timeout_s: float = 5.0) -> DeviceResult:
        self._connected = True
        return DeviceResult.success()

    def settings(self) -> CameraSettings:
        return self._settings

    def apply_settings(self, settings: CameraSettings) -> DeviceResult:
        problem = exposure_problem(settings)
        if problem:
            return DeviceResult.failure(problem)
        self._settings = settings
        return DeviceResult.success()

    def grab(self, timeout_s: float = 2.0) -> Frame:
        now = self.world.time_s
        if not self._connected:
            return Frame(None, now, self._settings, False, "camera not connected")
        if self.world.faults.drop_frames > 0:
            self.world.faults.drop_frames -= 1
            return Frame(None, now, self._settings, False,
                         "no frame within the timeout (dropped frame)")
        image = simulated_picture(self.world, exposure_ms=self._settings.exposure_ms,
                                  noise=self.noise)
        return Frame(image, self.world.time_s, self._settings)

    def close(self) -> None:
        self._connected = False

"""The simulated camera: a `Camera` that renders what the true arm's camera sees."""

from __future__ import annotations

from armcal.sim.simulation import SimWorld, simulated_picture
from devices.cameras.base import CameraBase
from devices.protocols import CameraSettings, DeviceResult, Frame


class SimCamera(CameraBase):
    """Its settings take effect in the next picture rendered: there is no device to set."""

    def __init__(self, world: SimWorld, *, noise: bool = True,
                 name: str = "simulated camera") -> None:
        super().__init__(name, CameraSettings(exposure_ms=world.camera.sensor.exposure_ms))
        self.world = world
        self.noise = noise
        self._connected = False

    def connect(self, timeout_s: float = 5.0) -> DeviceResult:
        self._connected = True
        return DeviceResult.success()

    def grab(self, timeout_s: float = 2.0) -> Frame:
        now = self.world.time_s
        if not self._connected:
            return self._no_frame(now, "camera not connected")
        if self.world.faults.drop_frames > 0:
            self.world.faults.drop_frames -= 1
            return self._no_frame(now, "no frame within the timeout (dropped frame)")
        image = simulated_picture(self.world, exposure_ms=self._settings.exposure_ms,
                                  noise=self.noise)
        return self._frame(image, self.world.time_s)

    def close(self) -> None:
        self._connected = False

"""The OpenCV camera driver through OpenCV's own capture (an image sequence stands in for a
device), and the replay camera over a folder of pictures."""

from __future__ import annotations

import re
from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from armcal.acquisition.registry import create
from armcal.imaging.detection import detect_spots
from armcal.model.presets import DEFAULT_ROBOT, camera_preset
from armcal.model.rig import Rig
from armcal.model.robot import RobotModel
from armcal.sim.simulation import SimWorld, simulated_picture
from devices.cameras.genicam import GenicamCamera
from devices.cameras.opencv import PAUSE_S, STALE_FRAMES, OpenCvCamera, list_devices
from devices.protocols import Camera, CameraSettings
from tests.devices.fake_clock import FakeClock


def _pictures(folder: Path, count: int) -> list[np.ndarray]:
    """Simulated pictures of the arm turning its body a little between frames."""
    world = SimWorld(RobotModel.load(DEFAULT_ROBOT), Rig.load(camera_preset("hd").rig_file), seed=0)
    pictures = []
    for index in range(count):
        world.command(np.radians([0.05 * index, 0, 0, 0, 0]))
        picture = simulated_picture(world, noise=False)
        picture = np.clip(np.rint(picture), 0, 255).astype(np.uint8)
        assert cv2.imwrite(str(folder / f"frame_{index:03d}.png"), picture)
        pictures.append(picture)
    return pictures


def test_opencv_camera_reads_through_videocapture(tmp_path: Path) -> None:
    pictures = _pictures(tmp_path, 2 * STALE_FRAMES + 4)
    camera = create("camera", "opencv", address=str(tmp_path / "frame_%03d.png"))
    assert isinstance(camera, Camera)
    clock = FakeClock()  # the pause between grabs is the test's, not the machine's speed
    camera.clock = clock
    assert camera.connect().ok
    # An image sequence has no exposure to set: each setting that did not stick is said.
    assert any(re.fullmatch(r"OpenCV camera .*: exposure did not stick \(asked 10 ms, reads "
                            r"\S+ ms\); pictures may vary in brightness", w)
               for w in camera.warnings)
    first = camera.grab()
    assert first.ok and first.image is not None
    # The first grab after a pause drops the frames queued meanwhile.
    assert np.array_equal(first.image, pictures[STALE_FRAMES])
    second = camera.grab()
    assert second.ok and np.array_equal(second.image, pictures[STALE_FRAMES + 1])
    spots = detect_spots(second.image)
    assert spots.ok and len(spots.spots) >= 3
    clock.advance(PAUSE_S * 1.5)  # the arm moved: stale frames go
    after_pause = camera.grab()
    assert after_pause.ok and np.array_equal(after_pause.image, pictures[2 * STALE_FRAMES + 2])
    assert camera.grab().ok  # the last picture
    gone = camera.grab()
    assert not gone.ok and "no frame" in gone.reason
    camera.close()


def test_opencv_camera_that_does_not_open_says_so(tmp_path: Path) -> None:
    result = OpenCvCamera(str(tmp_path / "missing_%03d.png")).connect()
    assert not result.ok and "armcal devices" in result.reason
    assert not OpenCvCamera("0").grab().ok


def test_device_listing_runs_without_cameras() -> None:
    assert isinstance(list_devices(max_index=2), list)


def test_replay_camera_serves_a_folder_in_order(tmp_path: Path) -> None:
    pictures = _pictures(tmp_path, 3)
    camera = create("camera", "replay", address=str(tmp_path))
    assert camera.connect().ok
    for picture in pictures:
        frame = camera.grab()
        assert frame.ok and np.array_equal(frame.image, picture)
    end = camera.grab()
    assert not end.ok and "all 3 pictures" in end.reason
    assert not camera.apply_settings(camera.settings()).ok


@pytest.mark.parametrize("folder", ["missing", "empty"])
def test_replay_camera_names_a_bad_folder(tmp_path: Path, folder: str) -> None:
    (tmp_path / "empty").mkdir()
    result = create("camera", "replay", address=str(tmp_path / folder)).connect()
    assert not result.ok and folder in result.reason


def test_genicam_without_harvesters_names_the_extra() -> None:
    camera = create("camera", "genicam", address="/opt/vendor/producer.cti")
    result = camera.connect()
    try:
        import harvesters  # noqa: F401
    except ImportError:
        assert not result.ok and "armcal[genicam]" in result.reason
    else:
        assert not result.ok and "producer.cti" in result.reason  # no such producer file


class _Node:
    """A GenICam node that reads back `factor` times the value it was set to."""

    def __init__(self, factor: float) -> None:
        self.factor = factor
        self._value = 0.0

    @property
    def value(self) -> float:
        return self._value * self.factor

    @value.setter
    def value(self, value: float) -> None:
        self._value = value


def test_genicam_settings_are_checked_set_and_read_back() -> None:
    camera = GenicamCamera("/opt/vendor/producer.cti")
    exposure = _Node(0.99)  # within the 2 % a camera's exposure steps may round to
    # An open device in place of harvesters' acquirer: it has no Gain node.
    camera._acquirer = SimpleNamespace(remote_device=SimpleNamespace(
        node_map=SimpleNamespace(ExposureTime=exposure)))
    assert camera.apply_settings(CameraSettings(exposure_ms=10.0, gain_db=3.0)).ok
    assert camera.settings() == CameraSettings(exposure_ms=10.0, gain_db=3.0)
    assert camera.warnings == ["GenICam camera 0: no Gain setting"]
    exposure.factor = 0.9
    assert camera.apply_settings(CameraSettings(exposure_ms=10.0)).ok
    assert camera.warnings[1:] == [
        "GenICam camera 0: ExposureTime did not stick (asked 10000, reads 9000)",
        "GenICam camera 0: no Gain setting"]
    refused = camera.apply_settings(CameraSettings(exposure_ms=0.0))
    assert not refused.ok and "positive number of ms" in refused.reason
    assert camera.settings().exposure_ms == 10.0  # the refused settings were not kept

"""Spot detection on rendered HD frames against OpenCV's SimpleBlobDetector.

1280 x 720 frames of the `hd` preset, 8 lights at known random subpixel positions, nominal
exposure, noise on. Targets: centroid RMS error at most 0.02 px (radial, i.e. the RMS of the
distance to the true centre) and a median time per frame of `detect_spots` at most 3 ms.
Prints both figures beside the baseline's (cv2.SimpleBlobDetector on the same frames) and
the ratios; it asserts nothing.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import TypeVar

import cv2
import numpy as np

from armcal.imaging.detection import detect_spots
from armcal.imaging.render import LightImage, nominal_flux_e_per_ms, render_frame
from armcal.model.camera import hd_camera

T = TypeVar("T")
FRAMES = 60
LIGHTS = 8
MARGIN_PX = 40
SEPARATION_PX = 30  # lights closer than a few blur widths merge into one spot
TARGET_RMS_PX = 0.02
TARGET_MS = 3.0


def _baseline_detector() -> cv2.SimpleBlobDetector:
    parameters = cv2.SimpleBlobDetector.Params()
    parameters.filterByColor = True
    parameters.blobColor = 255
    parameters.minThreshold = 10
    parameters.maxThreshold = 200
    parameters.thresholdStep = 10
    parameters.filterByArea = True
    parameters.minArea = 3
    parameters.maxArea = 2000
    parameters.filterByCircularity = False
    parameters.filterByInertia = False
    parameters.filterByConvexity = False
    return cv2.SimpleBlobDetector.create(parameters)


def _errors_px(found: np.ndarray, truth: np.ndarray) -> tuple[list[float], int]:
    """Distance of each true light to its nearest found position, and how many were missed
    (nothing within 2 px)."""
    if len(found) == 0:
        return [], len(truth)
    distances = np.linalg.norm(truth[:, None, :] - found[None, :, :], axis=2).min(axis=1)
    return distances[distances <= 2.0].tolist(), int(np.count_nonzero(distances > 2.0))


def _timed(work: Callable[[], T]) -> tuple[T, float]:
    start = time.perf_counter()
    result = work()
    return result, time.perf_counter() - start


def _positions(rng: np.random.Generator, width: int, height: int) -> np.ndarray:
    """LIGHTS random subpixel positions, SEPARATION_PX apart at least."""
    while True:
        truth = np.column_stack([rng.uniform(MARGIN_PX, width - MARGIN_PX, LIGHTS),
                                 rng.uniform(MARGIN_PX, height - MARGIN_PX, LIGHTS)])
        gaps = np.linalg.norm(truth[:, None, :] - truth[None, :, :], axis=2)
        if gaps[np.triu_indices(LIGHTS, 1)].min() >= SEPARATION_PX:
            return truth


def main() -> None:
    camera = hd_camera()
    flux = nominal_flux_e_per_ms(camera)
    rng = np.random.default_rng(2024)
    width, height = camera.intrinsics.width_px, camera.intrinsics.height_px
    baseline = _baseline_detector()
    ours_errors: list[float] = []
    base_errors: list[float] = []
    ours_times: list[float] = []
    base_times: list[float] = []
    ours_missed = base_missed = 0
    for _ in range(FRAMES):
        truth = _positions(rng, width, height)
        frame = render_frame(camera, [LightImage(x, y, flux) for x, y in truth], rng=rng)
        result, seconds = _timed(lambda: detect_spots(frame))  # noqa: B023 (called at once)
        ours_times.append(seconds)
        found = np.array([[s.x, s.y] for s in result.spots]).reshape(-1, 2)
        errors, missed = _errors_px(found, truth)
        ours_errors.extend(errors)
        ours_missed += missed
        keypoints, seconds = _timed(lambda: baseline.detect(frame))  # noqa: B023 (called at once)
        base_times.append(seconds)
        found = np.array([k.pt for k in keypoints]).reshape(-1, 2)
        errors, missed = _errors_px(found, truth)
        base_errors.extend(errors)
        base_missed += missed
    ours_rms = float(np.sqrt(np.mean(np.square(ours_errors))))
    base_rms = float(np.sqrt(np.mean(np.square(base_errors))))
    ours_ms = 1000 * statistics.median(ours_times)
    base_ms = 1000 * statistics.median(base_times)
    print(f"hd frames {width} x {height}, {LIGHTS} lights each, {FRAMES} frames, nominal "
          f"exposure {camera.sensor.exposure_ms:g} ms, noise on")
    print(f"{'':<28} {'detect_spots':>14} {'SimpleBlobDetector':>20} {'ratio':>8}")
    print(f"{'centroid RMS error (px)':<28} {ours_rms:>14.4f} {base_rms:>20.4f} "
          f"{base_rms / ours_rms:>7.1f}x  (target <= {TARGET_RMS_PX} px)")
    print(f"{'median time per frame (ms)':<28} {ours_ms:>14.2f} {base_ms:>20.2f} "
          f"{base_ms / ours_ms:>7.1f}x  (target <= {TARGET_MS} ms)")
    print(f"{'lights missed':<28} {ours_missed:>14d} {base_missed:>20d}")


if __name__ == "__main__":
    main()

"""The thesis camera's spots: the likelihood fit (armcal.imaging.binary_spots) against the thesis's
centroid of the high pixels averaged over ten frames, the baseline measured in the same run.

Pictures of ten rendered frames of one light at a random sub-pixel position, at the nominal
brightness (2.5 m) and at 84 % of it (the elbow-skew pose, 2.7 m). Prints, per brightness, the
RMS error in x and y of both and their ratio, and the time per picture of detection and
averaging (the baseline) and of the fit added to it. Target: the fit's RMS error at most 0.75
of the centroid's in x at 84 % (the dim spot the centroid measures worst). Asserts nothing.
"""

from __future__ import annotations

import time

import numpy as np

from armcal.imaging.binary_spots import refine_binary_spots
from armcal.imaging.detection import average_detections, detect_spots
from armcal.imaging.render import LightImage, nominal_flux_e_per_ms, render_frame
from armcal.model.camera import thesis_camera

PICTURES = 100
FRAMES = 10
TARGET_RATIO_X = 0.75


def main() -> None:
    camera = thesis_camera()
    rng = np.random.default_rng(2026)
    for brightness in (1.0, 0.84):
        flux = brightness * nominal_flux_e_per_ms(camera)
        centroid, fitted = [], []
        detect_s = fit_s = 0.0
        for _ in range(PICTURES):
            x, y = 256.0 + rng.random(), 128.0 + rng.random()
            frames = [render_frame(camera, [LightImage(x, y, flux)], rng=rng)
                      for _ in range(FRAMES)]
            start = time.perf_counter()
            averaged = average_detections([detect_spots(frame) for frame in frames])
            detect_s += time.perf_counter() - start
            start = time.perf_counter()
            refined = refine_binary_spots(camera, frames, averaged)
            fit_s += time.perf_counter() - start
            centroid.append((averaged.targets[0].x - x, averaged.targets[0].y - y))
            fitted.append((refined.targets[0].x - x, refined.targets[0].y - y))
        rms_centroid = np.sqrt(np.mean(np.square(centroid), axis=0))
        rms_fit = np.sqrt(np.mean(np.square(fitted), axis=0))
        ratio = rms_fit / rms_centroid
        print(f"brightness {brightness:.0%} of nominal, {PICTURES} pictures of {FRAMES} frames:")
        print(f"  centroid (baseline) RMS x {rms_centroid[0]:.3f} px, y {rms_centroid[1]:.3f} px")
        print(f"  likelihood fit      RMS x {rms_fit[0]:.3f} px, y {rms_fit[1]:.3f} px "
              f"(ratio x {ratio[0]:.2f}, y {ratio[1]:.2f})")
        print(f"  time per picture: detection {1000 * detect_s / PICTURES:.1f} ms, fit "
              f"{1000 * fit_s / PICTURES:.1f} ms more "
              f"({(detect_s + fit_s) / detect_s:.1f}x the baseline)")
        if brightness < 1.0:
            verdict = "met" if ratio[0] <= TARGET_RATIO_X else "NOT met"
            print(f"  target: x ratio at most {TARGET_RATIO_X} ({verdict})")


if __name__ == "__main__":
    main()

"""The likelihood fit of a binary camera's spots (armcal.imaging.binary_spots): its likelihood
against
the renderer's own frequencies, its errors against the thesis's centroid, honest sigmas."""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import replace

import numpy as np
import pytest

from armcal.imaging.binary_spots import (
    _Likelihood,
    fit_binary_spot,
    measure_picture,
    refine_binary_spots,
)
from armcal.imaging.detection import average_detections, detect_spots
from armcal.imaging.render import LightImage, nominal_flux_e_per_ms, render_frame
from armcal.model.camera import CameraModel, Intrinsics, hd_camera, thesis_camera


def _small_thesis_camera() -> CameraModel:
    """The thesis camera's sensor on a 24 x 24 grid, so that many frames render quickly."""
    camera = thesis_camera()
    k = camera.intrinsics
    return replace(camera, intrinsics=Intrinsics(24, 24, k.fx, k.fy, 11.5, 11.5))


@pytest.mark.slow
def test_the_likelihood_of_a_picture_is_the_renderers_frequency_of_it() -> None:
    # Independent of the fit's formula: the renderer draws shot, read and row-threshold noise
    # and fills the honeycomb; the likelihood integrates the row threshold by quadrature. The
    # commonest window patterns must come as often as the likelihood says.
    camera = _small_thesis_camera()
    rng = np.random.default_rng(5)
    flux = 0.84 * nominal_flux_e_per_ms(camera)
    light = [LightImage(11.3, 11.8, flux)]
    frames = [render_frame(camera, light, rng=rng) for _ in range(10_000)]
    likelihood = _Likelihood(camera, frames[:1], (11.3, 11.8), camera.sensor.exposure_ms)
    window = (slice(likelihood.y0, likelihood.y1 + 1), slice(likelihood.x0, likelihood.x1 + 1))
    cells = likelihood.cells
    counts = Counter(frame[window][cells].tobytes() for frame in frames)
    by_pattern = {frame[window][cells].tobytes(): frame for frame in frames}
    parameters = np.array([11.3, 11.8, math.log(flux * camera.sensor.exposure_ms)])
    for pattern, count in counts.most_common(3):
        one = _Likelihood(camera, [by_pattern[pattern]], (11.3, 11.8), camera.sensor.exposure_ms)
        predicted = math.exp(-one(parameters)) * len(frames)
        assert count >= 100  # enough for a 15 % comparison
        assert abs(count - predicted) < 4.0 * math.sqrt(predicted), (count, predicted)


def _errors(flux_scale: float, trials: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centroid and fit errors (px) and the fit's sigmas over random pixel phases."""
    camera = thesis_camera()
    rng = np.random.default_rng(seed)
    flux = flux_scale * nominal_flux_e_per_ms(camera)
    centroid, fitted, sigmas = [], [], []
    for _ in range(trials):
        x, y = 200.0 + rng.random(), 100.0 + rng.random()
        frames = [render_frame(camera, [LightImage(x, y, flux)], rng=rng) for _ in range(10)]
        averaged = average_detections([detect_spots(frame) for frame in frames])
        refined = refine_binary_spots(camera, frames, averaged)
        assert refined.reason == averaged.reason  # every fit trusted
        spot, fit = averaged.targets[0], refined.targets[0]
        centroid.append((spot.x - x, spot.y - y))
        fitted.append((fit.x - x, fit.y - y))
        sigmas.append((fit.sigma_x, fit.sigma_y))
    return np.array(centroid), np.array(fitted), np.array(sigmas)


@pytest.mark.slow
def test_the_fit_errs_less_than_the_centroid_of_a_dim_spot_and_says_how_much() -> None:
    # A spot at the elbow-skew pose's brightness (84 % of nominal, the camera 2.7 m away).
    # Measured (seed 1, 60 phases): centroid RMS 0.103 / 0.162 px (x / y), fit 0.062 / 0.130,
    # the fit's sigmas 0.061 / 0.123.
    centroid, fitted, sigmas = _errors(0.84, 60, seed=1)
    rms = lambda e: np.sqrt(np.mean(e ** 2, axis=0))  # noqa: E731
    assert rms(fitted)[0] < 0.75 * rms(centroid)[0]
    assert rms(fitted)[1] < rms(centroid)[1]
    assert np.all(np.abs(fitted.mean(axis=0)) < 0.05)
    # Honest sigmas: the RMS error over its predicted sigma near 1 (60 draws: +-10 % 1-sigma).
    ratio = rms(fitted) / np.sqrt(np.mean(sigmas ** 2, axis=0))
    assert np.all((ratio > 0.75) & (ratio < 1.3)), ratio


def test_grey_cameras_keep_the_weighted_centroid() -> None:
    camera = hd_camera()
    rng = np.random.default_rng(0)
    frames = [render_frame(camera, [LightImage(640.3, 360.2, nominal_flux_e_per_ms(camera))],
                           rng=rng) for _ in range(2)]
    averaged = average_detections([detect_spots(frame) for frame in frames])
    assert refine_binary_spots(camera, frames, averaged) == averaged
    assert measure_picture(camera, frames) == averaged
    with pytest.raises(ValueError, match="not binary"):
        fit_binary_spot(camera, frames, (640.3, 360.2))


def test_a_fit_that_cannot_be_made_keeps_the_centroid_and_says_why() -> None:
    camera = thesis_camera()
    frames = [render_frame(camera, [LightImage(200.4, 100.3, nominal_flux_e_per_ms(camera))],
                           rng=np.random.default_rng(2)) for _ in range(3)]
    averaged = average_detections([detect_spots(frame) for frame in frames])
    cropped = [frame[:100, :300] for frame in frames]
    refined = refine_binary_spots(camera, cropped, averaged)
    assert refined.targets == averaged.targets
    assert "kept its centroid" in refined.reason and "(100, 300)" in refined.reason
    assert not fit_binary_spot(camera, [], (200.4, 100.3)).ok


def test_the_likelihoods_gradient_is_its_finite_differences() -> None:
    camera = thesis_camera()
    rng = np.random.default_rng(3)
    flux = 0.84 * nominal_flux_e_per_ms(camera)
    frames = [render_frame(camera, [LightImage(200.3, 100.7, flux)], rng=rng) for _ in range(10)]
    likelihood = _Likelihood(camera, frames, (200.3, 100.7), camera.sensor.exposure_ms)
    for at in (np.array([200.3, 100.7, math.log(flux)]),
               np.array([200.7, 100.4, math.log(0.7 * flux)])):
        _, gradient = likelihood.value_and_gradient(at)
        steps = np.eye(3) * 1e-5
        differences = [(likelihood(at + h) - likelihood(at - h)) / 2e-5 for h in steps]
        np.testing.assert_allclose(gradient, differences, rtol=1e-6, atol=1e-5)


def test_two_lights_in_one_window_keep_their_centroids() -> None:
    camera = thesis_camera()
    flux = nominal_flux_e_per_ms(camera)
    rng = np.random.default_rng(4)
    lights = [LightImage(200.2, 100.4, flux), LightImage(210.6, 101.1, flux)]
    frames = [render_frame(camera, lights, rng=rng) for _ in range(5)]
    averaged = average_detections([detect_spots(frame) for frame in frames])
    assert len(averaged.targets) == 2
    refined = refine_binary_spots(camera, frames, averaged)
    assert refined.targets == averaged.targets
    assert refined.reason.count("another light within") == 2


def test_a_longer_exposure_is_fitted_with_its_own_background_and_flux() -> None:
    # The runner passes the camera's exposure setting: three times the sensor's, a light a
    # third as bright per ms gives the same electrons over three times the background.
    camera = thesis_camera()
    rng = np.random.default_rng(8)
    exposure = 3.0 * camera.sensor.exposure_ms
    flux = 0.3 * nominal_flux_e_per_ms(camera)
    errors = []
    for _ in range(8):
        x, y = 200.0 + rng.random(), 100.0 + rng.random()
        frames = [render_frame(camera, [LightImage(x, y, flux)], exposure_ms=exposure, rng=rng)
                  for _ in range(10)]
        averaged = average_detections([detect_spots(frame) for frame in frames])
        spot = averaged.targets[0]
        fit = fit_binary_spot(camera, frames, (spot.x, spot.y), exposure)
        assert fit.ok, fit.reason
        assert fit.flux_e == pytest.approx(flux * exposure, rel=0.3)
        errors.append((fit.x - x, fit.y - y))
    assert float(np.sqrt(np.mean(np.square(errors)))) < 0.2

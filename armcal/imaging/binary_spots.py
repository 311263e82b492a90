"""Sub-pixel centres of a binary camera's spots, by maximum likelihood over all frames of a
picture (beyond the thesis, which averaged the centroids of the high pixels of ten frames).

Why: the thesis camera's spot is a few pixels across after its threshold, so its centroid
moves in steps as the spot slides over the pixel grid. Which pixels read high depends on where
the spot's centre falls within its pixel (its phase), and the frames of one picture share that
phase, so averaging them leaves an error that depends on the phase and on the spot's
brightness: the two pictures of an equation, with different phases, do not cancel it.
Measured on rendered thesis-camera spots (tests/test_binary_spots.py): over random phases the
ten-frame centroid of a spot at 84 % of the nominal brightness errs by about 0.10 px RMS in x;
this fit, 0.06 px.

How: the sensor (CameraModel.sensor) says how light becomes a high cell. A light of flux A
(electrons over the exposure) centred at (x, y) puts `e_ij = background + A * fx_j(x) *
fy_i(y)` electrons on cell (i, j), the Gaussian blur integrated over the pixel (render.py's
model of the lens); the cell reads high when e_ij plus its shot and read noise exceeds the
threshold, and the optic RAM compares a whole row with one threshold at one instant, so that
threshold wanders by `row_threshold_noise` for all cells of a row together. Given the row's
threshold the cells are independent (a probit in each), so a row's likelihood is the product
of its cells' probabilities integrated over the row's threshold (Gauss-Hermite quadrature).
The honeycomb's holes are filled from their neighbours and carry no information of their own:
only real cells count. The fit maximises the likelihood of every frame's cells over (x, y,
log A) from the averaged centroid (BFGS on the analytic gradient, checked against finite
differences in the tests); its standard errors come from the curvature of the
log-likelihood at the optimum (observed Fisher information, differences of the gradient).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np
from scipy.optimize import minimize
from scipy.special import log_ndtr

from armcal.base.transforms import FloatArray
from armcal.imaging.detection import (
    AveragedDetections,
    AveragedSpot,
    average_detections,
    detect_spots,
)
from armcal.imaging.render import (
    honeycomb_cells,
    nominal_flux_e_per_ms,
    pixel_fractions,
    psf_sigmas_px,
)
from armcal.model.camera import CameraModel

# Half-width of the fitted window in blur sigmas: a cell farther out reads high with a chance
# below 1e-6 for any light the detector accepts.
WINDOW_SIGMAS: Final = 3.0
QUADRATURE_NODES: Final = 16
# A fit that lands farther than this from the averaged centroid (px) is not trusted.
MAX_SHIFT_PX: Final = 1.5
_HESSIAN_STEP: Final = (1e-3, 1e-3, 1e-3)  # px, px, log flux


@dataclass(frozen=True)
class BinarySpotFit:
    """A spot's centre (px) and flux (electrons over the exposure) by maximum likelihood, with
    their standard errors (px); ok=False with the reason when the fit cannot be trusted."""

    x: float
    y: float
    flux_e: float
    sigma_x: float
    sigma_y: float
    ok: bool
    reason: str = ""


class _Likelihood:
    """Negative log-likelihood of one spot's window over all frames, as a function of
    (x px, y px, log flux)."""

    def __init__(self, camera: CameraModel, frames: Sequence[np.ndarray],
                 centre: tuple[float, float], exposure_ms: float) -> None:
        sensor = camera.sensor
        height, width = frames[0].shape
        self.sigma_x, self.sigma_y = psf_sigmas_px(camera)
        half_x = math.ceil(WINDOW_SIGMAS * self.sigma_x)
        half_y = math.ceil(WINDOW_SIGMAS * self.sigma_y)
        self.x0, self.x1 = max(round(centre[0]) - half_x, 0), min(round(centre[0]) + half_x,
                                                                    width - 1)
        self.y0, self.y1 = max(round(centre[1]) - half_y, 0), min(round(centre[1]) + half_y,
                                                                    height - 1)
        rows, columns = slice(self.y0, self.y1 + 1), slice(self.x0, self.x1 + 1)
        self.cells = (honeycomb_cells(height, width)[rows, columns] if sensor.honeycomb
                      else np.ones((self.y1 - self.y0 + 1, self.x1 - self.x0 + 1), dtype=bool))
        # (frames, rows, columns): 1 where a real cell read high
        self.high = np.array([np.asarray(frame)[rows, columns] > 0 for frame in frames],
                             dtype=float) * self.cells
        self.background_e = sensor.background_e * exposure_ms
        self.threshold_e = sensor.threshold * sensor.full_well_e
        self.read_noise_e = sensor.read_noise_e
        self.full_well_e = sensor.full_well_e
        nodes, weights = np.polynomial.hermite_e.hermegauss(QUADRATURE_NODES)
        self.row_offsets_e = sensor.row_threshold_noise * sensor.full_well_e * nodes
        self.log_weights = np.log(weights / weights.sum())

    def __call__(self, parameters: FloatArray) -> float:
        return self.value_and_gradient(parameters)[0]

    def value_and_gradient(self, parameters: FloatArray) -> tuple[float, FloatArray]:
        """The negative log-likelihood and its gradient over (x px, y px, log flux)."""
        x, y, log_flux = (float(v) for v in parameters)
        flux_e = math.exp(log_flux)
        along_x = pixel_fractions(x, self.x0, self.x1, self.sigma_x)
        along_y = pixel_fractions(y, self.y0, self.y1, self.sigma_y)
        signal = flux_e * np.outer(along_y, along_x)
        electrons = np.minimum(self.background_e + signal, self.full_well_e)
        spread = np.sqrt(self.read_noise_e ** 2 + electrons)
        # z (nodes, rows, columns): how far above its row's threshold each cell's mean is.
        z = (electrons - self.threshold_e - self.row_offsets_e[:, None, None]) / spread
        # The frames share the cells' probabilities; they differ only in which cells read high.
        log_low, log_high = log_ndtr(-z), log_ndtr(z)
        low = np.where(self.cells, log_low, 0.0)  # (nodes, rows, columns)
        gain = np.where(self.cells, log_high, 0.0) - low
        rows = (low.sum(axis=-1)[:, None, :] + np.einsum("frc,nrc->nfr", self.high, gain)
                + self.log_weights[:, None, None])  # (nodes, frames, rows)
        peak = rows.max(axis=0)
        shares = np.exp(rows - peak)
        total = shares.sum(axis=0)
        value = -float(np.sum(peak + np.log(total)))
        shares /= total  # each node's share of its frame and row (nodes, frames, rows)
        # d log Phi(+-z) / dz = +-phi(z) / Phi(+-z), through z's dependence on the electrons
        # (the mean and the shot noise's spread) and theirs on the parameters.
        density = -0.5 * z ** 2 - 0.5 * math.log(2.0 * math.pi)
        from_low = -np.exp(density - log_low)
        from_gain = np.exp(density - log_high) - from_low
        dz_de = (1.0 - z / (2.0 * spread)) / spread
        weight = (shares.sum(axis=1)[:, :, None] * from_low
                  + np.einsum("nfr,frc->nrc", shares, self.high) * from_gain)
        per_electron = -np.where(self.cells, (weight * dz_de).sum(axis=0), 0.0)
        per_electron = np.where(self.background_e + signal < self.full_well_e, per_electron, 0.0)
        gradient = np.array([
            float(np.sum(per_electron * flux_e * np.outer(
                along_y, _fraction_slopes(x, self.x0, self.x1, self.sigma_x)))),
            float(np.sum(per_electron * flux_e * np.outer(
                _fraction_slopes(y, self.y0, self.y1, self.sigma_y), along_x))),
            float(np.sum(per_electron * signal))])
        return value, gradient

    def hessian(self, at: FloatArray) -> FloatArray:
        """Central differences of the analytic gradient at `at`, symmetrised."""
        size = len(at)
        result = np.empty((size, size))
        for i in range(size):
            step = np.zeros(size)
            step[i] = _HESSIAN_STEP[i]
            result[i] = ((self.value_and_gradient(at + step)[1]
                          - self.value_and_gradient(at - step)[1]) / (2.0 * _HESSIAN_STEP[i]))
        return 0.5 * (result + result.T)


def _fraction_slopes(centre_px: float, first: int, last: int, sigma_px: float) -> FloatArray:
    """d pixel_fractions / d centre: the Gaussian's density at each pixel's left edge minus
    at its right edge."""
    edges = np.arange(first, last + 2, dtype=float) - 0.5
    density = np.exp(-0.5 * ((edges - centre_px) / sigma_px) ** 2) / (sigma_px
                                                                     * math.sqrt(2.0 * math.pi))
    return np.asarray(density[:-1] - density[1:])


def fit_binary_spot(camera: CameraModel, frames: Sequence[np.ndarray],
                    centre_px: tuple[float, float], exposure_ms: float | None = None
                    ) -> BinarySpotFit:
    """Maximum-likelihood centre of the spot near `centre_px` (the averaged centroid) in the
    binary `frames` (0 / nonzero) of one picture of `camera`, whose sensor must be binary.
    `exposure_ms` (default: the sensor's) scales the background and the starting flux."""
    sensor = camera.sensor
    if not sensor.binary:
        raise ValueError(f"camera {camera.name!r} is not binary: its spots are measured by the "
                         "weighted centroid (armcal.imaging.detection)")
    shape = (camera.intrinsics.height_px, camera.intrinsics.width_px)
    wrong = [np.shape(frame) for frame in frames if np.shape(frame) != shape]
    if not frames or wrong:
        why = ("no frames" if not frames else
               f"a frame of shape {wrong[0]} is not the camera's {shape[0]} x {shape[1]} grey "
               "picture")
        return BinarySpotFit(*centre_px, math.nan, math.nan, math.nan, False, why)
    exposure = sensor.exposure_ms if exposure_ms is None else exposure_ms
    likelihood = _Likelihood(camera, frames, centre_px, exposure)
    start = np.array([centre_px[0], centre_px[1],
                      math.log(nominal_flux_e_per_ms(camera) * exposure)])
    found = minimize(likelihood.value_and_gradient, start, jac=True, method="BFGS")
    x, y, log_flux = (float(v) for v in found.x)
    shift = math.hypot(x - centre_px[0], y - centre_px[1])
    # BFGS may stop on a loss of precision at the optimum: the curvature check below judges.
    if not (math.isfinite(found.fun) and shift <= MAX_SHIFT_PX):
        why = (f"moved {shift:.2f} px from the centroid" if math.isfinite(shift)
               else f"did not converge ({found.message})")
        return BinarySpotFit(*centre_px, math.nan, math.nan, math.nan, False,
                             f"the likelihood fit {why}")
    try:
        covariance = np.linalg.inv(likelihood.hessian(found.x))
    except np.linalg.LinAlgError:
        covariance = np.full((3, 3), np.nan)
    sigma_x, sigma_y = (math.sqrt(v) if v > 0 else math.nan for v in np.diag(covariance)[:2])
    if not (math.isfinite(sigma_x) and math.isfinite(sigma_y)):
        return BinarySpotFit(*centre_px, math.nan, math.nan, math.nan, False,
                             "the likelihood has no curvature at its optimum (a flat spot)")
    return BinarySpotFit(x, y, math.exp(log_flux), sigma_x, sigma_y, True)


def refine_binary_spots(camera: CameraModel, frames: Sequence[np.ndarray],
                        averaged: AveragedDetections, exposure_ms: float | None = None
                        ) -> AveragedDetections:
    """`averaged` (the frames' centroids averaged) with each spot's centre replaced by its
    likelihood fit over `frames` when `camera` is binary; unchanged otherwise. A spot's
    uncertainty becomes the fit's standard error (its per-frame std that times sqrt(frames));
    a spot whose fit is not trusted keeps its averaged centroid, and the reason is added."""
    if not camera.sensor.binary or not averaged.targets:
        return averaged
    spots: list[AveragedSpot] = []
    failures: list[str] = []
    # The fit models one light in its window: a second one inside would pull it.
    apart_px = 2.0 * WINDOW_SIGMAS * max(psf_sigmas_px(camera)) + 1.0
    for spot in averaged.targets:
        near = [other for other in averaged.targets if other is not spot
                and math.hypot(other.x - spot.x, other.y - spot.y) < apart_px]
        if near:
            spots.append(spot)
            failures.append(f"spot at ({spot.x:.1f}, {spot.y:.1f}) kept its centroid: another "
                            f"light within {apart_px:.0f} px")
            continue
        fit = fit_binary_spot(camera, frames, (spot.x, spot.y), exposure_ms)
        if not fit.ok:
            spots.append(spot)
            failures.append(f"spot at ({spot.x:.1f}, {spot.y:.1f}) kept its centroid: "
                            f"{fit.reason}")
            continue
        root = math.sqrt(spot.n_frames)
        spots.append(dataclasses.replace(spot, x=fit.x, y=fit.y, sigma_x=fit.sigma_x,
                                         sigma_y=fit.sigma_y, std_x=fit.sigma_x * root,
                                         std_y=fit.sigma_y * root))
    reason = averaged.reason + "".join(f"; {failure}" for failure in failures)
    return dataclasses.replace(averaged, targets=tuple(spots), reason=reason)


def measure_picture(camera: CameraModel, frames: Sequence[np.ndarray],
                    exposure_ms: float | None = None) -> AveragedDetections:
    """The lights of one picture from its frames: each frame's spots (detect_spots), averaged
    over the frames, then, for a binary camera, refined by the likelihood fit. The runner and
    the simulated acquisitions measure their pictures with this."""
    return refine_binary_spots(camera, frames,
                               average_detections([detect_spots(frame) for frame in frames]),
                               exposure_ms)

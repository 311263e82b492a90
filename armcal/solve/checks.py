"""Knowing when a least-squares fit is wrong (as geodesy and photogrammetry do):

- the chi-square gate: with honest sigmas (each light's from its frames' scatter) the weighted
  residual sum of a correct model follows chi-square with `dof = rows - unknowns`; a fit above
  its 1 - GATE_FALSE_ALARM quantile is wrong, and a correct one is called wrong that rarely;
- data snooping (Baarda): each measurement's standardised residual w = e / (sigma sqrt(r)),
  r its redundancy (the diagonal of I - H, H the hat matrix of the whitened problem); the
  light with the largest |w| beyond the critical value is set aside and the fit made again,
  until none is. The critical value keeps the chance that a clean session loses any light
  at SESSION_FALSE_REJECTION (Bonferroni over its rows), widened by the residuals' robust
  spread where the model cannot hold everything. A measurement with r near 0 cannot be
  checked by the others, and the result says so."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Final

import numpy as np
from scipy import stats

from armcal.base.transforms import FloatArray
from armcal.imaging.observation import Observation
from armcal.solve.result import RejectedMeasurement

GATE_FALSE_ALARM: Final = 1e-3
SESSION_FALSE_REJECTION: Final = 1e-2
MIN_REDUNDANCY: Final = 0.05  # below: the others cannot check the measurement
MAX_REJECTED_FRACTION: Final = 0.1  # more outliers than this: the session, not a light


@dataclass(frozen=True)
class FitCheck:
    """A fit's residuals judged: chi-square against its gate, and per measurement (M, 2: x
    and y) the standardised residual and the redundancy."""

    chi2: float
    dof: int
    gate: float
    standardised: FloatArray
    redundancy: FloatArray

    @property
    def passed(self) -> bool:
        return self.chi2 <= self.gate

    @property
    def chi2_per_dof(self) -> float:
        return self.chi2 / self.dof

    def critical(self) -> float:
        """|w| beyond which a measurement is an outlier: the normal quantile for the session's
        rows, times the spread of the standardised residuals when it exceeds 1 (a robust one:
        1.4826 x their median, which one outlier does not move). What the model cannot hold
        (parameters the pictures do not determine, held at nominal) widens every residual a
        little; it is not a gross error of one light."""
        checked = np.abs(self.standardised[self.redundancy.reshape(-1, 2) >= MIN_REDUNDANCY])
        rows = max(checked.size, 1)
        spread = 1.4826 * float(np.median(checked)) if checked.size else 1.0
        return float(stats.norm.isf(SESSION_FALSE_REJECTION / (2 * rows))) * max(spread, 1.0)


def check_fit(whitened_residuals: FloatArray, whitened_jacobian: FloatArray,
              measurements: int) -> FitCheck:
    """Judge a fit from its whitened residuals and Jacobian at the solution (the free
    unknowns' columns); the first 2 * `measurements` rows are the pictures' x and y."""
    residuals = np.asarray(whitened_residuals, dtype=float)
    jacobian = np.asarray(whitened_jacobian, dtype=float)
    dof = max(len(residuals) - jacobian.shape[1], 1)
    chi2 = float(residuals @ residuals)
    if jacobian.shape[1]:
        basis, _ = np.linalg.qr(jacobian)
        leverage = np.sum(basis * basis, axis=1)
    else:
        leverage = np.zeros(len(residuals))
    redundancy = np.clip(1.0 - leverage, 0.0, 1.0)[: 2 * measurements]
    data = residuals[: 2 * measurements]
    standardised = np.where(redundancy >= MIN_REDUNDANCY,
                            data / np.sqrt(np.maximum(redundancy, 1e-12)), 0.0)
    return FitCheck(chi2, dof, float(stats.chi2.isf(GATE_FALSE_ALARM, dof)),
                    standardised.reshape(-1, 2), redundancy.reshape(-1, 2))


def without_light(observations: Mapping[str, Observation], step_id: str,
                  light: str) -> dict[str, Observation]:
    """The observations with one light of one picture set aside."""
    kept = dict(observations)
    picture = kept[step_id]
    kept[step_id] = replace(picture, targets={i: m for i, m in picture.targets.items()
                                              if i != light})
    return kept


def relabellings(observations: Mapping[str, Observation], step_id: str,
                 line: Sequence[str]) -> list[tuple[str, dict[str, Observation]]]:
    """The observations with one picture's lights named one light further along their line
    (`line`, the line's light ids in order), each way the names fit: the mistake a labeller
    makes when part of the line is out of view. (how, the relabelled observations)."""
    picture = observations[step_id]
    position = {light: k for k, light in enumerate(line)}
    if not picture.targets or any(i not in position for i in picture.targets):
        return []
    options = []
    for shift in (1, -1):
        moved = [position[i] + shift for i in picture.targets]
        if min(moved) < 0 or max(moved) >= len(line):
            continue
        targets = {line[position[i] + shift]: m for i, m in picture.targets.items()}
        how = (f"{step_id}'s lights {', '.join(picture.targets)} named "
               f"{', '.join(targets)}")
        options.append((how, {**observations, step_id: replace(picture, targets=targets)}))
    return options


def rejection(step_id: str, light: str, standardised: float, residual_px: float,
              critical: float) -> RejectedMeasurement:
    return RejectedMeasurement(
        step_id, light, residual_px,
        f"{abs(standardised):.1f} sigma from where the other pictures put it (beyond "
        f"{critical:.2f}: a reflection, a mislabelled light or a bump; data snooping)")


GATE_FAILED: Final = "the pictures do not fit the model"


def gate_reason(check: FitCheck, worst_pictures: list[str]) -> str:
    return (f"{GATE_FAILED}: chi-square per degree of freedom "
            f"{check.chi2_per_dof:.3g} is above the gate {check.gate / check.dof:.3g} (a correct "
            f"fit exceeds it {GATE_FALSE_ALARM:.1%} of the time); the worst fitting pictures are "
            f"{', '.join(worst_pictures)}: retake them, and check that the rig and the nominal "
            "model describe the cell")


def max_rejections(measurements: int) -> int:
    return max(1, math.floor(MAX_REJECTED_FRACTION * measurements))

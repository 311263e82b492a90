"""What a solve gives, whatever the method: `CalibrationResult`, its one `armcal.result/1`
document, and the `Solver` protocol both methods implement.

Every result document has the same keys; a key that does not apply to a method is null
(the thesis's equations give no sigmas and no chi-square; least squares has no line-fit
roll). Angles in the document are degrees, lengths mm, image quantities px."""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Final, Protocol

from armcal.base.errors import InputError
from armcal.base.version import __version__
from armcal.imaging.observation import Observation
from armcal.model.rig import Rig
from armcal.model.robot import RobotModel
from armcal.procedure.plan import Plan

RESULT_FORMAT: Final = "armcal.result/1"
KINDS: Final = ("twist", "skew")


class ResultFileError(InputError):
    """A result document that cannot be read, naming the field."""


@dataclass(frozen=True)
class ParameterEstimate:
    """One model parameter: nominal and solved value with its sigma (None where the method
    gives none or the pictures cannot see it), in `unit` (deg, mm or px)."""

    name: str
    nominal: float
    value: float
    sigma: float | None
    unit: str
    identifiable: bool


@dataclass(frozen=True)
class UnobservableCombination:
    """A combination of parameters the pictures cannot see, in a user's terms."""

    parameters: tuple[str, ...]
    weights: tuple[float, ...]
    description: str


@dataclass(frozen=True)
class PictureResidual:
    """One measured light's residual, predicted minus measured (px)."""

    step_id: str
    target_id: str
    dx_px: float
    dy_px: float


@dataclass(frozen=True)
class RejectedMeasurement:
    """A measurement the solve set aside, and why."""

    step_id: str
    light: str
    residual_px: float
    reason: str


AxisTable = dict[str, dict[str, float | None]]  # joint axis -> twist / skew -> deg or None


@dataclass(frozen=True)
class CalibrationResult:
    """A solved session. `misalignments` per joint axis (true minus nominal, deg; None where
    not observable, the reason in `unobservable` under "<axis>.<kind>"); `ok` False with the
    `reason` when the solve failed. `solver` holds the method's own diagnostics."""

    method: str
    ok: bool
    reason: str
    misalignments: AxisTable
    misalignment_sigma: AxisTable | None = None
    unobservable: dict[str, str] = field(default_factory=dict)
    unobservable_combinations: tuple[UnobservableCombination, ...] | None = None
    parameters: tuple[ParameterEstimate, ...] = ()
    residual_rms_px: float | None = None
    chi2_per_dof: float | None = None
    images: int = 0
    measurements: int | None = None
    mount_roll_deg: float | None = None
    solver: dict[str, Any] = field(default_factory=dict)
    solve_time_s: float = 0.0
    warnings: tuple[str, ...] = ()
    rejected: tuple[RejectedMeasurement, ...] = ()
    residuals: tuple[PictureResidual, ...] | None = None
    robot_fingerprint: str | None = None
    session: str | None = None
    software: str = f"armcal {__version__}"

    def sigma_deg(self, axis: str, kind: str) -> float | None:
        """The sigma of one misalignment, deg (None where the method gives none)."""
        return (self.misalignment_sigma or {}).get(axis, {}).get(kind)

    def to_document(self) -> dict[str, Any]:
        """The `armcal.result/1` document: the same keys for every method."""
        return {
            "format": RESULT_FORMAT,
            "method": self.method,
            "software": self.software,
            "ok": self.ok,
            "reason": self.reason,
            "robot_fingerprint": self.robot_fingerprint,
            "misalignments": self.misalignments,
            "misalignment_sigma": self.misalignment_sigma,
            "unobservable": self.unobservable,
            "unobservable_combinations": (
                None if self.unobservable_combinations is None else
                [{"parameters": list(u.parameters), "weights": list(u.weights),
                  "description": u.description} for u in self.unobservable_combinations]),
            "parameters": [dict(vars(p)) for p in self.parameters],
            "residual_rms_px": _finite_or_none(self.residual_rms_px),
            "chi2_per_dof": _finite_or_none(self.chi2_per_dof),
            "images": self.images,
            "measurements": self.measurements,
            "mount_roll_deg": self.mount_roll_deg,
            "warnings": list(self.warnings),
            "rejected": [dict(vars(r)) for r in self.rejected],
            "residuals": (None if self.residuals is None else
                          [[r.step_id, r.target_id, r.dx_px, r.dy_px] for r in self.residuals]),
            "solver": self.solver,
            "solve_time_s": self.solve_time_s,
            "session": self.session,
        }

    @classmethod
    def from_document(cls, document: Any, *, source: str = "<result>") -> CalibrationResult:
        """A result read back, from this version or an earlier one (whose documents lack
        the keys added since: they read as null or empty)."""
        if not isinstance(document, dict):
            raise ResultFileError(f"{source}: expected a JSON object")
        if document.get("format") != RESULT_FORMAT:
            raise ResultFileError(f"{source}: field 'format': expected {RESULT_FORMAT!r}, got "
                                  f"{document.get('format')!r}; is it a result file?")
        try:
            return cls(
                method=str(document.get("method", "")),
                ok=bool(document.get("ok", False)),
                reason=str(document.get("reason", "")),
                misalignments=dict(document.get("misalignments") or {}),
                misalignment_sigma=document.get("misalignment_sigma"),
                unobservable=dict(document.get("unobservable") or {}),
                unobservable_combinations=(
                    None if document.get("unobservable_combinations") is None else tuple(
                        UnobservableCombination(tuple(u["parameters"]), tuple(u["weights"]),
                                                str(u["description"]))
                        for u in document["unobservable_combinations"])),
                parameters=tuple(ParameterEstimate(**p) for p in document.get("parameters", ())),
                residual_rms_px=document.get("residual_rms_px"),
                chi2_per_dof=document.get("chi2_per_dof"),
                images=int(document.get("images") or 0),
                measurements=document.get("measurements"),
                mount_roll_deg=document.get("mount_roll_deg"),
                solver=dict(document.get("solver") or {}),
                solve_time_s=float(document.get("solve_time_s") or 0.0),
                warnings=tuple(str(w) for w in document.get("warnings") or ()),
                rejected=tuple(RejectedMeasurement(**r) for r in document.get("rejected") or ()),
                residuals=(None if document.get("residuals") is None else tuple(
                    PictureResidual(str(s), str(t), float(x), float(y))
                    for s, t, x, y in document["residuals"])),
                robot_fingerprint=document.get("robot_fingerprint"),
                session=document.get("session"),
                software=str(document.get("software", "")),
            )
        except (KeyError, TypeError, ValueError) as error:
            raise ResultFileError(f"{source}: a malformed entry ({type(error).__name__}: "
                                  f"{error}); write the result again with armcal solve"
                                  ) from None


def _finite_or_none(value: float | None) -> float | None:
    return value if value is not None and math.isfinite(value) else None


def robot_fingerprint(model: RobotModel) -> str:
    """A short hash of a robot model's geometry, to tell whether a result belongs to it."""
    text = json.dumps(model.to_dict(), sort_keys=True, separators=(",", ":"))
    return "sha256:" + hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def degrees_or_none(value_rad: float | None) -> float | None:
    return None if value_rad is None else math.degrees(value_rad)


class Solver(Protocol):
    """A calibration method: the pictures of a session in, a `CalibrationResult` out."""

    method: str

    def solve(self, nominal: RobotModel, rig: Rig, plan: Plan,
              observations: Mapping[str, Observation]) -> CalibrationResult: ...

"""The calibration methods by name, and solving a session's pictures with one of them."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Final

from armcal.base.errors import InputError
from armcal.imaging.observation import Observation
from armcal.model.rig import Rig
from armcal.model.robot import RobotModel
from armcal.procedure.plan import Plan
from armcal.solve.lsq import LeastSquaresMethod
from armcal.solve.result import CalibrationResult, Solver
from armcal.solve.thesis_solver import ThesisMethod

METHODS: Final = ("thesis", "lsq")
DEFAULT_METHOD: Final = "thesis"


class MethodError(InputError):
    """A calibration method ArmCal does not have."""


def solver_for(method: str) -> Solver:
    """The solver of `method` ("thesis" or "lsq"); an unknown name is a `MethodError`."""
    if method == "thesis":
        return ThesisMethod()
    if method == "lsq":
        return LeastSquaresMethod()
    raise MethodError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")


def solve_observations(nominal: RobotModel, rig: Rig, plan: Plan,
                       observations: Mapping[str, Observation],
                       method: str = DEFAULT_METHOD) -> CalibrationResult:
    """Solve the pictures of a session by the thesis's equations or by least squares."""
    return solver_for(method).solve(nominal, rig, plan, observations)

"""ArmCal core: measure a robot arm's joint-axis misalignments with a camera and plumb lines
(after Warkentin 1986), and hand the corrected geometry on.

The public API, for scripts and notebooks (docs/api.md has a worked example)::

    from armcal import calibrate, load_rig
    result = calibrate(rig=load_rig("hd"), truth="resources/robots/rm101-truth-example.json")
    result.misalignments["elbow"]["skew"]   # deg, true minus nominal

The names load on first use, so importing one core module does not load them all. The core
imports no Qt, no pyserial and no driver (checked by import-linter in `make test`)."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from armcal.base.version import __version__

if TYPE_CHECKING:
    from armcal.acquisition.runner import RunEvent
    from armcal.base.errors import InputError
    from armcal.model.kinematics import forward, forward_batch
    from armcal.model.rig import Rig
    from armcal.model.robot import RobotModel, axis_parameters
    from armcal.output.export import calibrated_model
    from armcal.procedure.plan import Plan
    from armcal.service import (
        Setup,
        calibrate,
        load_rig,
        load_robot,
        load_setup,
        plan_for,
        solve_session,
    )
    from armcal.solve.methods import METHODS, solve_observations
    from armcal.solve.result import CalibrationResult

_PUBLIC = {
    "RunEvent": "armcal.acquisition.runner",
    "InputError": "armcal.base.errors",
    "forward": "armcal.model.kinematics",
    "forward_batch": "armcal.model.kinematics",
    "Rig": "armcal.model.rig",
    "calibrated_model": "armcal.output.export",
    "RobotModel": "armcal.model.robot",
    "axis_parameters": "armcal.model.robot",
    "Plan": "armcal.procedure.plan",
    "Setup": "armcal.service",
    "calibrate": "armcal.service",
    "load_rig": "armcal.service",
    "load_robot": "armcal.service",
    "load_setup": "armcal.service",
    "plan_for": "armcal.service",
    "solve_session": "armcal.service",
    "METHODS": "armcal.solve.methods",
    "solve_observations": "armcal.solve.methods",
    "CalibrationResult": "armcal.solve.result",
}
__all__ = [
    "METHODS", "CalibrationResult", "InputError", "Plan", "Rig", "RobotModel", "RunEvent",
    "Setup", "__version__", "axis_parameters", "calibrate", "calibrated_model", "forward",
    "forward_batch",
    "load_rig", "load_robot", "load_setup", "plan_for", "solve_observations", "solve_session",
]


def __getattr__(name: str) -> Any:
    if name not in _PUBLIC:
        raise AttributeError(f"module 'armcal' has no attribute {name!r}")
    return getattr(importlib.import_module(_PUBLIC[name]), name)


def __dir__() -> list[str]:
    return __all__

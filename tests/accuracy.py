"""The accuracy the thesis claims, and each calibration's error against the true arm: what
the end-to-end and solver tests hold a calibration to."""

from __future__ import annotations

import math

from armcal.model.presets import CAMERA_NAMES, camera_preset
from armcal.model.robot import RobotModel

AXES = {"body": ("base.twist", "base.skew"), "shoulder": ("link1.alpha", None),
        "elbow": ("link2.alpha", "link2.gamma")}
# The thesis's own accuracy for its camera; the hd preset must do ten times better.
TOLERANCE_DEG = {name: camera_preset(name).accuracy_goal_deg for name in CAMERA_NAMES}


def errors_deg(document: dict, truth: RobotModel, nominal: RobotModel) -> dict[str, float]:
    errors = {}
    for axis, names in AXES.items():
        for kind, name in zip(("twist", "skew"), names, strict=True):
            measured = document["misalignments"][axis][kind]
            if name is None:
                assert measured is None
                continue
            true = math.degrees(truth.parameter(name) - nominal.parameter(name))
            errors[f"{axis}.{kind}"] = measured - true
    return errors


def check_errors(errors: dict[str, float], camera: str, what: str,
                 limits: dict[str, dict[str, float]] = TOLERANCE_DEG) -> None:
    for key, error in errors.items():
        limit = limits[camera][key.split(".")[0]]
        assert abs(error) <= limit, f"{what}: {key} off by {error:+.4f} deg (limit {limit})"

"""Shared fixtures: the shipped robot files and random geometries."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from armcal.model.rig import Rig
from armcal.model.robot import Base, Link, RobotModel, Tool
from armcal.service import Setup, load_setup

ROOT = Path(__file__).resolve().parent.parent
ROBOTS = ROOT / "resources" / "robots"
RIGS = ROOT / "resources" / "rigs"
ROBOT_FILES = {name: ROBOTS / f"{name}.json" for name in ("rm101", "puma560", "ur5e")}


@pytest.fixture(params=sorted(ROBOT_FILES))
def shipped_robot(request: pytest.FixtureRequest) -> RobotModel:
    return RobotModel.load(ROBOT_FILES[request.param])


def shipped_model(name: str) -> RobotModel:
    """A shipped arm's nominal model (resources/robots/NAME.json)."""
    return RobotModel.load(ROBOTS / f"{name}.json")


def shipped_rig_file(name: str) -> Path:
    """A shipped arm's hd rig: its suggested one, the RM-101's the hd preset's."""
    rig = RIGS / f"{name}-hd.json"
    return rig if rig.exists() else RIGS / "hd.json"


def shipped_arm(name: str) -> tuple[RobotModel, Rig]:
    return shipped_model(name), Rig.load(shipped_rig_file(name))


def shipped_setup(name: str, camera: str = "hd") -> Setup:
    """A shipped arm with its hd rig, as `--robot ROBOTS/NAME.json --rig ... --camera hd`
    (or another camera on that rig)."""
    return load_setup(ROBOTS / f"{name}.json", shipped_rig_file(name), camera)


@pytest.fixture
def rm101() -> RobotModel:
    return RobotModel.load(ROBOT_FILES["rm101"])


def random_robot(rng: np.random.Generator, dof: int = 6, *, with_gamma: bool = True) -> RobotModel:
    """A random chain with lengths of a few hundred mm and arbitrary angles."""
    links = tuple(
        Link(
            name=f"link{i + 1}",
            theta_offset=float(rng.uniform(-np.pi, np.pi)),
            r=float(rng.uniform(-400, 400)),
            l=float(rng.uniform(-400, 400)),
            alpha=float(rng.uniform(-np.pi, np.pi)),
            gamma=float(rng.uniform(-0.5, 0.5)) if with_gamma else 0.0,
            limits=(-np.pi, np.pi),
        )
        for i in range(dof)
    )
    base = Base(
        u=tuple(rng.uniform(-100, 100, 3)),  # type: ignore[arg-type]
        twist=float(rng.uniform(-0.1, 0.1)),
        skew=float(rng.uniform(-0.1, 0.1)),
        v=tuple(rng.uniform(-100, 100, 3)),  # type: ignore[arg-type]
    )
    tool = Tool(xyz=tuple(rng.uniform(-100, 100, 3)),  # type: ignore[arg-type]
                rpy=tuple(rng.uniform(-np.pi, np.pi, 3)))  # type: ignore[arg-type]
    return RobotModel("random", links, base, tool)

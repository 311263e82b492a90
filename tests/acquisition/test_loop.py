"""The one acquisition loop, with a picture taker that can lose a picture: an empty picture is
taken once more, a picture off its place is re-aimed, and a light that stays out of view fails
the step with a reason naming the step, the light and the pose."""

from __future__ import annotations

import numpy as np
import pytest

from armcal.acquisition.centring import Centring
from armcal.acquisition.loop import AcquisitionError, Picture, acquire_step
from armcal.base.transforms import FloatArray
from armcal.imaging.observation import Observation
from armcal.model.presets import TRUTH_EXAMPLE
from armcal.model.robot import RobotModel
from armcal.procedure.plan import Plan, Step
from armcal.service import Setup, load_setup, plan_for
from armcal.sim.simulation import SimWorld, synthetic_observation


class FlakyTaker:
    """Pictures of the simulated rig; the first `empty` pictures show no light."""

    def __init__(self, world: SimWorld, empty: int = 0) -> None:
        self.world = world
        self.empty = empty
        self.moves: list[FloatArray] = []

    def move(self, step: Step, joints_rad: FloatArray) -> None:
        self.moves.append(np.array(joints_rad))

    def take(self, step: Step, joints_rad: FloatArray) -> Picture:
        observation = synthetic_observation(self.world, step.id, joints_rad, step.targets,
                                            (0.01, 0.01), 1)
        if self.empty > 0:
            self.empty -= 1
            observation = Observation(step.id, observation.joints_rad, {})
        return Picture(observation)


@pytest.fixture(scope="module")
def setup() -> Setup:
    return load_setup(None, None, "hd")


@pytest.fixture(scope="module")
def plan(setup: Setup) -> Plan:
    return plan_for(setup, frames=1)


def test_an_empty_picture_is_taken_once_more(setup: Setup, plan: Plan) -> None:
    world = SimWorld(setup.nominal, setup.rig, seed=1)
    taker, retakes = FlakyTaker(world, empty=1), []
    step = plan.captures()[0]
    observation = acquire_step(step, Centring(setup.nominal, setup.rig, plan), taker,
                               on_retake=retakes.append)
    assert set(observation.targets) == set(step.targets)
    assert retakes == ["no light in the picture; taking it again"] and len(taker.moves) == 2


def test_a_misaligned_arm_is_re_aimed(setup: Setup, plan: Plan) -> None:
    world = SimWorld(RobotModel.load(TRUTH_EXAMPLE), setup.rig, seed=1)
    centring = Centring(setup.nominal, setup.rig, plan)
    reasons: list[str] = []
    for step in plan.captures():
        acquire_step(step, centring, FlakyTaker(world), on_retake=reasons.append)
    # The example truth is off by tenths of a degree: some picture of the plan needs aiming.
    assert "re-aiming the camera at the lights" in reasons


def test_a_light_that_stays_away_fails_the_step(setup: Setup, plan: Plan) -> None:
    world = SimWorld(setup.nominal, setup.rig, seed=1)
    step = plan.captures()[0]
    with pytest.raises(AcquisitionError, match=rf"{step.id}: light .* out of view at joints"):
        acquire_step(step, Centring(setup.nominal, setup.rig, plan),
                     FlakyTaker(world, empty=2))

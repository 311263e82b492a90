"""Centring: every moving joint arrives from below its target, a picture where the nominal
model expects it is kept and its pose learnt for the rest of its turn, one off its place is
re-aimed by the joints that move it, and one without its lights fails naming them."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from armcal.acquisition.centring import APPROACH_RAD, MAX_ATTEMPTS, Centring, approach_pose
from armcal.imaging.observation import Observation, TargetMeasurement
from armcal.procedure.plan import Plan
from armcal.service import Setup, load_setup, plan_for


@pytest.fixture(scope="module")
def setup() -> Setup:
    return load_setup(None, None, "hd")


@pytest.fixture(scope="module")
def plan(setup: Setup) -> Plan:
    return plan_for(setup, frames=1)


def _seen(centring: Centring, plan: Plan, step_id: str, shift_px: tuple[float, float]
          ) -> Observation:
    step = plan.step(step_id)
    expected = centring.expected_pixels(step)
    return Observation(step_id, tuple(centring.planned_joints(step)), {
        i: TargetMeasurement(float(p[0] + shift_px[0]), float(p[1] + shift_px[1]), 0.01, 0.01, 1)
        for i, p in expected.items()})


def test_moving_joints_arrive_from_below_within_the_limits() -> None:
    limits = np.radians([[-90.0, 90.0]] * 3)
    target = np.radians([10.0, -89.5, 30.0])
    current = np.radians([0.0, 0.0, 30.0])
    through = approach_pose(target, current, limits)
    assert through[0] == pytest.approx(target[0] - APPROACH_RAD)
    assert through[1] == pytest.approx(limits[1, 0])  # not below the limit
    assert through[2] == target[2]  # a joint already there stays


def test_a_picture_where_expected_is_kept_and_learnt(setup: Setup, plan: Plan) -> None:
    centring = Centring(setup.nominal, setup.rig, plan)
    step = plan.captures()[0]
    verdict = centring.judge(step, centring.planned_joints(step),
                             _seen(centring, plan, step.id, (1.0, -1.0)), attempt=1)
    assert verdict.accept
    assert np.allclose(centring.joints_for(step), centring.planned_joints(step))


def test_a_picture_off_its_place_is_re_aimed(setup: Setup, plan: Plan) -> None:
    centring = Centring(setup.nominal, setup.rig, plan)
    step = plan.captures()[0]
    width = setup.rig.camera.intrinsics.width_px
    verdict = centring.judge(step, centring.planned_joints(step),
                             _seen(centring, plan, step.id, (0.2 * width, 0.0)), attempt=1)
    assert not verdict.accept and verdict.joints_rad is not None
    turned = verdict.joints_rad - centring.planned_joints(step)
    assert 0 < abs(math.degrees(turned[0])) < 10  # the body turns the line back


def test_a_picture_without_its_lights_fails_naming_them(setup: Setup, plan: Plan) -> None:
    centring = Centring(setup.nominal, setup.rig, plan)
    step = plan.captures()[0]
    verdict = centring.judge(step, centring.planned_joints(step),
                             Observation(step.id, (0.0,) * setup.nominal.dof, {}), attempt=1)
    assert not verdict.accept and verdict.joints_rad is None
    assert all(light in verdict.reason for light in step.targets)



def _at_its_limit(setup: Setup, plan: Plan, step_id: str) -> Setup:
    """The set-up with the body's limits closed on the step's planned body angle."""
    body_rad = math.radians(plan.step(f"{step_id}.move").joints_deg[0])
    links = list(setup.nominal.links)
    links[0] = replace(links[0], limits=(body_rad, body_rad))
    return replace(setup, nominal=replace(setup.nominal, links=tuple(links)))


def test_a_correction_past_a_limit_keeps_a_picture_that_shows_its_lights(
        setup: Setup, plan: Plan) -> None:
    step = plan.captures()[0]
    pinned = _at_its_limit(setup, plan, step.id)
    centring = Centring(pinned.nominal, pinned.rig, plan)
    width = setup.rig.camera.intrinsics.width_px
    joints = centring.planned_joints(step)
    # Off by a fifth of the view across: only the body could bring it back, and it may not
    # turn; every light is in the picture, so the picture is kept as it is.
    shifted = _seen(centring, plan, step.id, (0.2 * width, 0.0))
    assert centring.judge(step, joints, shifted, attempt=1).accept
    # The same picture on the free arm is re-aimed by the body.
    free = Centring(setup.nominal, setup.rig, plan)
    assert not free.judge(step, joints, shifted, attempt=1).accept


def test_a_designed_picture_off_centre_is_kept_once_its_aiming_is_used_up(
        setup: Setup, plan: Plan) -> None:
    """Least squares solves a designed picture from whatever lights it shows; a thesis
    picture (centred lights) still fails."""
    centring = Centring(setup.nominal, setup.rig, plan)
    step = plan.captures()[0]
    designed = replace(step, role="design", min_targets=1)
    width = setup.rig.camera.intrinsics.width_px
    shifted = _seen(centring, plan, step.id, (0.2 * width, 0.0))
    joints = centring.planned_joints(step)
    assert centring.judge(designed, joints, shifted, attempt=MAX_ATTEMPTS).accept
    verdict = Centring(setup.nominal, setup.rig, plan).judge(step, joints, shifted,
                                                            attempt=MAX_ATTEMPTS)
    assert not verdict.accept and "from where they belong" in verdict.reason

"""Pose design: the designed poses beat the thesis's pose set on predicted sigma, stay within
the joint limits with the lights in view, and run through the runner's aiming."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from armcal.centring import Centring
from armcal.cli import main
from armcal.commands.calibration import CAMERA_NOISE_PX, load_setup, plan_for, predicted_document
from armcal.design import (
    Design,
    DesignOptions,
    comparison,
    default_margin,
    design_poses,
    repeated_plan,
)
from armcal.lsq import LsqSolver
from armcal.plan import Plan
from armcal.simulation import SimWorld, acquire_synthetic, perturbed_rig
from armcal.studies import random_truth


@pytest.fixture(scope="module")
def design() -> tuple[Design, dict]:
    setup = load_setup(None, None, "thesis")
    thesis = plan_for(setup)
    made = design_poses(setup.nominal, setup.rig, setup.camera, thesis,
                        DesignOptions(pictures=15, candidates=500, seed=1))
    baseline = predicted_document(setup.nominal, setup.rig, repeated_plan(thesis, 15), "thesis")
    return made, comparison(made.prediction, baseline)


def test_the_design_beats_the_thesis_pose_set_at_equal_count(design: tuple[Design, dict]
                                                              ) -> None:
    made, table = design
    assert len(made.plan.captures()) == 15
    for name in ("shoulder.twist", "elbow.twist", "elbow.skew"):
        assert table[name]["ratio"] >= 2.0, (name, table[name])
    for name in ("body.twist", "body.skew"):
        assert table[name]["ratio"] >= 1.0, (name, table[name])
    assert table["elbow.twist"]["meets_goal"]


def test_repeating_the_thesis_set_scales_like_more_pictures() -> None:
    setup = load_setup(None, None, "hd")
    thesis = plan_for(setup)
    twice = repeated_plan(thesis, 2 * len(thesis.captures()))
    assert len(twice.captures()) == 30
    assert len({s.id for s in twice.steps}) == len(twice.steps)
    one = predicted_document(setup.nominal, setup.rig, thesis, "hd")["misalignment_sigma_deg"]
    two = predicted_document(setup.nominal, setup.rig, twice, "hd")["misalignment_sigma_deg"]
    # The taped priors do not double, so the gain is at most sqrt(2).
    ratio = one["elbow"]["twist"] / two["elbow"]["twist"]
    assert 1.2 < ratio <= np.sqrt(2) + 1e-6


def test_designed_poses_are_within_limits_with_the_lights_in_view(
        design: tuple[Design, dict]) -> None:
    made, _ = design
    setup = load_setup(None, None, "thesis")
    plan = Plan.from_dict(json.loads(json.dumps(made.plan.to_dict())))
    centring = Centring(setup.nominal, setup.rig, plan)
    margin = default_margin(setup.rig)
    for step in plan.captures():
        joints = centring.planned_joints(step)
        assert not setup.nominal.limit_violations(joints), step.id
        assert len(step.targets) >= 2 and step.explanation.startswith("Chosen")
        pixels = np.array(list(centring.expected_pixels(step).values()))
        assert np.all(setup.rig.camera.intrinsics.contains(pixels, margin)), step.id
        assert all(t.startswith(step.reference) for t in step.targets)


def test_the_designed_plan_runs_and_solves_on_a_true_arm(design: tuple[Design, dict]) -> None:
    made, _ = design
    setup = load_setup(None, None, "thesis")
    rng = np.random.default_rng(5)
    truth = random_truth(setup.nominal, rng)
    world = SimWorld(truth, perturbed_rig(setup.rig, rng), seed=5)
    observations = acquire_synthetic(world, made.plan, setup.nominal, setup.rig,
                                     CAMERA_NOISE_PX["thesis"])
    assert len(observations) == 15
    result = LsqSolver(setup.nominal, setup.rig, observations).solve()
    assert result.ok
    value, sigma = result.misalignments["elbow"]["twist"]
    true = truth.parameter("link2.alpha") - setup.nominal.parameter("link2.alpha")
    assert value is not None and sigma is not None and abs(value - true) < 5 * sigma


def test_the_design_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out, plan_file = tmp_path / "design.json", tmp_path / "plan.json"
    assert main(["design", "--camera", "hd", "--pictures", "8", "--candidates", "200",
                 "--json", str(out), "--plan-out", str(plan_file)]) == 0
    document = json.loads(out.read_text())
    assert document["format"] == "armcal.design/1" and document["pictures"] == 8
    assert set(document["comparison"]) == {"body.twist", "body.skew", "shoulder.twist",
                                           "elbow.twist", "elbow.skew"}
    assert len(Plan.from_dict(json.loads(plan_file.read_text())).captures()) == 8
    assert "ratio" in capsys.readouterr().out

"""Joint offsets from touched known points (chapter 6): recovery, sigmas, observability, files."""

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from armcal.cli import main
from armcal.model.kinematics import forward_batch
from armcal.model.robot import JointVectorError, RobotModel, Tool
from armcal.solve.joint_offsets import (
    JOINT_OFFSETS_FORMAT,
    JointOffsetError,
    JointOffsetResult,
    Touch,
    TouchFileError,
    estimate_joint_offsets,
    parse_touches,
    touch_header,
    touches_from_arrays,
)
from tests.conftest import ROBOT_FILES

# A tool point off the last axis, so that every joint moves it.
OFF_AXIS_TOOL = Tool(xyz=(40.0, -30.0, 120.0))
SIGMA_MM = 0.1


def _off_axis(name: str) -> RobotModel:
    return replace(RobotModel.load(ROBOT_FILES[name]), tool=OFF_AXIS_TOOL)


def _truth(model: RobotModel, rng: np.random.Generator) -> tuple[RobotModel, np.ndarray]:
    """The model with random joint offsets up to 0.5 deg, and those offsets (rad)."""
    offsets = np.radians(rng.uniform(-0.5, 0.5, model.dof))
    truth = model.with_parameter_deltas(
        {f"{link.name}.theta_offset": float(d) for link, d in zip(model.links, offsets,
                                                                   strict=True)})
    return truth, offsets


def _touches(truth: RobotModel, rng: np.random.Generator, count: int,
             noise_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """Random readings within the limits and the truth's tool points plus noise of sigma."""
    limits = truth.limits_rad
    joints = rng.uniform(limits[:, 0], limits[:, 1], size=(count, truth.dof))
    points = forward_batch(truth, joints)[:, :3, 3]
    return joints, points + rng.normal(0.0, noise_mm, points.shape)


def _estimate(nominal: RobotModel, truth: RobotModel, rng: np.random.Generator, count: int,
              noise_mm: float) -> JointOffsetResult:
    """Touches with `noise_mm` of noise, each stating a sigma of SIGMA_MM."""
    joints, points = _touches(truth, rng, count, noise_mm)
    return estimate_joint_offsets(nominal, touches_from_arrays(joints, points, SIGMA_MM))


def _estimated_deg(result: JointOffsetResult) -> np.ndarray:
    return np.array([offset.offset_deg for offset in result.offsets], dtype=float)


def _sigmas_deg(result: JointOffsetResult) -> np.ndarray:
    return np.array([offset.sigma_deg for offset in result.offsets], dtype=float)


@pytest.mark.parametrize("name", sorted(ROBOT_FILES))
def test_noise_free_touches_recover_the_offsets(name: str) -> None:
    nominal = _off_axis(name)
    rng = np.random.default_rng(11)
    truth, offsets = _truth(nominal, rng)
    result = _estimate(nominal, truth, rng, 6, 0.0)
    assert result.ok and result.converged and result.iterations <= 6
    assert all(offset.identifiable for offset in result.offsets)
    np.testing.assert_allclose(_estimated_deg(result), np.degrees(offsets), rtol=0, atol=1e-8)
    assert result.rms_mm < 1e-9
    calibrated = [link.theta_offset for link in result.calibrated.links]
    expected = [link.theta_offset for link in truth.links]
    np.testing.assert_allclose(calibrated, expected, rtol=0, atol=1e-10)


@pytest.mark.parametrize("name", sorted(ROBOT_FILES))
def test_noisy_touches_recover_the_offsets_within_three_sigma(name: str) -> None:
    nominal = _off_axis(name)
    rng = np.random.default_rng(7)
    truth, offsets = _truth(nominal, rng)
    result = _estimate(nominal, truth, rng, 10, SIGMA_MM)
    assert result.ok
    error = _estimated_deg(result) - np.degrees(offsets)
    assert np.all(np.abs(error) < 3.0 * _sigmas_deg(result)), (error, _sigmas_deg(result))
    assert np.all(_sigmas_deg(result) < 0.2)
    assert 0.4 < (result.posterior_sigma0 or 0.0) < 1.8
    assert result.rms_mm == pytest.approx(
        math.sqrt(np.mean(np.square(result.residuals_mm))), rel=1e-12)


@pytest.mark.parametrize("name", sorted(ROBOT_FILES))
def test_sigma_matches_a_monte_carlo(name: str) -> None:
    """The predicted sigma (covariance scaled by the touch sigmas) is the real scatter: over 50
    runs at 8 fixed random configurations (new offsets and noise each run), the RMSE of every
    offset is within 25 % of its mean predicted sigma, and sigma0 is about 1."""
    nominal = _off_axis(name)
    rng = np.random.default_rng(2024)
    joints, _ = _touches(nominal, rng, 8, 0.0)
    errors, sigmas, sigma0 = [], [], []
    for _ in range(50):
        truth, offsets = _truth(nominal, rng)
        points = forward_batch(truth, joints)[:, :3, 3] + rng.normal(0.0, SIGMA_MM, (8, 3))
        result = estimate_joint_offsets(nominal, touches_from_arrays(joints, points, SIGMA_MM))
        assert result.ok
        errors.append(_estimated_deg(result) - np.degrees(offsets))
        sigmas.append(_sigmas_deg(result))
        sigma0.append(result.posterior_sigma0)
    rmse = np.sqrt(np.mean(np.square(errors), axis=0))
    predicted = np.mean(sigmas, axis=0)
    np.testing.assert_allclose(rmse / predicted, 1.0, atol=0.25)
    assert float(np.sqrt(np.mean(np.square(sigma0)))) == pytest.approx(1.0, abs=0.1)


def test_wrist_roll_with_the_tool_on_its_axis_is_not_identifiable() -> None:
    nominal = RobotModel.load(ROBOT_FILES["rm101"])  # tool 100 mm along the roll axis
    assert nominal.tool.xyz[:2] == (0.0, 0.0)
    rng = np.random.default_rng(5)
    truth, offsets = _truth(nominal, rng)
    result = _estimate(nominal, truth, rng, 6, 0.0)
    assert result.ok
    roll = result.offsets[-1]
    assert (roll.joint, roll.name, roll.link) == (5, "wrist_roll", "link5")
    assert not roll.identifiable and roll.offset_deg is None and roll.sigma_deg is None
    assert "axis" in roll.reason
    # The calibrated model keeps the nominal roll offset; the others are the truth's.
    assert result.calibrated.links[-1].theta_offset == nominal.links[-1].theta_offset
    np.testing.assert_allclose(_estimated_deg(result)[:4], np.degrees(offsets[:4]), atol=1e-8)
    asked = estimate_joint_offsets(nominal, touches_from_arrays(*_touches(truth, rng, 4, 0.0)),
                                   joints=[5])
    assert not asked.ok and not asked.offsets[0].identifiable
    assert "axis" in asked.offsets[0].reason


def test_puma_wrist_centre_hides_the_three_wrist_joints() -> None:
    nominal = RobotModel.load(ROBOT_FILES["puma560"])  # tool point at the wrist centre
    rng = np.random.default_rng(3)
    truth, offsets = _truth(nominal, rng)
    result = _estimate(nominal, truth, rng, 6, 0.0)
    assert [offset.identifiable for offset in result.offsets] == [True] * 3 + [False] * 3
    np.testing.assert_allclose(_estimated_deg(result)[:3], np.degrees(offsets[:3]), atol=1e-8)


def test_touches_at_one_configuration_leave_joints_confounded(rm101: RobotModel) -> None:
    """Three touches at the same joint readings give three equations for four offsets."""
    joints = np.radians([[10.0, 20.0, -30.0, 15.0, 0.0]] * 3)
    points = forward_batch(rm101, joints)[:, :3, 3]
    result = estimate_joint_offsets(rm101, touches_from_arrays(joints, points))
    confounded = [offset for offset in result.offsets[:4] if not offset.identifiable]
    assert confounded and all("combination" in offset.reason for offset in confounded)
    assert all(offset.offset_deg is None for offset in confounded)


def test_too_few_touches_nan_and_wrong_length_are_clear_errors(rm101: RobotModel) -> None:
    joints = np.radians([[10.0, 20.0, -30.0, 15.0, 0.0], [40.0, 0.0, 30.0, -15.0, 0.0]])
    points = forward_batch(rm101, joints)[:, :3, 3]
    with pytest.raises(JointOffsetError, match="needs at least 2 touches"):
        estimate_joint_offsets(rm101, touches_from_arrays(joints[:1], points[:1]))
    puma = _off_axis("puma560")
    puma_joints = np.zeros((2, 6))
    with pytest.raises(JointOffsetError, match=r"6 joint offset.*at least 3 touches"):
        estimate_joint_offsets(puma, touches_from_arrays(
            puma_joints, forward_batch(puma, puma_joints)[:, :3, 3]))
    nan_point = Touch(tuple(joints[0]), (1.0, math.nan, 2.0), line=7)
    with pytest.raises(JointOffsetError, match=r"line 7.*finite"):
        estimate_joint_offsets(rm101, [nan_point, *touches_from_arrays(joints, points)])
    short = Touch((0.1, 0.2, 0.3, 0.4), (1.0, 2.0, 3.0), line=9)
    with pytest.raises(JointVectorError, match=r"line 9.*4 value.*5 joints"):
        estimate_joint_offsets(rm101, [short, *touches_from_arrays(joints, points)])
    with pytest.raises(JointOffsetError, match="joint 6 does not exist"):
        estimate_joint_offsets(rm101, touches_from_arrays(joints, points), joints=[1, 6])


def test_touch_file_parsing(rm101: RobotModel) -> None:
    text = ("# touches of the RM-101\n"
            "j1_deg,j2_deg,j3_deg,j4_deg,j5_deg,x_mm,y_mm,z_mm,sigma_mm\n"
            "\n"
            "10, 20, -30, 15, 0, 300.5, 20.25, 400, 0.05  # the chuck\n"
            "0,0,0,0,0,450,0,250,\n")
    touches = parse_touches(text, rm101)
    assert [touch.line for touch in touches] == [4, 5]
    assert touches[0].joints_rad == pytest.approx(tuple(np.radians([10, 20, -30, 15, 0])))
    assert touches[0].point_mm == (300.5, 20.25, 400.0)
    assert (touches[0].sigma_mm, touches[1].sigma_mm) == (0.05, 0.1)
    without_sigma = parse_touches(",".join(touch_header(rm101, with_sigma=False))
                                  + "\n0,0,0,0,0,1,2,3\n", rm101)
    assert without_sigma[0].sigma_mm == 0.1


@pytest.mark.parametrize(("line", "message"), [
    ("10,20,-30,15,300,20,400,0.1", r"line 3: 8 values where the header has 9.*5 joint angles"),
    ("10,20,-30,15,0,300,abc,400,0.1", r"line 3: column y_mm: 'abc' is not a number"),
    ("10,20,-30,15,0,300,nan,400,0.1", r"line 3: column y_mm: 'nan' is not a finite number"),
    ("10,20,-30,15,0,300,20,400,0", r"line 3: sigma_mm 0.0 must be positive"),
])
def test_bad_touch_lines_name_their_line(rm101: RobotModel, line: str, message: str) -> None:
    text = "j1_deg,j2_deg,j3_deg,j4_deg,j5_deg,x_mm,y_mm,z_mm,sigma_mm\n# comment\n" + line
    with pytest.raises(TouchFileError, match=message):
        parse_touches(text, rm101, source="t.csv")


def test_bad_touch_headers(rm101: RobotModel) -> None:
    with pytest.raises(TouchFileError, match=r"line 2: the header names 6 joint column.*5 joints"):
        parse_touches("#\nj1_deg,j2_deg,j3_deg,j4_deg,j5_deg,j6_deg,x_mm,y_mm,z_mm\n", rm101)
    with pytest.raises(TouchFileError, match="line 1: the header 'a,b' is not j1_deg"):
        parse_touches("a,b\n", rm101)
    with pytest.raises(TouchFileError, match="no header"):
        parse_touches("# nothing\n", rm101)


def _write_touch_file(path: Path, model: RobotModel, joints: np.ndarray,
                      points: np.ndarray) -> None:
    rows = [",".join(touch_header(model)), "# written by the test"]
    rows += [",".join(f"{v:.12f}" for v in [*np.degrees(q), *p, SIGMA_MM])
             for q, p in zip(joints, points, strict=True)]
    path.write_text("\n".join(rows) + "\n", encoding="utf-8")


def test_cli_end_to_end(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    nominal = RobotModel.load(ROBOT_FILES["rm101"])
    rng = np.random.default_rng(99)
    truth, offsets = _truth(nominal, rng)
    joints, points = _touches(truth, rng, 8, 0.0)
    touches, out, calibrated = tmp_path / "t.csv", tmp_path / "o.json", tmp_path / "cal.json"
    _write_touch_file(touches, nominal, joints, points)
    status = main(["joint-offsets", "--robot", str(ROBOT_FILES["rm101"]), "--touches",
                   str(touches), "--json", str(out), "--calibrated", str(calibrated)])
    assert status == 0
    document = json.loads(out.read_text())
    assert document["format"] == JOINT_OFFSETS_FORMAT
    assert document["converged"] and document["iterations"] >= 2
    assert len(document["residuals_mm"]) == 8 and document["rms_mm"] < 1e-6
    rows = document["offsets"]
    assert [row["joint"] for row in rows] == [1, 2, 3, 4, 5]
    assert [row["link"] for row in rows] == [link.name for link in nominal.links]
    np.testing.assert_allclose([row["offset_deg"] for row in rows[:4]],
                               np.degrees(offsets[:4]), atol=1e-8)
    assert rows[4]["identifiable"] is False and rows[4]["offset_deg"] is None
    assert rows[4]["sigma_deg"] is None and "axis" in rows[4]["reason"]
    model = RobotModel.load(calibrated)
    np.testing.assert_allclose([link.theta_offset for link in model.links[:4]],
                               [link.theta_offset for link in truth.links[:4]], atol=1e-10)
    assert "not identifiable" in capsys.readouterr().out

    status = main(["joint-offsets", "--robot", str(ROBOT_FILES["rm101"]), "--touches",
                   str(touches), "--json", str(out), "--joints", "2,3"])
    assert status == 0
    assert [row["joint"] for row in json.loads(out.read_text())["offsets"]] == [2, 3]


def test_cli_bad_touch_line_is_one_line_with_exit_2(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    touches = tmp_path / "t.csv"
    touches.write_text("j1_deg,j2_deg,j3_deg,j4_deg,j5_deg,x_mm,y_mm,z_mm\n"
                       "0,0,0,0,0,450,0,250\n0,0,0,0,450,0,250\n", encoding="utf-8")
    status = main(["joint-offsets", "--robot", str(ROBOT_FILES["rm101"]), "--touches",
                   str(touches), "--json", str(tmp_path / "o.json")])
    error = capsys.readouterr().err.strip()
    assert status == 2 and "\n" not in error
    assert error.startswith("armcal joint-offsets: error: ") and "t.csv, line 3: 7 values" in error
    status = main(["joint-offsets", "--robot", str(ROBOT_FILES["rm101"]), "--touches",
                   str(touches), "--json", str(tmp_path / "o.json"), "--joints", "1,x"])
    assert status == 2 and "--joints" in capsys.readouterr().err

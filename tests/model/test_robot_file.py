import copy
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from armcal.model.robot import (
    JointVectorError,
    RobotFileError,
    RobotModel,
    parse_joint_list_deg,
)
from tests.conftest import ROBOT_FILES, ROBOTS


def _document() -> dict[str, Any]:
    return json.loads(ROBOT_FILES["rm101"].read_text())


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "robot.json"
    path.write_text(text)
    return path


def _load_error(tmp_path: Path, document: Any) -> RobotFileError:
    path = _write(tmp_path, document if isinstance(document, str) else json.dumps(document))
    with pytest.raises(RobotFileError) as caught:
        RobotModel.load(path)
    message = str(caught.value)
    assert message.startswith(str(path)), message
    return caught.value


@pytest.mark.parametrize("name", sorted(ROBOT_FILES))
def test_shipped_files_load_and_document_their_source(name: str) -> None:
    model = RobotModel.load(ROBOT_FILES[name])
    assert model.source and model.description
    assert model.dof in (5, 6)
    assert all(low < high for low, high in model.limits_rad)


def test_rm101_chain_is_the_documented_one(rm101: RobotModel) -> None:
    assert [link.joint for link in rm101.links] == [
        "body", "shoulder", "elbow", "wrist_pitch", "wrist_roll"]
    assert rm101.links[0].r == 250.0 and rm101.links[0].alpha == pytest.approx(math.pi / 2)
    assert rm101.links[1].l == 200.0 and rm101.links[2].l == 150.0
    assert rm101.links[3].alpha == pytest.approx(math.pi / 2)
    assert rm101.tool.xyz == (0.0, 0.0, 100.0)


def test_not_json(tmp_path: Path) -> None:
    error = _load_error(tmp_path, '{"format": "armcal.robot/1", "links": [')
    assert "not valid JSON" in str(error) and "line 1" in str(error)


def test_file_not_found(tmp_path: Path) -> None:
    with pytest.raises(RobotFileError, match="file not found"):
        RobotModel.load(tmp_path / "nope.json")


def test_missing_field(tmp_path: Path) -> None:
    document = _document()
    del document["links"][1]["limits"]
    error = _load_error(tmp_path, document)
    assert error.field_path == "links[1].limits"
    assert "missing field" in str(error)


def test_missing_format(tmp_path: Path) -> None:
    document = _document()
    del document["format"]
    assert "field 'format': missing field" in str(_load_error(tmp_path, document))


def test_wrong_type(tmp_path: Path) -> None:
    document = _document()
    document["links"][2]["alpha"] = "ninety"
    error = _load_error(tmp_path, document)
    assert "field 'links[2].alpha'" in str(error)
    assert "expected a number" in str(error) and '"ninety"' in str(error)


def test_boolean_is_not_a_number(tmp_path: Path) -> None:
    document = _document()
    document["links"][0]["r"] = True
    assert "links[0].r" in str(_load_error(tmp_path, document))


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity"])
def test_non_finite_literals(tmp_path: Path, literal: str) -> None:
    text = ROBOT_FILES["rm101"].read_text().replace('"r": 250.0', f'"r": {literal}')
    error = _load_error(tmp_path, text)
    assert literal.lstrip("-") in str(error) and "finite" in str(error)


def test_overflowing_number_is_infinite(tmp_path: Path) -> None:
    text = ROBOT_FILES["rm101"].read_text().replace('"l": 200.0', '"l": 1e999')
    error = _load_error(tmp_path, text)
    assert "field 'links[1].l'" in str(error) and "inf" in str(error)


def test_unknown_format_version(tmp_path: Path) -> None:
    document = _document()
    document["format"] = "armcal.robot/9"
    error = _load_error(tmp_path, document)
    assert "'armcal.robot/9'" in str(error) and "armcal.robot/1" in str(error)


def test_inverted_joint_limits(tmp_path: Path) -> None:
    document = _document()
    document["links"][3]["limits"] = [100.0, -100.0]
    error = _load_error(tmp_path, document)
    assert "links[3].limits" in str(error) and "inverted" in str(error)
    assert "100.0" in str(error)


def test_bad_vector_and_duplicate_names(tmp_path: Path) -> None:
    document = _document()
    document["tool"]["xyz"] = [0, 0]
    assert "tool.xyz" in str(_load_error(tmp_path, document))
    document = _document()
    document["links"][1]["name"] = document["links"][0]["name"]
    assert "duplicate" in str(_load_error(tmp_path, document))


def test_top_level_must_be_object(tmp_path: Path) -> None:
    assert "JSON object" in str(_load_error(tmp_path, "[1, 2]"))


def test_wrong_number_of_joints(rm101: RobotModel) -> None:
    with pytest.raises(JointVectorError, match=r"2 value.*5 joints.*body, shoulder"):
        rm101.check_joints([0.0, 1.0])
    with pytest.raises(JointVectorError, match="not a number"):
        parse_joint_list_deg("0,a,0,0,0", rm101)
    with pytest.raises(JointVectorError, match="NaN"):
        rm101.check_joints([0.0, np.nan, 0, 0, 0])


def test_limit_violations_name_joint_and_value(rm101: RobotModel) -> None:
    problems = rm101.limit_violations(np.radians([0, 0, 0, 0, 200]))
    assert len(problems) == 1 and "wrist_roll" in problems[0] and "200.000" in problems[0]


def test_save_load_round_trip_is_exact(tmp_path: Path, shipped_robot: RobotModel) -> None:
    first = tmp_path / "a.json"
    second = tmp_path / "b.json"
    shipped_robot.save(first)
    reloaded = RobotModel.load(first)
    reloaded.save(second)
    assert first.read_text() == second.read_text()
    assert reloaded == RobotModel.load(second)
    for name in shipped_robot.parameter_names():
        assert reloaded.parameter(name) == pytest.approx(shipped_robot.parameter(name), abs=1e-14)


def test_file_values_survive_exactly(tmp_path: Path) -> None:
    document = _document()
    document["links"][1]["alpha"] = 0.123456789
    document["base"]["skew"] = -0.0375
    path = _write(tmp_path, json.dumps(document))
    saved = RobotModel.load(path).to_dict()
    assert saved["links"][1]["alpha"] == 0.123456789
    assert saved["base"]["skew"] == -0.0375


def test_parameters_by_name(rm101: RobotModel) -> None:
    changed = rm101.with_parameter_deltas({"base.twist": 0.01, "link2.l": 0.5})
    assert changed.parameter("base.twist") == pytest.approx(0.01)
    assert changed.parameter("link2.l") == 200.5
    assert rm101.parameter("link2.l") == 200.0
    with pytest.raises(KeyError, match=r"unknown parameter 'link2\.length'"):
        rm101.parameter("link2.length")
    assert len(rm101.parameter_names()) == 2 + 5 * rm101.dof


def test_from_dict_does_not_mutate_input() -> None:
    document = _document()
    snapshot = copy.deepcopy(document)
    RobotModel.from_dict(document)
    assert document == snapshot


@pytest.mark.parametrize("path", sorted(ROBOTS.glob("*.json")), ids=lambda path: path.name)
def test_every_shipped_robot_and_truth_file_loads_and_round_trips(path: Path) -> None:
    model = RobotModel.load(path)
    assert RobotModel.from_dict(json.loads(json.dumps(model.to_dict()))) == model


@pytest.mark.parametrize(("change", "field_path", "suggestion"), [
    (lambda d: d.update(nmae="RM-101"), "", "name"),
    (lambda d: d["links"][0].update(alpah=90), "links[0]", "alpha"),
    (lambda d: d["base"].update(twsit=0.1), "base", "twist"),
    (lambda d: d["tool"].update(xzy=[0, 0, 1]), "tool", "xyz"),
])
def test_a_misspelt_field_is_refused_naming_the_field_meant(
        tmp_path: Path, change: Any, field_path: str, suggestion: str) -> None:
    document = _document()
    change(document)
    error = _load_error(tmp_path, document)
    assert error.field_path == field_path
    assert error.problem.startswith("unknown field '") and \
        error.problem.endswith(f"did you mean '{suggestion}'?")


def test_a_non_finite_number_names_its_field_and_value(tmp_path: Path) -> None:
    text = ROBOT_FILES["rm101"].read_text().replace('"twist": 0.0', '"twist": NaN')
    error = _load_error(tmp_path, text)
    assert error.field_path == "base.twist" and "got number nan" in str(error)


def test_another_format_is_named(tmp_path: Path) -> None:
    document = dict(_document(), format="armcal.rig/1")
    error = _load_error(tmp_path, document)
    assert error.field_path == "format"
    assert "this is an armcal.rig/1 file, not a robot model" in str(error)


@pytest.mark.parametrize(("change", "message"), [
    (lambda d: d["links"][1].update(l=1e308), r"links\[1\]\.l.*100000"),
    (lambda d: d["links"][0].update(alpha=1e5), r"links\[0\]\.alpha.*720"),
    (lambda d: d["base"].update(u=[0, 0, -2e5]), r"base\.u"),
    (lambda d: d.update(links=[dict(d["links"][0], name=f"l{i}") for i in range(60)]),
     "at most 32 links"),
])
def test_magnitudes_no_arm_has_are_refused(change: Any, message: str, tmp_path: Path) -> None:
    document = json.loads(ROBOT_FILES["rm101"].read_text())
    change(document)
    path = tmp_path / "robot.json"
    path.write_text(json.dumps(document))
    with pytest.raises(RobotFileError, match=message):
        RobotModel.load(path)


def test_deeply_nested_json_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "robot.json"
    path.write_text('{"format": "armcal.robot/1", "name": ' + "[" * 5000 + "]" * 5000 + "}")
    with pytest.raises(RobotFileError, match="nests its JSON more than 64 levels"):
        RobotModel.load(path)

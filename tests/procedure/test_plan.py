"""Plans as data: a plan file round trip, each equation's pictures found by what they are
for, and a document that is not a plan refused with its reason."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from armcal.procedure.plan import Plan, PlanError
from armcal.service import load_setup, plan_for


@pytest.fixture(scope="module")
def plan() -> Plan:
    return plan_for(load_setup(None, None, "thesis"))


def test_a_plan_survives_its_file(plan: Plan) -> None:
    assert Plan.from_dict(json.loads(json.dumps(plan.to_dict()))) == plan


def test_each_equation_names_its_pictures(plan: Plan) -> None:
    for axis, kind, roles in (("body", "twist", ("vertical", "first", "second")),
                              ("body", "skew", ("vertical", "first", "second")),
                              ("shoulder", "twist", ("py", "first", "second")),
                              ("elbow", "twist", ("py", "first", "second")),
                              ("elbow", "skew", ("py", "first", "second"))):
        for role in roles:
            step = plan.picture(axis, kind, role)
            assert step is not None and step.kind == "capture"
            assert (step.axis, step.misalignment, step.role) == (axis, kind, role)
    # The shoulder skew has no equation with vertical references (METHOD.md, step 3).
    assert plan.picture("shoulder", "skew", "py") is None
    with pytest.raises(KeyError, match="no py picture for the shoulder skew"):
        plan.picture_id("shoulder", "skew", "py")


def test_the_same_role_on_another_line_is_another_picture(plan: Plan) -> None:
    twist = plan.picture("body", "twist", "first")
    assert twist is not None
    assert plan.picture("body", "twist", "first", reference=twist.reference) == twist
    assert plan.picture("body", "twist", "first", reference="no such line") is None


@pytest.mark.parametrize(("document", "message"), [
    ({"format": "armcal.result/1"},
     r"plan\.json: field 'format': this is an armcal\.result/1 file, not a plan; give a plan "
     "file"),
    ({"format": "armcal.plan/1", "steps": [{"id": "a", "kind": "move", "explanation": "",
                                            "speed": 3}]}, r"steps\[0\]"),
])
def test_what_is_not_a_plan_is_refused(document: object, message: str) -> None:
    with pytest.raises(PlanError, match=message):
        Plan.from_dict(document, source="plan.json")


Change = Callable[[dict[str, Any]], object]


def _plan_error(plan: Plan, change: Change) -> str:
    document = json.loads(json.dumps(plan.to_dict()))
    change(document)
    with pytest.raises(PlanError) as caught:
        Plan.from_dict(document, source="plan.json")
    return str(caught.value).removeprefix("plan.json: ")


@pytest.mark.parametrize(("change", "message"), [
    (lambda d: d.update(stpes=d.pop("steps")), "unknown field 'stpes'; did you mean 'steps'?"),
    (lambda d: d["options"].update(neighbors=True),
     "field 'options': unknown field 'neighbors'; did you mean 'neighbours'?"),
    (lambda d: d["steps"][3].update(explanaton=""),
     "field 'steps[3]': unknown field 'explanaton'; did you mean 'explanation'?"),
])
def test_a_misspelt_field_is_refused_naming_the_field_meant(plan: Plan, change: Change,
                                                            message: str) -> None:
    assert _plan_error(plan, change) == message


@pytest.mark.parametrize(("change", "message"), [
    (lambda d: d["steps"][1].update(frames="10"),
     "field 'steps[1].frames': expected a whole number, got string \"10\""),
    (lambda d: d["steps"][0].update(joints_deg=[0.0, float("nan"), 0.0, 0.0, 0.0]),
     "field 'steps[0].joints_deg[1]': expected a finite number, got number nan"),
    (lambda d: d["steps"][1].update(kind="photo"), "field 'steps[1].kind': expected 'move', "),
    (lambda d: d["steps"][2].update(id=d["steps"][0]["id"]),
     "field 'steps[2].id': duplicate step id"),
    (lambda d: d["steps"][1].update(depends_on=["nowhere"]),
     "field 'steps[1].depends_on[0]': 'nowhere' is no step of the plan"),
    (lambda d: d["options"].update(include_wrist=0),
     "field 'options.include_wrist': expected true or false, got number 0"),
])
def test_a_wrong_value_names_the_field_and_the_value(plan: Plan, change: Change,
                                                     message: str) -> None:
    assert _plan_error(plan, change).startswith(message)


def test_a_step_without_its_misalignment_has_it_from_its_id(plan: Plan) -> None:
    """Steps of armcal 0.1.0 do not name their misalignment; their id does."""
    document = plan.to_dict()
    for step in document["steps"]:
        del step["misalignment"]
    assert Plan.from_dict(document) == plan


def test_a_plan_file_loads(plan: Plan, tmp_path: Path) -> None:
    plan.save(tmp_path / "plan.json")
    assert Plan.load(tmp_path / "plan.json") == plan
    with pytest.raises(PlanError, match=r"nope\.json: file not found"):
        Plan.load(tmp_path / "nope.json")

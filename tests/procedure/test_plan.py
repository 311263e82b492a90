"""Plans as data: a plan file round trip, each equation's pictures found by what they are
for, and a document that is not a plan refused with its reason."""

from __future__ import annotations

import json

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
    ({"format": "armcal.result/1"}, "not an armcal.plan/1 document"),
    ({"format": "armcal.plan/1", "steps": [{"id": "a", "kind": "move", "explanation": "",
                                            "speed": 3}]}, r"steps\[0\]"),
])
def test_what_is_not_a_plan_is_refused(document: object, message: str) -> None:
    with pytest.raises(PlanError, match=message):
        Plan.from_dict(document, source="plan.json")

"""One result type for every method: the same keys in every armcal.result/1 document, a
round trip through the document, and errors that name the file and field."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from armcal.cli import main
from armcal.model.presets import TRUTH_EXAMPLE
from armcal.model.robot import RobotModel
from armcal.service import load_setup
from armcal.solve.result import CalibrationResult, ResultFileError, robot_fingerprint


@pytest.fixture(scope="module")
def documents(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, object]]:
    """`armcal calibrate --sim` by each method, one frame a picture."""
    folder = tmp_path_factory.mktemp("results")
    written = {}
    for method in ("thesis", "lsq"):
        out = folder / f"{method}.json"
        assert main(["calibrate", "--sim", "--truth", str(TRUTH_EXAMPLE), "--frames", "1",
                     "--method", method, "--session", str(folder / method),
                     "--json", str(out)]) == 0
        written[method] = json.loads(out.read_text(encoding="utf-8"))
    return written


def test_both_methods_write_the_same_keys(documents: dict[str, dict[str, object]]) -> None:
    thesis, lsq = documents["thesis"], documents["lsq"]
    assert set(thesis) == set(lsq)
    assert thesis["method"] == "thesis" and lsq["method"] == "lsq"
    # What does not apply to a method is null, not missing.
    assert thesis["misalignment_sigma"] is None and thesis["chi2_per_dof"] is None
    assert lsq["mount_roll_deg"] is None and lsq["residuals"]
    nominal = load_setup(None, None, None).nominal
    assert thesis["robot_fingerprint"] == lsq["robot_fingerprint"] == robot_fingerprint(nominal)


@pytest.mark.parametrize("method", ["thesis", "lsq"])
def test_a_document_round_trips(documents: dict[str, dict[str, object]], method: str) -> None:
    document = documents[method]
    result = CalibrationResult.from_document(document)
    assert json.loads(json.dumps(result.to_document())) == document


def test_fingerprints_tell_robots_apart() -> None:
    nominal = load_setup(None, None, None).nominal
    assert robot_fingerprint(nominal) != robot_fingerprint(RobotModel.load(TRUTH_EXAMPLE))
    assert robot_fingerprint(nominal) == robot_fingerprint(RobotModel.from_dict(nominal.to_dict()))


@pytest.mark.parametrize(("document", "message"), [
    ([], "expected a JSON object"),
    ({"format": "armcal.plan/1"}, "field 'format'.*is it a result file"),
    ({"format": "armcal.result/1", "parameters": [{"name": "x"}]}, "a malformed entry"),
])
def test_unreadable_documents_say_what_is_wrong(document: object, message: str,
                                                tmp_path: Path) -> None:
    with pytest.raises(ResultFileError, match=message):
        CalibrationResult.from_document(document, source="result.json")

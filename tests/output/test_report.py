"""The report: one HTML file that needs no network (styles inline, figures embedded), with the
session's rig, plan, pictures, residuals and the simulated validation; a PDF that renders
(checked by rendering its pages with PDFium)."""

from __future__ import annotations

import base64
import json
import re
from pathlib import Path

import numpy as np
import pypdfium2
import pytest

from armcal.cli import main
from armcal.model.presets import DEFAULT_ROBOT, TRUTH_EXAMPLE
from armcal.model.robot import RobotModel
from armcal.output.report import build_report
from armcal.solve.result import CalibrationResult


@pytest.fixture(scope="module")
def calibrated_session(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    folder = tmp_path_factory.mktemp("report")
    result = folder / "result.json"
    assert main(["calibrate", "--sim", "--truth", str(TRUTH_EXAMPLE), "--session",
                 str(folder / "session"), "--json", str(result)]) == 0
    return folder / "session", result


@pytest.mark.slow
def test_html_is_self_contained(calibrated_session: tuple[Path, Path]) -> None:
    session, result = calibrated_session
    document = json.loads(result.read_text(encoding="utf-8"))
    text = build_report(document, RobotModel.load(DEFAULT_ROBOT), session=session).html
    # Nothing is fetched: no external links, scripts, styles or images.
    assert not re.search(r"(src|href)\s*=\s*\"(?!data:)", text)
    assert "<script" not in text and "<link" not in text and "url(" not in text
    images = re.findall(r"src=\"data:image/png;base64,([^\"]+)\"", text)
    assert len(images) >= 4  # the chart, sample pictures, residuals
    assert all(base64.b64decode(image).startswith(b"\x89PNG") for image in images)
    for heading in ("Misalignments per joint axis", "Parameters", "Not observable", "Rig",
                    "Plan", "Sample pictures", "Image residuals", "Validation"):
        assert f"<h2>{heading}" in text
    assert "not observable" in text.lower()


@pytest.mark.slow
def test_pdf_renders(calibrated_session: tuple[Path, Path], tmp_path: Path) -> None:
    session, result = calibrated_session
    html, pdf = tmp_path / "report.html", tmp_path / "report.pdf"
    assert main(["report", str(result), "--session", str(session), "--html", str(html),
                 "--pdf", str(pdf)]) == 0
    document = pypdfium2.PdfDocument(str(pdf))
    assert len(document) >= 6
    for index in (0, len(document) - 1):
        page = document[index].render(scale=0.5).to_numpy()
        ink = np.mean(page[..., :3] < 128)
        assert 0.0005 < ink < 0.9  # text or figures on a white page
    document.close()


def test_a_failed_result_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    result = tmp_path / "failed.json"
    failed = CalibrationResult("thesis", False, "the body equation did not converge", {})
    result.write_text(json.dumps(failed.to_document()), encoding="utf-8")
    assert main(["report", str(result), "--html", str(tmp_path / "r.html")]) == 2
    assert "did not converge" in capsys.readouterr().err

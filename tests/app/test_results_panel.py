"""The results panel shows the result document's tables; copy and CSV give the same text."""

from __future__ import annotations

from pathlib import Path

import pytest
from PySide6.QtWidgets import QApplication
from pytestqt.qtbot import QtBot

from app.panels.results import ResultsPanel
from app.state import AppState
from armcal.sim.simulation import SimWorld, acquire_synthetic
from armcal.solve.methods import solve_observations
from armcal.solve.result import CalibrationResult, RejectedMeasurement


def _solved(state: AppState, method: str) -> CalibrationResult:
    world = SimWorld(state.truth, state.setup.rig, seed=3)
    observations = acquire_synthetic(world, state.plan, state.setup.nominal, state.setup.rig,
                                     (0.2, 0.3))
    return solve_observations(state.setup.nominal, state.setup.rig, state.plan, observations,
                              method)


@pytest.mark.parametrize("method", ["thesis", "lsq"])
def test_tables_show_the_document(qtbot: QtBot, state: AppState, method: str) -> None:
    panel = ResultsPanel(state)
    qtbot.addWidget(panel)
    assert not panel.copy_button.isEnabled()
    outcome = _solved(state, method)
    state.set_result(outcome)
    document = outcome.to_document()
    rows = {panel.cell("misalignments", r, 0): r
            for r in range(panel.views["misalignments"].rowCount())}
    assert set(rows) == set(document["misalignments"])
    body = rows["body"]
    assert float(panel.cell("misalignments", body, 1)) == pytest.approx(
        document["misalignments"]["body"]["twist"], abs=1e-4)
    assert panel.cell("misalignments", rows["shoulder"], 3) == "not observable"
    if method == "lsq":
        assert float(panel.cell("misalignments", body, 2)) > 0  # a sigma
    assert panel.views["parameters"].rowCount() == len(document["parameters"])
    reasons = [panel.cell("unobservable", r, 1)
               for r in range(panel.views["unobservable"].rowCount())]
    assert any("body joint" in reason for reason in reasons)
    assert method in panel.summary.text()


def test_copy_and_csv(qtbot: QtBot, state: AppState, tmp_path: Path) -> None:
    panel = ResultsPanel(state)
    qtbot.addWidget(panel)
    state.set_result(_solved(state, "thesis"))
    panel.copy()
    copied = QApplication.clipboard().text()
    assert copied.splitlines()[0].split("\t")[0] == "joint axis"
    target = tmp_path / "tables.csv"
    panel.save_csv(target)
    text = target.read_text(encoding="utf-8")
    assert "# misalignments" in text and "# parameters" in text and "base.twist" in text


def test_failed_solve_says_why(qtbot: QtBot, state: AppState) -> None:
    panel = ResultsPanel(state)
    qtbot.addWidget(panel)
    state.set_result(CalibrationResult("lsq", False, "no light was measured in any picture",
                                       {}))
    assert "no light was measured" in panel.summary.text()
    state.set_result(None)
    assert panel.views["misalignments"].rowCount() == 0


def test_warnings_and_set_aside_lights_are_shown(qtbot: QtBot, state: AppState) -> None:
    panel = ResultsPanel(state)
    qtbot.addWidget(panel)
    state.set_result(CalibrationResult(
        "lsq", True, "", {}, warnings=("session: torn last line",),
        rejected=(RejectedMeasurement("elbow.skew.py", "A3", 30.2, "9 sigma off"),)))
    assert "1 warning(s), 1 light(s) set aside" in panel.summary.text()
    checks = [panel.cell("checks", row, 1) for row in range(panel.views["checks"].rowCount())]
    assert checks == ["session: torn last line", "elbow.skew.py light A3 (30.20 px): 9 sigma off"]

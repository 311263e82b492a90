"""Result tables from result documents, and their CSV and tab-separated text."""

from __future__ import annotations

import csv
import io

from armcal.output.result_tables import (
    all_tables,
    checks_table,
    misalignment_table,
    parameter_table,
    tables_csv,
)
from armcal.solve.result import CalibrationResult, RejectedMeasurement

DOCUMENT = {
    "method": "lsq",
    "misalignments": {"body": {"twist": 0.1234567, "skew": -0.2},
                      "shoulder": {"twist": 0.05, "skew": None}},
    "misalignment_sigma": {"body": {"twist": 0.0011, "skew": 0.0012},
                           "shoulder": {"twist": 0.002, "skew": None}},
    "unobservable": {"shoulder.skew": "not observable: same as a body joint offset"},
    "unobservable_combinations": [{"parameters": ["link1.gamma", "link1.theta_offset"],
                                   "weights": [1, 1], "description": "shoulder skew ..."}],
    "parameters": [{"name": "base.twist", "nominal": 0.0, "value": 0.1234567, "sigma": 0.0011,
                    "unit": "deg", "identifiable": True},
                   {"name": "link1.gamma", "nominal": 0.0, "value": 0.0, "sigma": None,
                    "unit": "deg", "identifiable": False},
                   {"name": "link2.l", "nominal": 200.0, "value": 200.25, "sigma": 0.1,
                    "unit": "mm", "identifiable": True}],
}


def test_misalignments_with_sigma_and_not_observable() -> None:
    table = misalignment_table(DOCUMENT)
    assert table.rows[0] == ("body", "0.1235", "0.0011", "-0.2000", "0.0012")
    assert table.rows[1][3] == "not observable" and table.rows[1][4] == ""


def test_parameters_difference_and_identifiable() -> None:
    rows = parameter_table(DOCUMENT).rows
    assert rows[2][4] == "0.2500"  # identified minus nominal, mm
    assert rows[1][5] == "" and rows[1][6] == "no"


def test_csv_round_trips_through_a_csv_reader() -> None:
    text = tables_csv(list(all_tables(DOCUMENT).items()))
    sections = [s for s in text.split("# ") if s]
    assert [s.splitlines()[0] for s in sections] == ["misalignments", "parameters",
                                                      "unobservable", "checks"]
    rows = list(csv.reader(io.StringIO(sections[1].split("\n", 1)[1])))
    assert rows[0][0] == "parameter" and rows[1][0] == "base.twist"
    assert misalignment_table(DOCUMENT).to_tsv().splitlines()[1].split("\t")[0] == "body"


def test_the_checks_table_lists_warnings_set_aside_lights_and_the_check() -> None:
    document = CalibrationResult(
        "thesis", True, "", {}, warnings=("session: torn last line",),
        rejected=(RejectedMeasurement("body.twist.first", "A2", 31.5, "9.1 sigma off"),),
        check={"method": "lsq", "ok": False, "reason": "chi-square above the gate"},
    ).to_document()
    rows = checks_table(document).rows
    assert rows == (("warning", "session: torn last line"),
                    ("set aside", "body.twist.first light A2 (31.50 px): 9.1 sigma off"),
                    ("lsq check", "fails: chi-square above the gate"))
    assert "checks" in all_tables(document)

"""The rig editor's core: the tables' rows from a rig, and a new rig from edited rows, with
errors a user can act on."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from armcal.model.presets import camera_model, camera_preset
from armcal.model.rig import Rig
from armcal.views.rig_edit import LightRow, ReferenceRow, edited_rig, rig_rows


@pytest.fixture
def rig() -> Rig:
    return Rig.load(camera_preset("thesis").rig_file)


def _cross_rig() -> Rig:
    return Rig.from_dict({
        "format": "armcal.rig/1", "camera": "thesis",
        "references": [{"name": "A", "kind": "cross", "x_mm": 3000.0, "y_mm": 0.0,
                        "heights_mm": [100.0, 400.0], "horizontal_height_mm": 250.0,
                        "horizontal_half_span_mm": 200.0, "azimuth_deg": 90.0}]})


def _with_cell(rows: list, index: int, **changes: str) -> list:
    edited = list(rows)
    edited[index] = replace(edited[index], **changes)
    return edited


def test_rows_show_the_rig_in_mm(rig: Rig) -> None:
    references, lights = rig_rows(rig)
    assert references[0] == ReferenceRow("A", "plumb", "3000", "0", "5", "1")
    assert [r.name for r in references] == ["A", "B"]
    assert [(light.light_id, light.z_mm) for light in lights[:4]] == [
        ("A1", "100"), ("A2", "280"), ("A3", "460"), ("A4", "640")]
    assert {light.sigma_mm for light in lights} == {"1"}
    assert len(lights) == 8


def test_unchanged_rows_give_the_same_rig(rig: Rig) -> None:
    edit = edited_rig(rig, *rig_rows(rig))
    assert edit.errors == () and edit.rig is not None
    assert edit.rig.targets == rig.targets
    assert edit.rig.to_dict() == rig.to_dict()
    assert edit.rig.camera is rig.camera and edit.rig.mount is rig.mount


def test_moved_reference_and_new_heights_reach_the_targets(rig: Rig, tmp_path: Path) -> None:
    references, lights = rig_rows(rig)
    references = _with_cell(references, 0, x_mm="2900.5", y_mm="-12", height_sigma_mm="0.5")
    lights = _with_cell(lights, 3, z_mm="700")
    edit = edited_rig(rig, references, lights)
    assert edit.rig is not None, edit.errors
    line = edit.rig.reference("A")
    assert [t.position_mm for t in line.targets] == [
        (2900.5, -12.0, 100.0), (2900.5, -12.0, 280.0), (2900.5, -12.0, 460.0),
        (2900.5, -12.0, 700.0)]
    assert {t.sigma_mm for t in line.targets} == {(5.0, 5.0, 0.5)}
    assert edit.rig.reference("B").targets == rig.reference("B").targets
    edit.rig.save(tmp_path / "edited.json")
    assert Rig.load(tmp_path / "edited.json").targets == edit.rig.targets


@pytest.mark.parametrize(("cell", "text", "message"), [
    ("x_mm", "abc", "reference A, x: 'abc' is not a number; type it in mm"),
    ("y_mm", "inf", "reference A, y: 'inf' is not a finite number"),
    ("x_mm", "nan", "reference A, x: 'nan' is not a finite number"),
    ("position_sigma_mm", "0", "reference A, position sigma: must be above 0 mm, got 0"),
    ("height_sigma_mm", "-1", "reference A, height sigma: must be above 0 mm, got -1"),
])
def test_bad_reference_values_are_named(rig: Rig, cell: str, text: str, message: str) -> None:
    references, lights = rig_rows(rig)
    edit = edited_rig(rig, _with_cell(references, 0, **{cell: text}), lights)
    assert edit.rig is None
    assert len(edit.errors) == 1 and edit.errors[0].startswith(message)


def test_heights_must_increase_from_the_bottom(rig: Rig) -> None:
    references, lights = rig_rows(rig)
    edit = edited_rig(rig, references, _with_cell(lights, 2, z_mm="250"))
    assert edit.rig is None
    assert edit.errors == ("light A3: height 250 mm is not above A2 (280 mm); the lights are "
                           "numbered from the bottom, so each must hang higher than the one "
                           "before",)


def test_every_problem_is_reported_at_once(rig: Rig) -> None:
    references, lights = rig_rows(rig)
    references = _with_cell(references, 1, x_mm="")
    lights = _with_cell(_with_cell(lights, 0, z_mm="low"), 7, z_mm="1e999")
    edit = edited_rig(rig, references, lights)
    assert edit.rig is None
    assert [error.split(":")[0] for error in edit.errors] == [
        "light A1, height", "reference B, x", "light B4, height"]


def test_a_cross_reference_keeps_its_pair_at_one_height() -> None:
    cross = _cross_rig()
    references, lights = rig_rows(cross)
    assert [(light.light_id, light.role) for light in lights] == [
        ("A1", "vertical"), ("A2", "vertical"), ("AL", "horizontal"), ("AR", "horizontal")]
    raised = [replace(light, z_mm="300") if light.role == "horizontal" else light
              for light in lights]
    edit = edited_rig(cross, references, raised)
    assert edit.rig is not None, edit.errors
    assert edit.rig.reference("A").target("AL").position_mm[2] == 300.0
    assert edit.rig.reference_specs[0]["horizontal_height_mm"] == 300.0
    uneven = _with_cell(lights, 3, z_mm="260")
    edit = edited_rig(cross, references, uneven)
    assert edit.rig is None
    assert edit.errors == ("lights AL and AR of cross reference A hang at one height; got 250 "
                           "and 260 mm, make them equal",)


def test_a_rig_without_file_specs_cannot_be_rewritten(rig: Rig) -> None:
    bare = Rig(camera_model("thesis"), rig.mount, rig.references)
    edit = edited_rig(bare, *rig_rows(bare))
    assert edit.rig is None and "open a rig file" in edit.errors[0]


def test_rows_of_other_references_are_refused(rig: Rig) -> None:
    references, lights = rig_rows(rig)
    edit = edited_rig(rig, [references[0]], lights)
    assert edit.rig is None and "revert the editor" in edit.errors[0]
    stranger = [*references[:1], replace(references[1], name="C")]
    assert edited_rig(rig, stranger, lights).rig is None


def test_light_rows_keep_their_order_per_reference(rig: Rig) -> None:
    references, lights = rig_rows(rig)
    shuffled: list[LightRow] = lights[4:] + lights[:4]
    edit = edited_rig(rig, references, shuffled)
    assert edit.rig is not None and edit.rig.targets == rig.targets

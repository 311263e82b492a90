"""Editing a rig as the set-up panel's tables show it: each reference's position and taped
uncertainties, each light's height. The tables hold text; `edited_rig` reads it back,
checks it and builds the new Rig, or says what to fix. Qt-free.

A reference's name is not edited here: the lights are named after it and the plan names
the references it uses (A and B)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

from armcal.model.rig import Rig, RigFileError


@dataclass(frozen=True)
class ReferenceRow:
    """One reference as the editor shows it: mm, as text."""

    name: str
    kind: str
    x_mm: str
    y_mm: str
    position_sigma_mm: str  # where the line hangs, taped on the floor (1 sigma)
    height_sigma_mm: str  # each light's taped height along the line (1 sigma)


@dataclass(frozen=True)
class LightRow:
    """One light: its height along the line (mm, text) and its taped height sigma, which the
    rig file keeps per reference (shown, edited on the reference's row)."""

    reference: str
    light_id: str
    z_mm: str
    sigma_mm: str
    role: str  # "vertical" (on the plumb line) or "horizontal" (a cross reference's pair)


@dataclass(frozen=True)
class RigEdit:
    """The edited rig, or None with one message per problem (what, which value, what to do)."""

    rig: Rig | None
    errors: tuple[str, ...] = ()


def _text(value: float) -> str:
    """A length as the editor shows it: up to three decimals, no trailing zeros."""
    text = f"{value:.3f}".rstrip("0").rstrip(".")
    return "0" if text == "-0" else text


def rig_rows(rig: Rig) -> tuple[list[ReferenceRow], list[LightRow]]:
    """The rows of the editor's reference and light tables for `rig`."""
    references, lights = [], []
    for reference in rig.references:
        foot = reference.vertical_targets[0]  # every light of the line hangs above (x, y)
        references.append(ReferenceRow(
            reference.name, reference.kind, _text(foot.position_mm[0]),
            _text(foot.position_mm[1]), _text(foot.sigma_mm[0]), _text(foot.sigma_mm[2])))
        lights += [LightRow(reference.name, target.id, _text(target.position_mm[2]),
                            _text(target.sigma_mm[2]), target.role)
                   for target in reference.targets]
    return references, lights


def _number(text: str, what: str, errors: list[str]) -> float | None:
    try:
        value = float(text.strip())
    except ValueError:
        errors.append(f"{what}: {text.strip()!r} is not a number; type it in mm, e.g. 250")
        return None
    if not math.isfinite(value):
        errors.append(f"{what}: {text.strip()!r} is not a finite number; type it in mm")
        return None
    return value


def _spec(row: ReferenceRow, old: dict[str, Any], lights: Sequence[LightRow],
          errors: list[str]) -> dict[str, Any]:
    spec = dict(old)
    where = f"reference {row.name}"
    for key, text, label in (("x_mm", row.x_mm, "x"), ("y_mm", row.y_mm, "y")):
        value = _number(text, f"{where}, {label}", errors)
        if value is not None:
            spec[key] = value
    for key, text, label in (("position_sigma_mm", row.position_sigma_mm, "position sigma"),
                             ("height_sigma_mm", row.height_sigma_mm, "height sigma")):
        value = _number(text, f"{where}, {label}", errors)
        if value is not None and value <= 0:
            errors.append(f"{where}, {label}: must be above 0 mm, got {_text(value)}; give the "
                          "1-sigma uncertainty of the taped value")
        elif value is not None:
            spec[key] = value
    line = [light for light in lights if light.role == "vertical"]
    heights: list[float] = []
    below: tuple[str, float] | None = None
    for light in line:
        value = _number(light.z_mm, f"light {light.light_id}, height", errors)
        if value is None:
            below = None
            continue
        if below is not None and value <= below[1]:
            errors.append(
                f"light {light.light_id}: height {_text(value)} mm is not above {below[0]} "
                f"({_text(below[1])} mm); the lights are numbered from the bottom, so each "
                "must hang higher than the one before")
        heights.append(value)
        below = (light.light_id, value)
    if len(line) < 2:
        errors.append(f"{where}: a plumb line needs at least two lights, it has {len(line)}")
    spec["heights_mm"] = heights
    pair = [light for light in lights if light.role == "horizontal"]
    if pair:
        values = [_number(light.z_mm, f"light {light.light_id}, height", errors)
                  for light in pair]
        known = [value for value in values if value is not None]
        if len(known) == len(pair) and len(set(known)) > 1:
            errors.append(f"lights {' and '.join(light.light_id for light in pair)} of cross "
                          f"reference {row.name} hang at one height; got "
                          f"{' and '.join(_text(v) for v in known)} mm, make them equal")
        elif len(known) == len(pair):
            spec["horizontal_height_mm"] = known[0]
    return spec


def edited_rig(rig: Rig, references: Sequence[ReferenceRow],
               lights: Sequence[LightRow]) -> RigEdit:
    """`rig` with the references and lights of the editor's tables (same references, same
    order; camera and mount kept); the errors when a value cannot be used."""
    errors: list[str] = []
    if not rig.reference_specs:
        return RigEdit(None, ("this rig was not read from a rig file, so its references "
                              "cannot be rewritten; open a rig file first",))
    old_specs = {str(spec.get("name")): spec for spec in rig.reference_specs}
    unknown = [row.name for row in references if row.name not in old_specs]
    if unknown or len(references) != len(old_specs):
        return RigEdit(None, (f"the edited references {[r.name for r in references]} are not "
                              f"the rig's {list(old_specs)}; revert the editor to the rig",))
    specs = [_spec(row, old_specs[row.name], [light for light in lights
                                              if light.reference == row.name], errors)
             for row in references]
    if errors:
        return RigEdit(None, tuple(errors))
    try:
        loaded = Rig.from_dict({**rig.to_dict(), "references": specs}, source="the edited rig")
    except RigFileError as error:
        return RigEdit(None, (str(error),))
    # The camera and mount objects stay the very ones of `rig` (no trip through degrees).
    return RigEdit(replace(rig, references=loaded.references,
                           reference_specs=loaded.reference_specs))

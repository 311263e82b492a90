"""The tables of a result document (armcal.result/1) as rows of text, for the GUI's results
panel, its copy and CSV buttons, and reports: misalignments per joint axis with sigma, every
parameter nominal vs identified, and what is not observable with the reason."""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Final

MISALIGNMENT_HEADER: Final = ("joint axis", "twist (deg)", "twist sigma (deg)", "skew (deg)",
                              "skew sigma (deg)")
PARAMETER_HEADER: Final = ("parameter", "unit", "nominal", "identified", "difference", "sigma",
                           "identifiable")
TRUTH_HEADER: Final = ("true twist (deg)", "true skew (deg)")
KINDS: Final = ("twist", "skew")
UNOBSERVABLE_HEADER: Final = ("what", "why")
CHECKS_HEADER: Final = ("check", "what")


@dataclass(frozen=True)
class Table:
    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]

    def to_csv(self) -> str:
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(self.header)
        writer.writerows(self.rows)
        return buffer.getvalue()

    def to_tsv(self) -> str:
        """Tab-separated, as spreadsheets paste it."""
        return "\n".join("\t".join(row) for row in (self.header, *self.rows)) + "\n"


def _number(value: Any, digits: int) -> str:
    return "" if value is None else f"{float(value):.{digits}f}"


def _sigma(value: Any) -> str:
    """A sigma to `digits` decimals, or to two significant digits when that would show 0."""
    if value is None:
        return ""
    return f"{float(value):.4f}" if abs(float(value)) >= 0.001 else f"{float(value):.2g}"


def misalignment_table(document: dict[str, Any],
                       truth_deg: dict[str, dict[str, float]] | None = None) -> Table:
    """One row per joint axis; "not observable" where the solver gave no value. With
    `truth_deg` (a simulated run's true misalignments), the true twist and skew at the end."""
    sigmas = document.get("misalignment_sigma") or {}
    rows = []
    for axis, kinds in document.get("misalignments", {}).items():
        row = [axis]
        for kind in ("twist", "skew"):
            value = kinds.get(kind)
            row.append("not observable" if value is None else _number(value, 4))
            row.append(_sigma((sigmas.get(axis) or {}).get(kind)))
        if truth_deg is not None:
            row += [_number((truth_deg.get(axis) or {}).get(kind), 4) for kind in KINDS]
        rows.append(tuple(row))
    header = MISALIGNMENT_HEADER + (TRUTH_HEADER if truth_deg is not None else ())
    return Table(header, tuple(rows))


def parameter_table(document: dict[str, Any]) -> Table:
    rows = []
    for entry in document.get("parameters", []):
        nominal, value = entry.get("nominal"), entry.get("value")
        difference = None if nominal is None or value is None else value - nominal
        digits = 5 if entry.get("unit") == "deg" else 4
        rows.append((str(entry["name"]), str(entry.get("unit", "")), _number(nominal, digits),
                     _number(value, digits), _number(difference, digits),
                     _number(entry.get("sigma"), digits),
                     "yes" if entry.get("identifiable") else "no"))
    return Table(PARAMETER_HEADER, tuple(rows))


def unobservable_table(document: dict[str, Any]) -> Table:
    """Each unobservable misalignment with its reason, then each unobservable combination."""
    rows = [(str(name), str(reason)) for name, reason in
            (document.get("unobservable") or {}).items()]
    for combination in document.get("unobservable_combinations") or []:
        rows.append((" + ".join(combination.get("parameters", [])),
                     str(combination.get("description", ""))))
    return Table(UNOBSERVABLE_HEADER, tuple(rows))


def checks_table(document: dict[str, Any]) -> Table:
    """What the solve warns of and every measurement it set aside (step, light, px, why)."""
    rows = [("warning", str(text)) for text in document.get("warnings") or []]
    rows += [("set aside", f"{entry.get('step_id')} light {entry.get('light')} "
                           f"({_number(entry.get('residual_px'), 2)} px): {entry.get('reason')}")
             for entry in document.get("rejected") or []]
    check = document.get("check")
    if isinstance(check, dict):
        rows.append((f"{check.get('method')} check",
                     "fits" if check.get("ok") else f"fails: {check.get('reason')}"))
    return Table(CHECKS_HEADER, tuple(rows))


def all_tables(document: dict[str, Any],
               truth_deg: dict[str, dict[str, float]] | None = None) -> dict[str, Table]:
    return {"misalignments": misalignment_table(document, truth_deg),
            "parameters": parameter_table(document),
            "unobservable": unobservable_table(document),
            "checks": checks_table(document)}


def tables_csv(tables: Sequence[tuple[str, Table]]) -> str:
    """Several tables in one CSV file, each under a line with its name."""
    return "\n".join(f"# {name}\n{table.to_csv()}" for name, table in tables)

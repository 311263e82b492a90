"""The documentation: the command reference is what the parsers say, every command is described
somewhere, every relative link leads to a file (and heading) that exists, and the README stays
short."""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
from functools import cache
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
README = ROOT / "README.md"
REFERENCE = DOCS / "commands.md"
SCRIPT = ROOT / "scripts" / "command_reference.py"
REGENERATE = "python scripts/command_reference.py"
MAX_README_LINES = 250
PAGES = [README, *sorted(DOCS.glob("*.md"))]

LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
FENCE = re.compile(r"^(```|~~~).*?^\1[^\n]*$", re.MULTILINE | re.DOTALL)
HEADING = re.compile(r"^#{1,6}\s+(.+?)\s*#*\s*$", re.MULTILINE)


@cache
def reference_script() -> ModuleType:
    """scripts/command_reference.py as a module (scripts/ is not a package)."""
    spec = importlib.util.spec_from_file_location("command_reference", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@cache
def sections() -> dict[str, str]:
    """What the parsers say: command -> its section of docs/commands.md."""
    script = reference_script()
    return dict(script.sections(script.build_parser()))


def prose(path: Path) -> str:
    """A page without its fenced code blocks (a link there is an example, not a link)."""
    return FENCE.sub("", path.read_text(encoding="utf-8"))


def anchors(path: Path) -> set[str]:
    """The anchors a Markdown renderer gives a page's headings (GitHub's rule: lower case,
    punctuation dropped, spaces to hyphens, repeats numbered)."""
    found: set[str] = set()
    for heading in HEADING.findall(prose(path)):
        text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading).lower()
        slug = "".join(c for c in text if c.isalnum() or c in " -_").replace(" ", "-")
        candidate, number = slug, 0
        while candidate in found:
            number += 1
            candidate = f"{slug}-{number}"
        found.add(candidate)
    return found


def test_the_command_reference_is_up_to_date() -> None:
    written = REFERENCE.read_text(encoding="utf-8") if REFERENCE.exists() else ""
    problems = reference_script().stale(written, sections()) if written else [
        f"{REFERENCE.relative_to(ROOT)} does not exist"]
    assert not problems, (
        "docs/commands.md is stale: " + "; ".join(problems)
        + f". Regenerate it with `{REGENERATE}` from the repository root and commit it.")


def test_the_reference_has_every_command_the_gui_included() -> None:
    names = set(sections())
    assert {"armcal", "armcal calibrate", "armcal study shims", "armcal gui"} <= names, names


def test_the_check_names_the_command_that_differs() -> None:
    script = reference_script()
    parts = sections()
    written = script.render(parts).replace("usage: armcal fk ", "usage: armcal fk [--old] ", 1)
    problems = script.stale(written, parts)
    assert problems == ["`armcal fk` differs from its --help"], problems


def test_the_check_exits_zero_when_up_to_date() -> None:
    result = subprocess.run([sys.executable, str(SCRIPT), "--check"], capture_output=True,
                            text=True, cwd=ROOT, check=False)
    assert result.returncode == 0, result.stderr


def test_every_command_is_described_outside_the_reference() -> None:
    text = " ".join(" ".join(prose(page).split()) for page in PAGES if page != REFERENCE)
    missing = [name for name in sections() if name != "armcal"
               and not re.search(re.escape(name) + r"(?![\w-])", text)]
    assert not missing, (f"commands not mentioned in README.md or docs/ (besides commands.md): "
                         f"{missing}; describe them where they belong")


@pytest.mark.parametrize("page", PAGES, ids=lambda page: str(page.relative_to(ROOT)))
def test_relative_links_lead_to_what_exists(page: Path) -> None:
    broken = []
    for target in LINK.findall(prose(page)):
        if re.match(r"[a-z][a-z0-9+.-]*:", target, re.IGNORECASE):
            continue  # http:, https:, mailto:
        path_text, _, fragment = target.partition("#")
        linked = (page.parent / path_text).resolve() if path_text else page
        if not linked.exists():
            broken.append(f"{target} (no such file)")
        elif fragment and linked.suffix == ".md" and fragment not in anchors(linked):
            broken.append(f"{target} (no heading #{fragment} in {linked.name})")
    assert not broken, f"{page.relative_to(ROOT)}: broken links: {broken}"


def test_the_readme_is_short() -> None:
    lines = len(README.read_text(encoding="utf-8").splitlines())
    assert lines <= MAX_README_LINES, (
        f"README.md has {lines} lines (at most {MAX_README_LINES}); move detail to docs/")

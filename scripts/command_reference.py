"""Write docs/commands.md, the command reference, from the argument parsers.

    python scripts/command_reference.py           rewrite docs/commands.md
    python scripts/command_reference.py --check   exit 1 naming the commands whose section is
                                                  stale (0 when the file is up to date)

Every command and sub-command of `armcal.cli.build_parser()` (those of `armcal.commands.*`
and those registered through the `armcal.commands` entry point group, such as the desktop
application's `gui`) gets a section with its `--help` text, formatted at a fixed width so the
file does not depend on the terminal. Run it from the repository root (or with the repository
on PYTHONPATH).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import sys
import tomllib
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any, Final, cast

ROOT: Final = Path(__file__).resolve().parent.parent
OUTPUT: Final = ROOT / "docs" / "commands.md"
WIDTH: Final = 100  # columns of the help texts, whatever the terminal
REGENERATE: Final = "python scripts/command_reference.py"
HEADER: Final = f"""\
# Command reference

Generated from the argument parsers by `{REGENERATE}`; do not edit it by hand.
`{REGENERATE} --check` and `tests/test_docs.py` fail when it is stale. Each section is the
command's `--help`, formatted at {WIDTH} columns.

Every command exits 0 when it has done its work and 2 with a one-line reason on bad input.
Those that can fail after accepting the input exit 1: `calibrate` and `demo` (the run stopped
or the solve failed), `solve` (the solve failed), `detect` (no usable light in the picture),
`joint-offsets` (nothing estimated, or no convergence), `study` (every run or trial failed)
and `gui --exit-when-done` (the run or the solve failed). [The README](../README.md) tours the
main commands, [the method](method.md) says what they compute and [the file
formats](file-formats.md) what their files hold.
"""


def _fixed_width(parser: argparse.ArgumentParser) -> None:
    """Make `parser` format its help at WIDTH columns, keeping its own formatter class."""
    formatter: Any = parser.formatter_class

    def fixed(prog: str) -> argparse.HelpFormatter:
        return cast(argparse.HelpFormatter, formatter(prog=prog, width=WIDTH))

    parser.formatter_class = fixed
    if hasattr(parser, "color"):  # Python 3.14 colours help on a terminal
        parser.color = False


def _subcommands(parser: argparse.ArgumentParser) -> list[tuple[str, argparse.ArgumentParser]]:
    """The sub-parsers of `parser` in the order its help lists them (aliases left out)."""
    found: list[tuple[str, argparse.ArgumentParser]] = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            listed = [choice.dest for choice in action._get_subactions()]
            named = dict(action.choices)
            found += [(name, named[name]) for name in listed]
            found += [(name, sub) for name, sub in named.items()
                      if name not in listed and all(sub is not s for _, s in found)]
    return found


def walk(parser: argparse.ArgumentParser,
         path: tuple[str, ...] = ()) -> Iterator[tuple[tuple[str, ...], argparse.ArgumentParser]]:
    """(command path, parser) for `parser` and every sub-command below it, depth first."""
    yield path, parser
    for name, sub in _subcommands(parser):
        yield from walk(sub, (*path, name))


@contextlib.contextmanager
def _columns(width: int) -> Iterator[None]:
    """COLUMNS set to `width` while argparse builds the parsers, restored afterwards."""
    before = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = str(width)
    try:
        yield
    finally:
        if before is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = before


def _declared_command_plugins() -> dict[str, str]:
    """The `armcal.commands` entry points pyproject.toml declares (name -> module:function)."""
    try:
        project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    except FileNotFoundError:
        return {}
    points = project.get("project", {}).get("entry-points", {}).get("armcal.commands", {})
    return {str(name): str(value) for name, value in points.items()}


def build_parser() -> argparse.ArgumentParser:
    """`armcal.cli.build_parser()` at a fixed width. A command that pyproject.toml declares
    through the `armcal.commands` entry points but the installed metadata lacks (an install
    older than the checkout) is registered from its declaration, so the reference always
    describes the checkout's commands."""
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from armcal.cli import build_parser as armcal_parser

    with _columns(WIDTH):  # argparse reads the width when it builds sub-commands' usages too
        parser = armcal_parser()
    present = {name for name, _ in _subcommands(parser)}
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, value in sorted(_declared_command_plugins().items()):
        if name not in present:
            module, _, function = value.partition(":")
            getattr(importlib.import_module(module), function)(action)
    for _, sub in walk(parser):
        _fixed_width(sub)
    return parser


def sections(parser: argparse.ArgumentParser) -> dict[str, str]:
    """Command ("armcal", "armcal calibrate", "armcal study shims", ...) -> its section."""
    result = {}
    for path, sub in walk(parser):
        name = " ".join(("armcal", *path))
        summary = _summary(parser, path)
        text = sub.format_help().rstrip() + "\n"
        body = f"{summary}\n\n" if summary else ""
        result[name] = f"## {name}\n\n{body}```text\n{text}```\n"
    return result


def _summary(parser: argparse.ArgumentParser, path: tuple[str, ...]) -> str:
    """The one-line help the parent lists the command with."""
    if not path:
        return ""
    parent = parser
    for name in path[:-1]:
        parent = dict(_subcommands(parent))[name]
    for action in parent._actions:
        if isinstance(action, argparse._SubParsersAction):
            for choice in action._get_subactions():
                if choice.dest == path[-1] and choice.help:
                    text = " ".join(str(choice.help).split())
                    return text[0].upper() + text[1:] + ("" if text.endswith(".") else ".")
    return ""


def render(parts: dict[str, str]) -> str:
    """The whole page: header, an index of the commands, then the sections."""
    index = "\n".join(f"- [`{name}`](#{_anchor(name)})" for name in parts)
    return HEADER + "\n" + index + "\n\n" + "\n".join(parts.values())


def _anchor(heading: str) -> str:
    """The anchor a Markdown renderer (GitHub's rule) gives a heading of plain words."""
    kept = "".join(c for c in heading.lower() if c.isalnum() or c in " -_")
    return kept.replace(" ", "-")


def split_sections(text: str) -> dict[str, str]:
    """A written page's sections by command (the inverse of `render`, for --check)."""
    found: dict[str, str] = {}
    name = ""
    for line in text.splitlines(keepends=True):
        if line.startswith("## "):
            name = line[3:].strip()
            found[name] = ""
        if name:
            found[name] += line
    return {key: value.rstrip("\n") + "\n" for key, value in found.items()}


def stale(written: str, parts: dict[str, str]) -> list[str]:
    """What differs between the written page and the parsers, one line per command (empty
    when the page is up to date)."""
    if written == render(parts):
        return []
    have = split_sections(written)
    want = {key: value.rstrip("\n") + "\n" for key, value in parts.items()}
    problems = [f"`{name}` is missing from {OUTPUT.name}" for name in want if name not in have]
    problems += [f"`{name}` is in {OUTPUT.name} but no longer a command"
                 for name in have if name not in want]
    problems += [f"`{name}` differs from its --help" for name in want
                 if name in have and have[name] != want[name]]
    return problems or ["the header or the index differs"]


def main(argv: Sequence[str] | None = None) -> int:
    options = argparse.ArgumentParser(description="Write docs/commands.md from the parsers.")
    options.add_argument("--check", action="store_true",
                         help="do not write; exit 1 naming the stale commands")
    args = options.parse_args(argv)
    parts = sections(build_parser())
    if args.check:
        written = OUTPUT.read_text(encoding="utf-8") if OUTPUT.exists() else ""
        problems = stale(written, parts) if written else [f"{OUTPUT} does not exist"]
        for problem in problems:
            print(f"docs/commands.md is stale: {problem}", file=sys.stderr)
        if problems:
            print(f"regenerate it with: {REGENERATE}", file=sys.stderr)
            return 1
        print(f"docs/commands.md is up to date ({len(parts)} commands)")
        return 0
    OUTPUT.parent.mkdir(parents=True, exist_ok=True)
    OUTPUT.write_text(render(parts), encoding="utf-8")
    print(f"wrote {OUTPUT.relative_to(ROOT)} ({len(parts)} commands)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

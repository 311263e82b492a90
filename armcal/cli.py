"""The `armcal` command line. Every subcommand has --help, exits non-zero with a one-line reason
on bad input, and writes machine-readable results with --json PATH.

Subcommands live in `armcal.commands.*`; each module has `register(subparsers)` and is found
automatically, so adding a command never edits this file.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from armcal import __version__
from armcal.errors import InputError
from armcal.files import write_json_atomic

RESOURCES = Path(__file__).resolve().parent.parent / "resources"
DEFAULT_ROBOT = RESOURCES / "robots" / "rm101.json"
DEFAULT_RIG = RESOURCES / "rigs" / "rm101.json"


class CommandError(InputError):
    """A problem with the user's arguments that ends the command with a one-line reason."""


def write_json(path: str | Path, document: Any) -> None:
    """Write a JSON result atomically; a failure to write is the user's to fix (path, rights)."""
    try:
        write_json_atomic(path, document)
    except OSError as error:
        raise CommandError(f"cannot write --json {path}: {error.strerror or error}") from None


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="armcal",
        description="ArmCal: joint-axis misalignment calibration of robot arms.",
    )
    parser.add_argument("--version", action="version", version=f"armcal {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    import armcal.commands as package

    for module_info in sorted(pkgutil.iter_modules(package.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"armcal.commands.{module_info.name}")
        module.register(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    handler: Callable[[argparse.Namespace], int] = args.handler
    try:
        return handler(args)
    except InputError as error:
        print(f"armcal {args.command}: error: {error}", file=sys.stderr)
        return 2

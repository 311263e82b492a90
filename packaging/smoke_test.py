"""Smoke test of the built application: run its executable the way a user would, from an
empty folder with no Python environment around it, and check what it writes.

    python packaging/smoke_test.py dist/armcal/armcal

Checks: the version; the subcommands, `gui` among them (entry points in the bundled
metadata); the plan from the bundled robot and rig files (the resources path); a headless
simulated calibration on the bundled truth example with its result file; `gui --help`; and a
scripted simulated run in the window (Qt's offscreen platform) that saves a screenshot. Prints
one line per check and exits non-zero when one fails.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Final

VERSION_FILE: Final = Path(__file__).resolve().parent.parent / "armcal" / "base" / "version.py"
TIMEOUT_S: Final = 600.0
PNG_SIGNATURE: Final = b"\x89PNG\r\n\x1a\n"
CONTENTS: Final = "_internal"  # the spec's contents_directory
BODY_TOLERANCE_DEG: Final = 0.1


class SmokeCheckError(Exception):
    """A check that did not pass, with what was seen."""


def source_version() -> str:
    for line in VERSION_FILE.read_text(encoding="utf-8").splitlines():
        if line.startswith("__version__"):
            return line.split("=", 1)[1].strip().strip("\"'")
    raise SmokeCheckError(f"no __version__ in {VERSION_FILE}")


def clean_environment(**extra: str) -> dict[str, str]:
    """The user's environment without anything that would let the app find the source tree
    or the build's Python (so a pass means the bundle is complete)."""
    environment = {key: value for key, value in os.environ.items()
                   if not key.startswith(("PYTHON", "VIRTUAL_ENV", "QT_"))}
    environment.update(extra)
    return environment


def run(app: Path, arguments: list[str], folder: Path, **environment: str
        ) -> subprocess.CompletedProcess[str]:
    completed = subprocess.run([str(app), *arguments], cwd=folder, capture_output=True,
                               text=True, timeout=TIMEOUT_S,
                               env=clean_environment(**environment), check=False)
    if completed.returncode != 0:
        tail = (completed.stderr or completed.stdout).strip().splitlines()[-5:]
        raise SmokeCheckError(f"`armcal {' '.join(arguments)}` exited {completed.returncode}: "
                           + " | ".join(tail))
    return completed


def read_json(path: Path) -> Any:
    if not path.is_file():
        raise SmokeCheckError(f"{path.name} was not written")
    return json.loads(path.read_text(encoding="utf-8"))


def check_version(app: Path, folder: Path) -> str:
    expected = f"armcal {source_version()}"
    shown = run(app, ["--version"], folder).stdout.strip()
    if shown != expected:
        raise SmokeCheckError(f"--version printed {shown!r}, expected {expected!r}")
    return shown


def check_commands(app: Path, folder: Path) -> str:
    text = run(app, ["--help"], folder).stdout
    missing = [name for name in ("calibrate", "plan", "demo", "gui") if f"    {name} " not in text]
    if missing:
        raise SmokeCheckError(f"--help does not list {', '.join(missing)}")
    return "calibrate, plan, demo and gui listed"


def check_plan(app: Path, folder: Path) -> str:
    out = folder / "plan.json"
    run(app, ["plan", "--json", str(out)], folder)
    steps = read_json(out).get("steps", [])
    if not steps:
        raise SmokeCheckError("the plan has no steps")
    return f"{len(steps)} steps from the bundled RM-101 and rig"


def check_calibration(app: Path, folder: Path) -> str:
    """The bundled truth example has a known body twist and skew (truth minus nominal, deg);
    the frozen run must find them."""
    truth = bundled_resource(app, "robots", "rm101-truth-example.json")
    nominal = bundled_resource(app, "robots", "rm101.json")
    out = folder / "result.json"
    run(app, ["calibrate", "--sim", "--truth", str(truth), "--session",
              str(folder / "session"), "--json", str(out)], folder)
    result = read_json(out)
    if result.get("format") != "armcal.result/1" or result.get("ok") is not True:
        raise SmokeCheckError(f"result format {result.get('format')!r}, ok {result.get('ok')!r}, "
                           f"reason {result.get('reason')!r}")
    found = (result.get("misalignments") or {}).get("body") or {}
    true_base, nominal_base = read_json(truth)["base"], read_json(nominal)["base"]
    for angle in ("twist", "skew"):
        expected_deg = true_base[angle] - nominal_base[angle]
        value = found.get(angle)
        if not isinstance(value, float) or abs(value - expected_deg) > BODY_TOLERANCE_DEG:
            raise SmokeCheckError(f"body {angle} {value!r} deg, the truth has {expected_deg:+.3f} "
                               f"deg (tolerance {BODY_TOLERANCE_DEG} deg)")
    return (f"ok, body twist {found['twist']:+.3f} deg (true {true_base['twist']:+.3f}), skew "
            f"{found['skew']:+.3f} deg (true {true_base['skew']:+.3f}), "
            f"{result.get('images')} images")


def check_gui_help(app: Path, folder: Path) -> str:
    text = run(app, ["gui", "--help"], folder, QT_QPA_PLATFORM="offscreen").stdout
    if "--autorun" not in text:
        raise SmokeCheckError("gui --help does not describe --autorun")
    return "usage shown"


def check_gui_run(app: Path, folder: Path) -> str:
    screenshot = folder / "window.png"
    run(app, ["gui", "--sim", "--autorun", "--exit-when-done", "--screenshot", str(screenshot),
              "--session", str(folder / "gui-session")], folder, QT_QPA_PLATFORM="offscreen")
    if not screenshot.is_file() or screenshot.read_bytes()[:8] != PNG_SIGNATURE:
        raise SmokeCheckError("the window's screenshot was not written as PNG")
    return f"finished, screenshot {screenshot.stat().st_size} bytes"


def bundled_resource(app: Path, *parts: str) -> Path:
    path = app.parent.joinpath(CONTENTS, "resources", *parts)
    if not path.is_file():
        raise SmokeCheckError(f"not in the bundle: {path}")
    return path


CHECKS: Final[tuple[tuple[str, Callable[[Path, Path], str]], ...]] = (
    ("version", check_version),
    ("commands", check_commands),
    ("plan", check_plan),
    ("simulated calibration", check_calibration),
    ("gui --help", check_gui_help),
    ("scripted run in the window", check_gui_run),
)


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python packaging/smoke_test.py dist/armcal/armcal", file=sys.stderr)
        return 2
    app = Path(argv[0]).resolve()
    if not app.is_file():
        print(f"smoke test: no application at {app}; build it with `make package`",
              file=sys.stderr)
        return 2
    failures = 0
    with tempfile.TemporaryDirectory(prefix="armcal-smoke-") as folder:
        for name, check in CHECKS:
            began = time.monotonic()
            try:
                detail = check(app, Path(folder))
            except (SmokeCheckError, subprocess.TimeoutExpired, json.JSONDecodeError) as error:
                failures += 1
                print(f"FAILED {name}: {error}")
                continue
            print(f"ok     {name} ({time.monotonic() - began:.1f} s): {detail}")
    print(f"smoke test of {app}: {len(CHECKS) - failures} passed, {failures} failed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

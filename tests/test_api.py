"""The public API: every name in `armcal.__all__` resolves, importing one core module does not
load the rest, and docs/api.md's example runs and shows the calibration helping."""

from __future__ import annotations

import contextlib
import io
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import armcal

ROOT = Path(__file__).resolve().parent.parent


def test_every_public_name_resolves() -> None:
    for name in armcal.__all__:
        assert getattr(armcal, name) is not None, name
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        _ = armcal.nothing  # type: ignore[attr-defined]


def test_one_core_module_does_not_load_the_api() -> None:
    program = ("import sys, armcal.model.robot; "
               "print(sorted(m for m in sys.modules if m.startswith('armcal.')))")
    loaded = subprocess.run([sys.executable, "-c", program], capture_output=True, text=True,
                            check=True, cwd=ROOT).stdout
    assert "armcal.service" not in loaded and "armcal.sim" not in loaded


@pytest.mark.slow
def test_the_documented_example_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    text = (ROOT / "docs" / "api.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "docs/api.md has no python example"
    monkeypatch.chdir(ROOT)
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        for block in blocks:
            exec(compile(block, "docs/api.md", "exec"), {"__name__": "__docs__"})
    lines = printed.getvalue().splitlines()
    assert any(line.startswith("body") for line in lines)
    rms = {line.split()[0]: float(line.split()[-2]) for line in lines if "RMS tool error" in line}
    assert rms["calibrated"] < rms["nominal"] / 2
    assert os.getcwd() == str(ROOT)

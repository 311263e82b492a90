"""The core imports no Qt, no serial and no driver: checked by import-linter in `make test`
and here, by importing every core module in a clean interpreter."""

import json
import subprocess
import sys
from pathlib import Path

CORE = Path(__file__).resolve().parent.parent / "armcal"
FORBIDDEN = ("PySide6", "pyqtgraph", "serial", "OpenGL", "app", "devices")


def test_core_modules_pull_in_no_gui_serial_or_driver() -> None:
    modules = sorted(
        "armcal." + ".".join(path.relative_to(CORE).with_suffix("").parts)
        for path in CORE.rglob("*.py") if path.name != "__main__.py"
    )
    program = (
        "import importlib, json, sys\n"
        f"for name in {modules!r}:\n"
        "    importlib.import_module(name.removesuffix('.__init__'))\n"
        "print(json.dumps(sorted(sys.modules)))\n"
    )
    result = subprocess.run([sys.executable, "-c", program], capture_output=True, text=True,
                            check=True, cwd=CORE.parent)
    loaded = json.loads(result.stdout)
    offending = [m for m in loaded if m.split(".")[0] in FORBIDDEN]
    assert not offending, f"armcal pulled in {offending}"
    assert len(modules) >= 6


def test_import_linter_contract_holds() -> None:
    linter = Path(sys.executable).parent / "lint-imports"
    result = subprocess.run([str(linter)], capture_output=True, text=True, check=False,
                            cwd=CORE.parent)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "KEPT" in result.stdout and "BROKEN" not in result.stdout

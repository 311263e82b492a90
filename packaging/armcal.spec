# PyInstaller spec of the one-folder application dist/armcal/ (`make package`; run from the
# project folder: pyinstaller packaging/armcal.spec). The executable dist/armcal/armcal is the
# `armcal` console script (armcal.cli:main); `armcal gui` starts the window.
# -*- mode: python -*-

from importlib.metadata import distribution
from pathlib import Path

from PyInstaller.utils.hooks import collect_submodules, copy_metadata

ROOT = Path(SPECPATH).parent  # noqa: F821 (SPECPATH is set by PyInstaller)

# The CLI finds its subcommands by listing armcal.commands and the `gui` command and the
# drivers through entry points; nothing imports them by name, so the analysis cannot see them.
entry_point_modules = sorted({point.module for point in distribution("armcal").entry_points})
hidden_imports = [
    *collect_submodules("armcal"),
    *collect_submodules("app"),
    *collect_submodules("devices"),
    *entry_point_modules,
    "pyqtgraph.opengl",  # the robot 3-D panel
]

analysis = Analysis(  # noqa: F821
    [str(ROOT / "packaging" / "entry_point.py")],
    pathex=[str(ROOT)],
    datas=[
        (str(ROOT / "resources"), "resources"),
        # The armcal.commands / armcal.robots / armcal.cameras entry points live here.
        *copy_metadata("armcal"),
    ],
    hiddenimports=hidden_imports,
    excludes=["tkinter", "PyQt5", "PyQt6", "PySide2", "pytest", "IPython"],
    noarchive=False,
)
pyz = PYZ(analysis.pure)  # noqa: F821
executable = EXE(  # noqa: F821
    pyz,
    analysis.scripts,
    [],
    exclude_binaries=True,
    name="armcal",
    contents_directory="_internal",  # packaging/smoke_test.py looks for resources/ here
    console=True,
    strip=False,
    upx=False,
)
COLLECT(  # noqa: F821
    executable,
    analysis.binaries,
    analysis.datas,
    strip=False,
    upx=False,
    name="armcal",
)

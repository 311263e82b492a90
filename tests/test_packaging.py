"""Desktop integration files: the desktop entry starts the window and names the shipped icon;
the committed icon is what packaging/draw_icon.py draws. (`make package` builds and
smoke-tests the frozen application itself.)"""

from __future__ import annotations

import configparser
import os
import subprocess
import sys
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
ICONS = ROOT / "resources" / "icons"
ICON_SIZE_PX = 256
MEAN_DIFFERENCE_LIMIT = 2.0  # of 255 per channel: anti-aliasing may vary between Qt versions


def desktop_entry() -> configparser.SectionProxy:
    parser = configparser.ConfigParser(interpolation=None)
    parser.read(ROOT / "packaging" / "armcal.desktop", encoding="utf-8")
    return parser["Desktop Entry"]


def test_desktop_entry_starts_the_window_and_names_a_shipped_icon() -> None:
    entry = desktop_entry()
    assert entry["Type"] == "Application"
    assert entry["Exec"].split() == ["armcal", "gui"]
    assert entry["Terminal"] == "false"
    assert (ICONS / f"{entry['Icon']}.svg").is_file()
    assert (ICONS / f"{entry['Icon']}.png").is_file()


def test_committed_icon_is_what_the_script_draws(tmp_path: Path) -> None:
    environment = {**os.environ, "QT_QPA_PLATFORM": "offscreen"}
    subprocess.run([sys.executable, str(ROOT / "packaging" / "draw_icon.py"), str(tmp_path)],
                   check=True, env=environment, capture_output=True, timeout=120)
    drawn = cv2.imread(str(tmp_path / "armcal.png"), cv2.IMREAD_UNCHANGED)
    committed = cv2.imread(str(ICONS / "armcal.png"), cv2.IMREAD_UNCHANGED)
    assert drawn is not None and committed is not None
    assert drawn.shape == committed.shape == (ICON_SIZE_PX, ICON_SIZE_PX, 4)
    difference = np.abs(drawn.astype(float) - committed.astype(float)).mean()
    assert difference < MEAN_DIFFERENCE_LIMIT
    assert committed[ICON_SIZE_PX // 2, ICON_SIZE_PX // 2, 3] == 255  # opaque inside
    assert committed[0, 0, 3] == 0  # transparent outside the rounded square
    for svg in (tmp_path / "armcal.svg", ICONS / "armcal.svg"):
        root = ElementTree.parse(svg).getroot()
        assert root.get("viewBox") == f"0 0 {ICON_SIZE_PX} {ICON_SIZE_PX}"

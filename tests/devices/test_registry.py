"""Drivers are found through entry points: the built-in ones, a third-party package (the
example in tests/plugin_example, made visible as an installed distribution), and a broken
plugin that is skipped with its reason and logged."""

from __future__ import annotations

import json
import logging
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from armcal.acquisition.registry import DriverError, available, create, parameters
from armcal.cli import main
from devices.protocols import MoveState, Robot

EXAMPLE = Path(__file__).resolve().parent.parent / "plugin_example"


@pytest.fixture
def installed_plugins(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """The example package and a broken one as importlib.metadata sees installed packages:
    a dist-info folder with entry_points.txt on sys.path."""
    for name, entry in (("armcal_example_driver", "memory = armcal_example_driver:MemoryRobot"),
                        ("armcal_broken_driver", "broken = armcal_no_such_module:Robot")):
        info = tmp_path / f"{name}-0.1.0.dist-info"
        info.mkdir()
        (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1.0\n",
                                       encoding="utf-8")
        (info / "entry_points.txt").write_text(f"[armcal.robots]\n{entry}\n", encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.syspath_prepend(str(EXAMPLE))
    yield tmp_path
    sys.modules.pop("armcal_example_driver", None)


def test_built_in_drivers_are_registered() -> None:
    robots = {info.name: info for info in available("robot")}
    assert {"sim", "scp1", "ar4", "mycobot280"} <= set(robots)
    assert all(robots[name].loaded for name in ("sim", "scp1", "ar4", "mycobot280"))
    assert "sim" in {info.name for info in available("camera")}
    assert any(p.name == "model" for p in parameters(robots["ar4"]))


def test_a_third_party_driver_is_found_and_works(installed_plugins: Path) -> None:
    robot = create("robot", "memory", address="bench-1", joints=5)
    assert isinstance(robot, Robot) and robot.name == "memory robot bench-1"
    assert robot.move_to(np.radians([1, 2, 3, 4, 5])).state is MoveState.DONE


def test_a_broken_plugin_is_skipped_with_its_reason(installed_plugins: Path,
                                                    caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.WARNING, logger="armcal.acquisition.registry"):
        robots = {info.name: info for info in available("robot")}
    assert not robots["broken"].loaded
    assert "armcal_no_such_module" in robots["broken"].reason
    assert "broken" in caplog.text and "skipped" in caplog.text
    with pytest.raises(DriverError, match="failed to load"):
        create("robot", "broken")
    with pytest.raises(DriverError, match=r"available: .*sim"):
        create("robot", "nonexistent")


def test_devices_command_lists_drivers(installed_plugins: Path, tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "devices.json"
    assert main(["devices", "--json", str(out)]) == 0
    document = json.loads(out.read_text(encoding="utf-8"))
    names = {entry["name"]: entry for entry in document["robots"]}
    assert names["memory"]["loaded"] and not names["broken"]["loaded"]
    assert "NOT LOADED" in capsys.readouterr().out

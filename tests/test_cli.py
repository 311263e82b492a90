import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from armcal.cli import main
from armcal.model.kinematics import forward
from armcal.model.robot import RobotModel
from tests.conftest import ROBOT_FILES

RM101 = str(ROBOT_FILES["rm101"])


def test_fk_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "fk.json"
    assert main(["fk", "--robot", RM101, "--joints", "10,20,-30,40,50", "--json", str(out)]) == 0
    document = json.loads(out.read_text())
    expected = forward(RobotModel.load(RM101), np.radians([10, 20, -30, 40, 50]))
    np.testing.assert_allclose(document["pose"], expected, atol=1e-12)
    assert next(frame["name"] for frame in document["frames"]) == "base"
    assert len(document["frames"]) == 7
    assert "tool position" in capsys.readouterr().out


def test_fk_warns_outside_limits(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["fk", "--robot", RM101, "--joints", "0,0,0,0,270"]) == 0
    assert "wrist_roll" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["fk", "--robot", RM101, "--joints", "1,2"], "2 value(s) but robot"),
        (["fk", "--robot", RM101, "--joints", "1,x,0,0,0"], "'x' is not a number"),
        (["fk", "--robot", "missing.json", "--joints", "0"], "missing.json: file not found"),
        (["sensitivity", "--robot", "missing.json"], "file not found"),
    ],
)
def test_bad_input_is_one_line_and_nonzero(
    arguments: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(arguments) == 2
    error = capsys.readouterr().err.strip()
    assert message in error and "\n" not in error and error.startswith("armcal ")


def test_bad_json_path(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "no-such-dir" / "fk.json"
    assert main(["fk", "--robot", RM101, "--joints", "0,0,0,0,0", "--json", str(out)]) == 2
    assert "cannot write --json" in capsys.readouterr().err


def test_sensitivity_json(tmp_path: Path) -> None:
    out = tmp_path / "s.json"
    assert main(["sensitivity", "--robot", RM101, "--json", str(out)]) == 0
    document = json.loads(out.read_text())
    assert document["angular_to_length_ratio"] > 10
    assert {"parameter", "unit_error", "max_tool_error_mm"} <= set(document["rows"][0])
    assert document["chapter3_q"]["twist"]["at_max_deg"][1] == 0


@pytest.mark.slow
def test_console_script_and_module_help() -> None:
    for command in ([sys.executable, "-m", "armcal", "--help"],
                    [str(Path(sys.executable).parent / "armcal"), "fk", "--help"]):
        result = subprocess.run(command, capture_output=True, text=True, check=False)
        assert result.returncode == 0, result.stderr
        assert "usage:" in result.stdout


@pytest.mark.slow
def test_demo_prints_what_it_did(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "--session", str(tmp_path / "demo")]) == 0
    out = capsys.readouterr().out
    assert "true (deg)  measured (deg)" in out and "not observable" in out
    assert (tmp_path / "demo" / "session.json").exists()

"""Outputs never destroy inputs and are checked before the work starts; Ctrl-C stops the arm,
marks the session and exits 130."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from armcal.acquisition.runner import Runner
from armcal.acquisition.session import Session
from armcal.cli import EXIT_INTERRUPTED, main
from armcal.model.presets import DEFAULT_ROBOT, TRUTH_EXAMPLE


@pytest.fixture
def robot_copy(tmp_path: Path) -> Path:
    copy = tmp_path / "robot.json"
    shutil.copy(DEFAULT_ROBOT, copy)
    return copy


def _one_line_error(capsys: pytest.CaptureFixture[str]) -> str:
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "Traceback" not in error
    return error


def test_an_output_that_is_an_input_is_refused(robot_copy: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    before = robot_copy.read_bytes()
    assert main(["fk", "--robot", str(robot_copy), "--joints", "0,0,0,0,0",
                 "--json", str(robot_copy)]) == 2
    assert "--json" in _one_line_error(capsys) and robot_copy.read_bytes() == before


def test_a_program_is_not_filtered_onto_itself(robot_copy: Path, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    program = tmp_path / "program.txt"
    program.write_text("MOVJ 0 0 0 0 0\n")
    assert main(["filter-program", "--nominal", str(robot_copy), "--calibrated",
                 str(robot_copy), "--in", str(program), "--out", str(program)]) == 2
    assert "also an input" in _one_line_error(capsys)
    assert program.read_text() == "MOVJ 0 0 0 0 0\n"


def test_a_link_to_an_input_is_the_input(robot_copy: Path, tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    link = tmp_path / "link.json"
    link.symlink_to(robot_copy)
    assert main(["fk", "--robot", str(robot_copy), "--joints", "0,0,0,0,0",
                 "--json", str(link)]) == 2
    assert "also an input" in _one_line_error(capsys)


@pytest.mark.parametrize(("where", "message"), [
    ("folder", "is a folder"), ("missing/out.json", "does not exist"),
])
def test_outputs_are_checked_before_the_work(where: str, message: str, tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    target = tmp_path / where
    if where == "folder":
        target.mkdir()
    session = tmp_path / "session"
    assert main(["calibrate", "--sim", "--truth", str(TRUTH_EXAMPLE), "--frames", "1",
                 "--session", str(session), "--json", str(target)]) == 2
    assert message in _one_line_error(capsys)
    assert not session.exists()  # refused before any picture


def test_discarding_a_result_on_dev_null(robot_copy: Path) -> None:
    assert main(["fk", "--robot", str(robot_copy), "--joints", "0,0,0,0,0",
                 "--json", "/dev/null"]) == 0
    assert Path("/dev/null").is_char_device()


def test_ctrl_c_stops_the_arm_marks_the_session_and_exits_130(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    stops: list[str] = []
    pictures = {"taken": 0}
    take, stop = Runner.take, Runner._stop_robot

    def interrupted_at_the_third(self: Runner, *args: object) -> object:
        pictures["taken"] += 1
        if pictures["taken"] == 3:
            raise KeyboardInterrupt
        return take(self, *args)  # type: ignore[arg-type]

    def stopping(self: Runner) -> None:
        stops.append(self.robot.name)
        stop(self)

    monkeypatch.setattr(Runner, "take", interrupted_at_the_third)
    monkeypatch.setattr(Runner, "_stop_robot", stopping)
    folder = tmp_path / "session"
    code = main(["calibrate", "--sim", "--truth", str(TRUTH_EXAMPLE), "--frames", "1",
                 "--session", str(folder), "--json", str(tmp_path / "result.json")])
    assert code == EXIT_INTERRUPTED == 130
    error = capsys.readouterr().err  # the run's progress lines, then the reason
    assert "interrupted (Ctrl-C)" in error.splitlines()[-1] and "Traceback" not in error
    assert stops
    session = Session.open(folder)
    assert session.status == "failed" and "interrupted" in session.status_reason
    assert any(e.get("kind") == "aborted" for e in session.events())
    finished = sum(1 for e in session.events() if e.get("kind") == "step_finished")
    assert 1 <= len(session.observations()) == finished <= 2
    assert main(["calibrate", "--resume", "--session", str(folder), "--json",
                 str(tmp_path / "result.json")]) == 0
    assert json.loads((tmp_path / "result.json").read_text())["ok"]

"""The window's long work as generators, without Qt: a callback-reporting call turned into
yields (and stopped when the generator is closed), and plan making for a changed set-up."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from app.tasks import (
    NewSetup,
    Progress,
    SetupChange,
    SetupFiles,
    SetupRefusedError,
    WorkCancelledError,
    make_setup,
    reports_of,
    returning,
)
from armcal.model.presets import DEFAULT_ROBOT, camera_preset
from armcal.model.robot import RobotModel
from armcal.service import Setup, load_setup

Report = Callable[[int], None]


def _drain(generator: object) -> tuple[list[object], object]:
    """Everything a generator yields, and what it returns."""
    yielded: list[object] = []
    iterator = iter(generator)  # type: ignore[call-overload]
    while True:
        try:
            yielded.append(next(iterator))
        except StopIteration as stop:
            return yielded, stop.value


def test_reports_are_yielded_in_order_and_the_result_returned() -> None:
    def count(report: Report) -> str:
        for number in range(5):
            report(number)
        return "counted"

    assert _drain(reports_of(count, name="count")) == ([0, 1, 2, 3, 4], "counted")


def test_an_exception_of_the_call_is_raised_by_the_generator() -> None:
    def broken(report: Report) -> None:
        report(1)
        raise KeyError("no such light")

    generator = reports_of(broken, name="broken")
    assert next(generator) == 1
    with pytest.raises(KeyError, match="no such light"):
        next(generator)


def test_a_report_waits_until_the_next_value_is_asked_for() -> None:
    """As a generator's yield: the call does not run ahead of its consumer."""
    reached: list[int] = []

    def work(report: Report) -> None:
        for number in range(3):
            reached.append(number)
            report(number)

    generator = reports_of(work, name="lockstep")
    assert next(generator) == 0
    time.sleep(0.2)
    assert reached == [0]
    assert next(generator) == 1
    generator.close()


def test_closing_stops_the_call_at_its_report_and_waits_for_it() -> None:
    ended = threading.Event()
    raised: list[BaseException] = []

    def endless(report: Report) -> None:
        try:
            number = 0
            while True:
                report(number)
                number += 1
        except BaseException as error:
            raised.append(error)
            raise
        finally:
            ended.set()

    generator = reports_of(endless, name="endless")
    assert [next(generator) for _ in range(3)] == [0, 1, 2]
    generator.close()
    assert ended.is_set()  # close returned after the call had ended
    assert len(raised) == 1 and isinstance(raised[0], WorkCancelledError)


def test_work_with_its_own_stop_is_stopped_by_it() -> None:
    stop = threading.Event()
    reports_after_stop: list[int] = []

    def until_stopped(report: Report) -> str:
        number = 0
        while not stop.is_set():
            report(number)
            number += 1
        report(-1)  # dropped: the generator is closed
        reports_after_stop.append(number)
        return "stopped"

    generator = reports_of(until_stopped, name="stoppable", on_close=stop.set)
    assert next(generator) == 0
    generator.close()
    assert stop.is_set() and len(reports_after_stop) == 1


def test_returning_is_a_call_with_nothing_to_report() -> None:
    assert _drain(returning(lambda: 42)) == ([], 42)


@pytest.fixture(scope="module")
def setup() -> Setup:
    return load_setup(None, None, None)


def _made(change: SetupChange, setup: Setup, truth: RobotModel | None = None,
          frames: int = 10) -> tuple[list[Progress], NewSetup]:
    progress, made = _drain(make_setup(change, setup, truth or setup.nominal,
                                       neighbours=True, frames=frames, seed=3))
    assert isinstance(made, NewSetup)
    return progress, made  # type: ignore[return-value]


def test_a_new_plan_of_other_options(setup: Setup) -> None:
    progress, made = _made(SetupChange(neighbours=False), setup)
    assert made.setup is setup and not made.plan.options["neighbours"]
    assert made.plan.options["frames_per_picture"] == 10  # the frames in use are kept
    assert progress == [Progress(0, 1, f"making the plan for {setup.nominal.name}")]
    assert made.world.truth is made.truth is setup.nominal


def test_files_are_loaded_and_an_edited_rig_put_in(setup: Setup, tmp_path: Path) -> None:
    hd = camera_preset("hd")
    truth_file = tmp_path / "truth.json"
    setup.nominal.save(truth_file)
    _, made = _made(SetupChange(files=SetupFiles(camera="hd", truth=str(truth_file))), setup)
    assert made.setup.camera == "hd" and made.setup.rig_file == str(hd.rig_file)
    assert made.truth.to_dict() == setup.nominal.to_dict()
    edited = made.setup.rig
    _, again = _made(SetupChange(files=SetupFiles(robot=str(DEFAULT_ROBOT)), rig=edited),
                     setup)
    assert again.setup.rig is edited and again.setup.rig_file == ""


def test_a_file_that_cannot_be_used_is_refused_with_its_reason(setup: Setup,
                                                                tmp_path: Path) -> None:
    broken = tmp_path / "broken.json"
    broken.write_text("{", encoding="utf-8")
    with pytest.raises(SetupRefusedError, match=f"^{broken}: "):
        _made(SetupChange(files=SetupFiles(robot=str(broken))), setup)


def test_a_plan_that_cannot_be_made_is_refused_with_what_was_asked(setup: Setup) -> None:
    with pytest.raises(SetupRefusedError, match=r"^no plan of 0 frames a picture: "):
        _made(SetupChange(frames=0, refusal="no plan of 0 frames a picture"), setup)

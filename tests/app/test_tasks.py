"""The window's long work as generators, without Qt: a callback-reporting call turned into
yields (and stopped when the generator is closed)."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import pytest

from app.tasks import WorkCancelledError, reports_of, returning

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


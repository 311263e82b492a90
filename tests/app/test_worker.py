"""The one worker: a generator on its own thread, whose yields, result, error and end arrive
as signals on the GUI thread; quit closes the generator at its next yield."""

from __future__ import annotations

import threading
import time
from collections.abc import Generator

from pytestqt.qtbot import QtBot

from app.worker import Worker, WorkerGroup

TIMEOUT_MS = 10_000


def _counting(numbers: int) -> Generator[int, None, str]:
    yield from range(numbers)
    return f"counted {numbers}"


def _heard(worker: Worker) -> list[tuple[str, object, bool]]:
    """Each signal as (name, value, whether it came on this thread)."""
    here = threading.get_ident()
    heard: list[tuple[str, object, bool]] = []
    for name in ("yielded", "returned", "errored"):
        getattr(worker, name).connect(
            lambda value, name=name: heard.append((name, value, threading.get_ident() == here)))
    for name in ("aborted", "finished"):
        getattr(worker, name).connect(
            lambda name=name: heard.append((name, None, threading.get_ident() == here)))
    return heard


def test_yields_then_the_result_then_finished_on_the_gui_thread(qtbot: QtBot) -> None:
    worker = Worker(_counting(3), "count")
    worker.start()
    time.sleep(0.2)  # the work is over before anyone listens: nothing is missed
    heard = _heard(worker)
    qtbot.waitUntil(lambda: worker.is_finished, timeout=TIMEOUT_MS)
    assert heard == [("yielded", 0, True), ("yielded", 1, True), ("yielded", 2, True),
                     ("returned", "counted 3", True), ("finished", None, True)]
    assert not worker.is_running


def test_an_exception_is_errored_not_lost(qtbot: QtBot) -> None:
    def failing() -> Generator[int, None, None]:
        yield 1
        raise ValueError("the camera went away")

    worker = Worker(failing(), "failing")
    heard = _heard(worker)
    worker.start()
    qtbot.waitUntil(lambda: worker.is_finished, timeout=TIMEOUT_MS)
    assert [name for name, _, _ in heard] == ["yielded", "errored", "finished"]
    error = heard[1][1]
    assert isinstance(error, ValueError) and str(error) == "the camera went away"


def test_quit_closes_the_generator_at_its_next_yield(qtbot: QtBot) -> None:
    closed = threading.Event()
    release = threading.Event()

    def held() -> Generator[int, None, str]:
        try:
            yield 0
            release.wait(TIMEOUT_MS / 1000)
            yield 1
            yield 2
            return "never"
        finally:
            closed.set()

    worker = Worker(held(), "held")
    heard = _heard(worker)
    worker.start()
    qtbot.waitUntil(lambda: bool(heard), timeout=TIMEOUT_MS)
    worker.quit()
    assert worker.abort_requested
    release.set()
    qtbot.waitUntil(lambda: worker.is_finished, timeout=TIMEOUT_MS)
    assert closed.is_set()
    assert [name for name, _, _ in heard] == ["yielded", "yielded", "aborted", "finished"]


def test_quit_before_the_start_runs_nothing(qtbot: QtBot) -> None:
    started = threading.Event()

    def work() -> Generator[None, None, None]:
        started.set()
        yield None

    worker = Worker(work(), "never")
    heard = _heard(worker)
    worker.quit()
    worker.start()
    qtbot.waitUntil(lambda: worker.is_finished, timeout=TIMEOUT_MS)
    assert not started.is_set()
    assert [name for name, _, _ in heard] == ["aborted", "finished"]


def test_a_group_forgets_finished_workers_and_joins_the_rest(qtbot: QtBot) -> None:
    group = WorkerGroup()
    quick = group.start(_counting(2), "quick")
    qtbot.waitUntil(lambda: quick.is_finished, timeout=TIMEOUT_MS)
    assert group.count == 0

    def endless() -> Generator[int, None, None]:
        while True:
            time.sleep(0.01)
            yield 0

    aborted: list[bool] = []
    group.start(endless(), "endless", aborted=lambda: aborted.append(True))
    assert group.count == 1
    assert group.shutdown(timeout_s=5.0) == []
    assert Worker.threads_alive() == []
    qtbot.waitUntil(lambda: aborted == [True], timeout=TIMEOUT_MS)


def test_a_group_left_to_finish_waits_without_stopping(qtbot: QtBot) -> None:
    group = WorkerGroup()
    returned: list[object] = []
    group.start(_counting(50), "counting", returned=returned.append)
    assert group.shutdown(timeout_s=5.0, stop=False) == []
    qtbot.waitUntil(lambda: returned == ["counted 50"], timeout=TIMEOUT_MS)


def test_join_is_bounded(qtbot: QtBot) -> None:
    bound_s = 0.2
    release = threading.Event()

    def stuck() -> Generator[int, None, None]:
        release.wait(TIMEOUT_MS / 1000)  # not at a yield: quit cannot reach it
        yield 0

    worker = Worker(stuck(), "stuck")
    worker.start()
    worker.quit()
    began = time.monotonic()
    assert not worker.join(bound_s)
    assert time.monotonic() - began < bound_s + 1.0
    release.set()
    assert worker.join(5.0)
    qtbot.waitUntil(lambda: worker.is_finished, timeout=TIMEOUT_MS)

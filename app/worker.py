"""The one way the window runs long work: a generator that yields its progress and returns its
result, run on a thread of its own by a Worker (napari's thread_worker / GeneratorWorker).
The calibration run, the live picture, plan making, studies, curves and exports all run so;
the generators themselves are Qt-free (app.tasks, app.acquisition)."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Generator
from typing import Any, ClassVar, Final

from PySide6.QtCore import QObject, Signal

JOIN_TIMEOUT_S: Final = 10.0  # a shutdown's bounded wait for a worker asked to stop

Work = Generator[Any, None, Any]


class Worker(QObject):
    """Runs one generator on its own thread. Each value it yields is emitted as `yielded`,
    the value it returns as `returned`, an exception it raises as `errored`; `finished`
    comes last whatever happened. `quit()` asks it to stop: the generator is closed at its
    next yield (its `finally` blocks run) and `aborted` is emitted instead of `returned`.

    Every signal is emitted on the thread that made the worker (the GUI thread): the work's
    reports cross over by one queued Qt signal, so a slot connected right after `start()`
    misses nothing, and slots may change the AppState."""

    yielded = Signal(object)
    returned = Signal(object)
    errored = Signal(object)  # the exception
    aborted = Signal()
    finished = Signal()
    _reported = Signal(str, object)  # (signal name, value), from the work's thread

    # Workers whose `finished` has not been emitted yet: Qt drops the reports still queued
    # for a worker that is deleted, so each keeps itself alive until the last one is out.
    _unfinished: ClassVar[set[Worker]] = set()
    _threads: ClassVar[list[threading.Thread]] = []  # for the tests' check that none is left

    def __init__(self, work: Work, name: str) -> None:
        super().__init__()
        self.name = name
        self._work = work
        self._quit = threading.Event()
        self._finished = False
        # A daemon: a worker stuck on a device past shutdown's bounded wait must not keep
        # the application from exiting.
        self._thread = threading.Thread(target=self._run, name=f"armcal-{name}", daemon=True)
        self._reported.connect(self._deliver)  # queued: this object lives on the GUI thread

    def start(self) -> None:
        Worker._unfinished.add(self)
        Worker._threads.append(self._thread)
        self._thread.start()

    def quit(self) -> None:
        """Ask the work to stop at its next yield; returns at once."""
        self._quit.set()

    @property
    def abort_requested(self) -> bool:
        return self._quit.is_set()

    @property
    def is_running(self) -> bool:
        """The work's thread has not ended."""
        return self._thread.is_alive()

    @property
    def is_finished(self) -> bool:
        """`finished` has been emitted."""
        return self._finished

    def join(self, timeout_s: float = JOIN_TIMEOUT_S) -> bool:
        """Wait at most `timeout_s` for the thread to end (shutdown only: never on a GUI
        path); True when it has."""
        if self._thread.ident is not None:
            self._thread.join(timeout_s)
        return not self._thread.is_alive()

    @classmethod
    def threads_alive(cls) -> list[str]:
        """The names of the worker threads still running (a test's leak check)."""
        cls._threads[:] = [thread for thread in cls._threads if thread.is_alive()]
        return [thread.name for thread in cls._threads]

    # --- the work's thread ----------------------------------------------------------------
    def _run(self) -> None:
        report = self._reported.emit
        try:
            while not self._quit.is_set():
                try:
                    value = next(self._work)
                except StopIteration as stop:
                    report("returned", stop.value)
                    return
                report("yielded", value)
            self._work.close()
            report("aborted", None)
        except Exception as error:  # reported to the GUI, never lost in the thread
            report("errored", error)
        finally:
            report("finished", None)

    # --- the GUI thread -------------------------------------------------------------------
    def _deliver(self, name: str, value: object) -> None:
        if name == "yielded":
            self.yielded.emit(value)
        elif name == "returned":
            self.returned.emit(value)
        elif name == "errored":
            self.errored.emit(value)
        elif name == "aborted":
            self.aborted.emit()
        else:
            self._finished = True
            try:
                self.finished.emit()
            finally:
                Worker._unfinished.discard(self)


Slot = Callable[..., object]


class WorkerGroup(QObject):
    """The workers one owner (the controller, a panel) has started: each started with its
    slots connected, forgotten once finished, and all stopped and joined at shutdown."""

    def __init__(self) -> None:
        super().__init__()
        self._workers: set[Worker] = set()

    def start(self, work: Work, name: str, *, yielded: Slot | None = None,
              returned: Slot | None = None, errored: Slot | None = None,
              aborted: Slot | None = None) -> Worker:
        worker = Worker(work, name)
        for signal, slot in ((worker.yielded, yielded), (worker.returned, returned),
                             (worker.errored, errored), (worker.aborted, aborted)):
            if slot is not None:
                signal.connect(slot)
        worker.finished.connect(self._forget)
        self._workers.add(worker)
        worker.start()
        return worker

    @property
    def count(self) -> int:
        """Workers not finished yet."""
        return len(self._workers)

    def _forget(self) -> None:
        sender = self.sender()
        if isinstance(sender, Worker):
            self._workers.discard(sender)

    def quit_all(self) -> None:
        """Ask every worker to stop at its next yield."""
        for worker in self._workers:
            worker.quit()

    def shutdown(self, timeout_s: float = JOIN_TIMEOUT_S, *, stop: bool = True) -> list[str]:
        """Wait for the workers, `timeout_s` in all, having asked them to stop (`stop`) or
        letting them finish; the names of those still running."""
        if stop:
            self.quit_all()
        deadline = time.monotonic() + timeout_s
        for worker in list(self._workers):
            if worker.join(max(0.0, deadline - time.monotonic())):
                self._workers.discard(worker)
        return sorted(worker.name for worker in self._workers)

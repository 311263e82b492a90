"""Background jobs: one piece of Qt-free work on its own QThread, its progress and its result
reported through Qt signals, cancellable between the work's progress reports. The shim study
is one (run_shim_study reports after every run, and a cancel takes effect there)."""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

from PySide6.QtCore import QThread, Signal

from armcal.model.rig import Rig
from armcal.model.robot import RobotModel
from armcal.procedure.plan import Plan
from armcal.sim.studies import StudyOptions, run_shim_study

# report(done, total, message) and cancel_requested() are handed to the work.
Report = Callable[[int, int, str], None]
CancelRequested = Callable[[], bool]
Work = Callable[[Report, CancelRequested], Any]


class JobCancelledError(Exception):
    """Raised by work that saw a cancel request at one of its progress reports."""


class Job(QThread):
    progressed = Signal(int, int, str)  # done, total, message
    succeeded = Signal(object)  # what the work returned
    failed = Signal(str)  # why, for the user
    cancelled = Signal()

    def __init__(self, work: Work) -> None:
        super().__init__()
        self._work = work
        self._cancel = threading.Event()

    def cancel(self) -> None:
        self._cancel.set()

    @property
    def cancel_requested(self) -> bool:
        return self._cancel.is_set()

    def run(self) -> None:
        try:
            result = self._work(self.progressed.emit, self._cancel.is_set)
        except JobCancelledError:
            self.cancelled.emit()
        except Exception as error:  # reported to the user, never lost in the thread
            self.failed.emit(f"{type(error).__name__}: {error}")
        else:
            self.succeeded.emit(result)


def shim_study_work(nominal: RobotModel, rig: Rig, plan: Plan, options: StudyOptions) -> Work:
    """run_shim_study as a job's work: each finished run is a progress step, and a cancel
    asked for stops the study after the run in hand (the study's document is then not made)."""
    total = len(options.pairs) * options.repeats

    def work(report: Report, cancel_requested: CancelRequested) -> dict[str, Any]:
        done = 0

        def progress(line: str) -> None:
            nonlocal done
            done += 1
            report(done, total, line)
            if cancel_requested():
                raise JobCancelledError

        if cancel_requested():
            raise JobCancelledError
        report(0, total, f"shim study: {len(options.pairs)} tilts x {options.repeats} runs")
        return run_shim_study(nominal, rig, plan, options, progress)

    return work

"""The Export menu: the calibrated robot file, URDF, tables and UR YAML of the result shown,
the report (HTML and PDF), and program filtering; each written by the core on a job thread,
its outcome in the log."""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

from PySide6.QtCore import QObject, Signal
from PySide6.QtGui import QAction
from PySide6.QtWidgets import QFileDialog, QMenu, QWidget

from app.jobs import Job, JobCancelledError, Report
from app.state import AppState
from armcal.base.files import write_atomic
from armcal.output.export import FORMATS, SUFFIXES, calibrated_model, export_text
from armcal.output.program_filter import filter_program_text

TITLES = {"robot": "Calibrated robot file", "urdf": "URDF", "mdh-csv": "Modified-DH table (CSV)",
          "ur-yaml": "UR kinematics (YAML)", "deltas-csv": "Deltas with sigma (CSV)"}


class ExportMenu(QObject):
    finished = Signal(str)  # what was written, or why not
    progressed = Signal(int, int, str)  # done, total, what

    def __init__(self, state: AppState, menu: QMenu, parent: QWidget) -> None:
        super().__init__(parent)
        self.state = state
        self.window = parent
        self.jobs: list[Job] = []
        self.actions: dict[str, QAction] = {}
        for kind in FORMATS:
            self._add(menu, kind, f"{TITLES[kind]}...", partial(self.ask_export, kind))
        menu.addSeparator()
        self._add(menu, "report", "Report (HTML and PDF)...", self.ask_report)
        self._add(menu, "filter", "Filter a program for the calibrated robot...",
                  self.ask_filter)
        menu.addSeparator()
        self.cancel_action = QAction("Cancel the export in progress", self)
        self.cancel_action.triggered.connect(self.cancel)
        self.cancel_action.setEnabled(False)
        menu.addAction(self.cancel_action)
        state.result_changed.connect(self._enable)
        self._enable()

    def _add(self, menu: QMenu, key: str, text: str, slot: Callable[[], Any]) -> None:
        action = QAction(text, self)
        action.triggered.connect(slot)
        menu.addAction(action)
        self.actions[key] = action

    def _enable(self) -> None:
        ok = self.state.result is not None and self.state.result.ok
        for action in self.actions.values():
            action.setEnabled(ok)

    def _run(self, work: Callable[[Report, Callable[[], bool]], str]) -> Job:
        job = Job(work)
        job.succeeded.connect(self.finished.emit)
        job.failed.connect(lambda why: self.finished.emit(f"export failed: {why}"))
        job.cancelled.connect(lambda: self.finished.emit("cancelled; nothing was written"))
        job.progressed.connect(self.progressed.emit)
        job.finished.connect(lambda: self._job_ended(job))
        self.jobs.append(job)
        self.cancel_action.setEnabled(True)
        job.start()
        return job

    def _job_ended(self, job: Job) -> None:
        if job in self.jobs:
            self.jobs.remove(job)
        self.cancel_action.setEnabled(bool(self.jobs))

    def cancel(self) -> None:
        """Stop the running exports at their next step (a program's next target)."""
        for job in self.jobs:
            job.cancel()

    def _document(self) -> dict[str, Any]:
        outcome = self.state.result
        if outcome is None or not outcome.ok:
            raise ValueError("there is no successful result to export yet")
        return outcome.to_document()

    # --- the work (also called directly by tests) ---------------------------------------
    def export(self, kind: str, path: str | Path) -> Job:
        nominal, document = self.state.setup.nominal, self._document()

        def work(report: Report, cancelled: Callable[[], bool]) -> str:
            write_atomic(path, export_text(kind, nominal, document, "the window").encode())
            return f"wrote {path} ({kind})"

        return self._run(work)

    def report(self, html_path: str | Path, pdf_path: str | Path | None) -> Job:
        from armcal.output.report import build_report

        nominal, document = self.state.setup.nominal, self._document()
        session = self.state.session_folder or None

        def work(report: Report, cancelled: Callable[[], bool]) -> str:
            built = build_report(document, nominal, session=session,
                                 study=self.state.study)
            write_atomic(html_path, built.html.encode("utf-8"))
            if pdf_path:
                built.write_pdf(pdf_path)
            return f"wrote the report {html_path}" + (f" and {pdf_path}" if pdf_path else "")

        return self._run(work)

    def filter(self, source: str | Path, target: str | Path) -> Job:
        nominal, document = self.state.setup.nominal, self._document()

        def work(report: Report, cancelled: Callable[[], bool]) -> str:
            calibrated = calibrated_model(nominal, document)
            text = Path(source).read_text(encoding="utf-8")

            def step(done: int, total: int) -> None:
                report(done, total, f"filtering {Path(source).name}: {done}/{total}")
                if cancelled():
                    raise JobCancelledError

            result = filter_program_text(nominal, calibrated, text, str(source), step)
            write_atomic(target, result.text.encode("utf-8"))
            notes = [*result.malformed, *result.flagged]
            return (f"wrote {target}: {result.corrected} target(s) corrected, "
                    f"{len(result.flagged)} flagged, {len(result.malformed)} malformed kept"
                    + ("".join(f"\n  {n}" for n in notes)))

        return self._run(work)

    # --- dialogs ------------------------------------------------------------------------
    def ask_export(self, kind: str) -> None:
        path, _ = QFileDialog.getSaveFileName(self.window, TITLES[kind],
                                              f"calibrated{SUFFIXES[kind]}")
        if path:
            self.export(kind, path)

    def ask_report(self) -> None:
        path, _ = QFileDialog.getSaveFileName(self.window, "Save the report", "report.html",
                                              "HTML (*.html)")
        if path:
            self.report(path, str(Path(path).with_suffix(".pdf")))

    def ask_filter(self) -> None:
        source, _ = QFileDialog.getOpenFileName(self.window, "Program to filter", "",
                                                "Programs (*.csv *.script)")
        if not source:
            return
        target, _ = QFileDialog.getSaveFileName(
            self.window, "Corrected program",
            str(Path(source).with_name(Path(source).stem + "-calibrated" +
                                       Path(source).suffix)))
        if target:
            self.filter(source, target)

    def shutdown(self) -> None:
        for job in list(self.jobs):
            job.wait(60000)

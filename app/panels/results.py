"""The results panel: the misalignment of each joint axis with its sigma, every parameter
nominal vs identified vs difference, and what is not observable and why; copy and CSV."""

from __future__ import annotations

from pathlib import Path

from PySide6.QtWidgets import (
    QApplication,
    QFileDialog,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QTableWidget,
    QTableWidgetItem,
    QTabWidget,
    QVBoxLayout,
    QWidget,
)

from app.state import AppState
from armcal.base.files import write_atomic
from armcal.output.result_tables import Table, all_tables, tables_csv


class ResultsPanel(QWidget):
    def __init__(self, state: AppState, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.state = state
        self.tables: dict[str, Table] = {}
        self.summary = QLabel("No result yet: run the calibration.")
        self.summary.setWordWrap(True)
        self.tabs = QTabWidget()
        self.views: dict[str, QTableWidget] = {}
        for name, title in (("misalignments", "Misalignments"), ("parameters", "Parameters"),
                            ("unobservable", "Not observable"), ("checks", "Checks")):
            view = QTableWidget(0, 0)
            view.setEditTriggers(QTableWidget.EditTrigger.NoEditTriggers)
            view.setAlternatingRowColors(True)
            self.views[name] = view
            self.tabs.addTab(view, title)
        self.copy_button = QPushButton("Copy")
        self.copy_button.setToolTip("copy the shown table, tab-separated")
        self.copy_button.clicked.connect(self.copy)
        self.csv_button = QPushButton("Save CSV...")
        self.csv_button.clicked.connect(self.ask_save_csv)
        buttons = QHBoxLayout()
        buttons.addWidget(self.summary, 1)
        buttons.addWidget(self.copy_button)
        buttons.addWidget(self.csv_button)
        layout = QVBoxLayout(self)
        layout.addLayout(buttons)
        layout.addWidget(self.tabs, 1)
        state.result_changed.connect(self.show_result)
        self.show_result()

    def show_result(self) -> None:
        outcome = self.state.result
        enabled = outcome is not None
        self.copy_button.setEnabled(enabled)
        self.csv_button.setEnabled(enabled)
        if outcome is None:
            self.tables = {}
            for view in self.views.values():
                view.clear()
                view.setRowCount(0)
                view.setColumnCount(0)
            self.summary.setText("No result yet: run the calibration.")
            return
        document = outcome.to_document()
        self.tables = all_tables(document, self.state.result_truth_deg)
        for name, table in self.tables.items():
            view = self.views[name]
            view.clear()
            view.setColumnCount(len(table.header))
            view.setHorizontalHeaderLabels(list(table.header))
            view.setRowCount(len(table.rows))
            for row, values in enumerate(table.rows):
                for column, text in enumerate(values):
                    view.setItem(row, column, QTableWidgetItem(text))
            view.resizeColumnsToContents()
        rms = document.get("residual_rms_px")
        words = [f"{document.get('method', '?')} solve of {document.get('images', 0)} pictures",
                 f"in {outcome.solve_time_s * 1e3:.0f} ms"]
        if rms is not None:
            words.append(f"residual RMS {rms:.3g} px")
        if outcome.warnings or outcome.rejected:
            words.append(f"{len(outcome.warnings)} warning(s), {len(outcome.rejected)} "
                         "light(s) set aside: see Checks")
        self.summary.setText(", ".join(words) if outcome.ok else
                             f"The solve failed: {outcome.reason}")

    def cell(self, table: str, row: int, column: int) -> str:
        item = self.views[table].item(row, column)
        return item.text() if item is not None else ""

    def current_table(self) -> Table | None:
        names = list(self.views)
        return self.tables.get(names[self.tabs.currentIndex()])

    def copy(self) -> None:
        table = self.current_table()
        if table is not None:
            QApplication.clipboard().setText(table.to_tsv())

    def save_csv(self, path: str | Path) -> None:
        text = tables_csv(list(self.tables.items()))
        write_atomic(path, text.encode("utf-8"))

    def ask_save_csv(self) -> None:
        path, _ = QFileDialog.getSaveFileName(self, "Save the result tables", "result.csv",
                                              "CSV files (*.csv)")
        if path:
            try:
                self.save_csv(path)
            except OSError as error:
                self.summary.setText(f"cannot write {path}: {error.strerror or error}")

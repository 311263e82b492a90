"""The main window: docked panels over one AppState and one Controller; menus for files,
runs and views; progress and messages in the status bar; settings kept between runs."""

from __future__ import annotations

from collections.abc import Callable

from PySide6.QtCore import QSettings, Qt
from PySide6.QtGui import QAction, QCloseEvent, QKeySequence
from PySide6.QtWidgets import (
    QDockWidget,
    QFileDialog,
    QLabel,
    QMainWindow,
    QMessageBox,
    QPlainTextEdit,
    QProgressBar,
    QPushButton,
    QWidget,
)

from app.controller import Controller
from app.export_menu import ExportMenu
from app.panels.camera import CameraPanel
from app.panels.plots import PlotsPanel
from app.panels.results import ResultsPanel
from app.panels.robot3d import RobotPanel
from app.panels.sequence import SequencePanel
from app.panels.setup import SetupPanel
from app.panels.teaching import TeachingPanel
from app.state import AppState, RunState

ORGANISATION = "ArmCal"
WIDE_SCREEN = (1900, 1150)  # px: room for every panel side by side
APPLICATION = "ArmCal"


class MainWindow(QMainWindow):
    def __init__(self, state: AppState, controller: Controller, *,
                 settings: QSettings | None = None, quiet: bool = False) -> None:
        super().__init__()
        self.state = state
        self.controller = controller
        self.settings = settings or QSettings(ORGANISATION, APPLICATION)
        self.quiet = quiet  # scripted runs: errors go to the log, not to dialogs
        self.setWindowTitle("ArmCal - joint-axis calibration")
        self.setDockNestingEnabled(True)
        self.panels: dict[str, QWidget] = {}
        self.docks: dict[str, QDockWidget] = {}
        self.camera_panel = CameraPanel(state, controller)
        self.setCentralWidget(self.camera_panel)
        self.panels["camera"] = self.camera_panel
        self.results_panel = ResultsPanel(state)
        self._dock("results", "Results", self.results_panel,
                   Qt.DockWidgetArea.BottomDockWidgetArea)
        self.robot_panel = RobotPanel(state)
        self._dock("robot", "Robot 3-D", self.robot_panel, Qt.DockWidgetArea.RightDockWidgetArea)
        self.sequence_panel = SequencePanel(state, controller)
        self._dock("sequence", "Sequence", self.sequence_panel,
                   Qt.DockWidgetArea.LeftDockWidgetArea)
        self.plots_panel = PlotsPanel(state)
        self._dock("plots", "Plots", self.plots_panel, Qt.DockWidgetArea.BottomDockWidgetArea)
        self.teaching_panel = TeachingPanel(state, controller)
        self._dock("teaching", "Teaching", self.teaching_panel,
                   Qt.DockWidgetArea.RightDockWidgetArea)
        self.setup_panel = SetupPanel(state, controller)
        self._dock("setup", "Set-up", self.setup_panel, Qt.DockWidgetArea.LeftDockWidgetArea)
        self.log_view = QPlainTextEdit()
        self.log_view.setReadOnly(True)
        self._dock("log", "Log", self.log_view, Qt.DockWidgetArea.BottomDockWidgetArea)
        screen = self.screen().availableGeometry()
        self._arrange(wide=screen.width() >= WIDE_SCREEN[0] and screen.height() >= WIDE_SCREEN[1])
        state.result_changed.connect(self._show_results)
        self.progress = QProgressBar()
        self.progress.setMaximumWidth(240)
        self.progress_text = QLabel("idle")
        self.cancel_button = QPushButton("Abort")
        self.cancel_button.setEnabled(False)
        self.cancel_button.clicked.connect(controller.abort)
        self.statusBar().addWidget(self.progress_text, 1)
        self.statusBar().addPermanentWidget(self.progress)
        self.statusBar().addPermanentWidget(self.cancel_button)
        self._menus()
        state.progress_changed.connect(self._progress)
        state.run_state_changed.connect(self._run_state)
        state.message_logged.connect(self._log)
        controller.error_raised.connect(self.show_error)
        self.errors: list[str] = []
        geometry = self.settings.value("window/geometry")
        if geometry is not None:
            self.restoreGeometry(geometry)
        else:
            screen = self.screen().availableGeometry()
            self.resize(min(screen.width(), WIDE_SCREEN[0]), min(screen.height(),
                                                                 WIDE_SCREEN[1]))

    def _arrange(self, wide: bool) -> None:
        """Every panel side by side on a large screen; on a smaller one the panels share
        places as tabs (the results come up when a solve ends)."""
        docks = self.docks
        if wide:
            self.splitDockWidget(docks["robot"], docks["teaching"], Qt.Orientation.Vertical)
            self.tabifyDockWidget(docks["teaching"], docks["setup"])
            docks["teaching"].raise_()
            self.splitDockWidget(docks["results"], docks["plots"], Qt.Orientation.Horizontal)
            self.splitDockWidget(docks["plots"], docks["log"], Qt.Orientation.Horizontal)
            self.resizeDocks([docks["results"], docks["plots"], docks["log"]], [760, 760, 380],
                             Qt.Orientation.Horizontal)
            return
        self.tabifyDockWidget(docks["robot"], docks["teaching"])
        self.tabifyDockWidget(docks["sequence"], docks["setup"])
        self.tabifyDockWidget(docks["results"], docks["plots"])
        self.tabifyDockWidget(docks["plots"], docks["log"])
        for name in ("robot", "sequence", "results"):
            docks[name].raise_()

    def _dock(self, name: str, title: str, widget: QWidget, area: Qt.DockWidgetArea) -> None:
        dock = QDockWidget(title, self)
        dock.setObjectName(f"dock-{name}")
        dock.setWidget(widget)
        self.addDockWidget(area, dock)
        self.panels[name] = widget
        self.docks[name] = dock

    def _menus(self) -> None:
        files = self.menuBar().addMenu("&File")
        self._action(files, "Open robot file...", self.open_robot, QKeySequence.StandardKey.Open)
        self._action(files, "Open rig file...", self.open_rig)
        self._action(files, "Open truth file (simulated arm)...", self.open_truth)
        self._action(files, "Save rig file...", self.save_rig)
        files.addSeparator()
        self._action(files, "Resume session...", self.resume_session)
        files.addSeparator()
        self._action(files, "Quit", self.close, QKeySequence.StandardKey.Quit)
        self.export_menu = ExportMenu(self.state, self.menuBar().addMenu("&Export"), self)
        self.export_menu.finished.connect(self.state.log_message)
        self.export_menu.progressed.connect(self._progress)
        run = self.menuBar().addMenu("&Run")
        self._action(run, "Run", lambda: self.controller.start_run(), "F5")
        self._action(run, "Step", self.controller.step, "F10")
        self._action(run, "Pause", self.controller.pause)
        self._action(run, "Resume", self.controller.resume)
        self._action(run, "Abort", self.controller.abort)
        view = self.menuBar().addMenu("&View")
        teaching = self._action(view, "Teaching mode", lambda: self.state.set_teaching(
            not self.state.teaching), "F2")
        teaching.setCheckable(True)
        self.teaching_action = teaching
        self.state.teaching_changed.connect(self._show_teaching)
        view.addSeparator()
        for dock in self.docks.values():
            view.addAction(dock.toggleViewAction())

    def _show_teaching(self, on: bool) -> None:
        self.teaching_action.setChecked(on)
        if on:
            self.docks["teaching"].raise_()

    def _show_results(self) -> None:
        self.docks["results"].raise_()

    def _log(self, text: str) -> None:
        self.log_view.appendPlainText(text)

    def _action(self, menu: object, text: str, slot: Callable[[], object],
                shortcut: QKeySequence.StandardKey | str | None = None) -> QAction:
        action = QAction(text, self)
        if shortcut is not None:
            action.setShortcut(QKeySequence(shortcut))
        action.triggered.connect(slot)
        menu.addAction(action)  # type: ignore[attr-defined]
        return action

    # --- files ------------------------------------------------------------------------
    def _ask_open(self, title: str, key: str) -> str:
        start = str(self.settings.value(f"files/{key}", ""))
        path, _ = QFileDialog.getOpenFileName(self, title, start, "JSON files (*.json)")
        if path:
            self.settings.setValue(f"files/{key}", path)
        return path

    def open_robot(self) -> None:
        path = self._ask_open("Open the nominal robot file", "robot")
        if path:
            self.setup_panel.open_robot(path)

    def open_rig(self) -> None:
        path = self._ask_open("Open a rig file", "rig")
        if path:
            self.setup_panel.open_rig(path)

    def open_truth(self) -> None:
        path = self._ask_open("Open the simulated arm's truth file", "truth")
        if path:
            self.setup_panel.open_truth(path)

    def save_rig(self) -> None:
        path, _ = QFileDialog.getSaveFileName(self, "Save the rig", "rig.json",
                                              "JSON files (*.json)")
        if path:
            self.setup_panel.save_rig(path)

    def resume_session(self) -> None:
        folder = QFileDialog.getExistingDirectory(self, "Resume a session")
        if folder:
            self.controller.start_run(folder, resume=True)

    # --- status -----------------------------------------------------------------------
    def _progress(self, done: int, total: int, message: str) -> None:
        self.progress.setMaximum(max(total, 1))
        self.progress.setValue(done)
        self.progress_text.setText(message)

    def _run_state(self, state: RunState) -> None:
        self.cancel_button.setEnabled(state.active)
        if not state.active:
            self.progress_text.setText(state.value)

    def show_error(self, text: str) -> None:
        self.errors.append(text)
        self.state.log_message(f"error: {text}")
        if not self.quiet:
            QMessageBox.warning(self, "ArmCal", text)

    def closeEvent(self, event: QCloseEvent) -> None:
        self.settings.setValue("window/geometry", self.saveGeometry())
        self.plots_panel.shutdown()
        self.sequence_panel.shutdown()
        self.export_menu.shutdown()
        self.controller.shutdown()
        super().closeEvent(event)

"""The set-up panel: the robot and camera drivers from the registry (with why one failed to
load), the camera preset, the solver method, the robot, rig and truth files, and the rig
editor: each reference's position and taped uncertainties and each light's height, applied to
the set-up or saved as a rig file. The values are checked by armcal.views.rig_edit. A set-up
change is made by the controller off the window's thread: the panel says it is under way, then
how it ended."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Final

from PySide6.QtCore import QSignalBlocker, Qt
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QFileDialog,
    QFormLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QSpinBox,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from app.controller import Controller
from app.state import AppState, RunState
from app.tasks import import_robot_file
from armcal.acquisition.registry import DriverInfo, DriverKind, available
from armcal.base.errors import InputError
from armcal.model.presets import (
    CALIBRATION_FRAMES,
    CAMERA_NAMES,
    RESOURCES,
    THESIS_FRAMES,
    camera_preset,
)
from armcal.model.rig import Rig
from armcal.service import METHODS
from armcal.views.rig_edit import LightRow, ReferenceRow, RigEdit, edited_rig, rig_rows

REFERENCE_COLUMNS: Final = ("Reference", "Kind", "x (mm)", "y (mm)", "Position σ (mm)",
                            "Height σ (mm)")
LIGHT_COLUMNS: Final = ("Reference", "Light", "Height z (mm)", "Taped σ (mm)")
ROLE_DATA: Final = Qt.ItemDataRole.UserRole
ERROR_STYLE: Final = "color: #b00020"
MAX_FRAMES: Final = 200  # a picture of more frames than this is a typing slip


def _cell(text: str, editable: bool, tip: str = "") -> QTableWidgetItem:
    item = QTableWidgetItem(text)
    if not editable:
        item.setFlags(item.flags() & ~Qt.ItemFlag.ItemIsEditable)
    if tip:
        item.setToolTip(tip)
    return item


def _table(columns: tuple[str, ...]) -> QTableWidget:
    table = QTableWidget(0, len(columns))
    table.setHorizontalHeaderLabels(list(columns))
    table.verticalHeader().setVisible(False)
    table.horizontalHeader().setStretchLastSection(True)
    return table


class SetupPanel(QWidget):
    def __init__(self, state: AppState, controller: Controller,
                 parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.state = state
        self.controller = controller
        self.drivers: dict[str, list[DriverInfo]] = {kind: available(kind)
                                                     for kind in ("robot", "camera")}
        self.robot_driver = self._driver_box("robot", controller.robot_driver)
        self.camera_driver = self._driver_box("camera", controller.camera_driver)
        self.driver_table = _table(("Kind", "Driver", "Module", "Status"))
        self.driver_table.setEditTriggers(QTableWidget.EditTrigger.NoEditTriggers)
        self._fill_driver_table()
        self.preset = QComboBox()
        self.preset.addItems(list(CAMERA_NAMES))
        self.preset.setToolTip("the camera preset and its rig (" + ", ".join(
            f"{name}: {camera_preset(name).rig_file.name}" for name in CAMERA_NAMES) + ")")
        self.preset.activated.connect(lambda _: self.choose_preset(self.preset.currentText()))
        self.method = QComboBox()
        self.method.addItems(list(METHODS))
        self.method.setToolTip("thesis: the thesis's equations, axis by axis; lsq: least "
                               "squares over all pictures at once")
        self.method.activated.connect(lambda _: controller.set_method(self.method.currentText()))
        self.neighbours = QCheckBox("Record the line's other lights in view (beyond the thesis)")
        self.neighbours.setToolTip(
            "the shoulder and elbow twist pictures also record the other lights of the line "
            "in view, where the plan predicts that lowers the errors (thesis camera: about "
            "25 % lower twist errors; the default); off: the thesis's one light "
            "per picture")
        self.neighbours.toggled.connect(self.choose_neighbours)
        self.frames = QSpinBox()
        self.frames.setRange(1, MAX_FRAMES)
        self.frames.setSuffix(" frames a picture")
        self.frames.setToolTip(
            f"frames each picture averages (default {CALIBRATION_FRAMES}; the thesis averaged "
            f"{THESIS_FRAMES}): with the thesis camera twice the frames give about 1.4x "
            "smaller errors")
        self.frames.editingFinished.connect(lambda: self.choose_frames(self.frames.value()))
        self.robot_file = QLabel("")
        self.rig_file = QLabel("")
        self.truth_file = QLabel("")
        for label in (self.robot_file, self.rig_file, self.truth_file):
            label.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        self.open_robot_button = QPushButton("Open robot...")
        self.open_robot_button.clicked.connect(self.ask_open_robot)
        self.import_robot_button = QPushButton("Import URDF / UR file...")
        self.import_robot_button.setToolTip(
            "a maker's URDF or a UR calibration file made into a robot file (armcal robot "
            "import), with a rig suggested for it")
        self.import_robot_button.clicked.connect(self.ask_import_robot)
        self.open_rig_button = QPushButton("Open rig...")
        self.open_rig_button.clicked.connect(self.ask_open_rig)
        self.suggest_rig_button = QPushButton("Suggest rig")
        self.suggest_rig_button.setToolTip(
            "plumb lines, light heights and a mount guess that suit this arm and camera "
            "(armcal rig suggest); the plan is made again for them")
        self.suggest_rig_button.clicked.connect(self.suggest_rig)
        self.open_truth_button = QPushButton("Open truth...")
        self.open_truth_button.setToolTip("the geometry the simulated arm really has")
        self.open_truth_button.clicked.connect(self.ask_open_truth)
        self.references = _table(REFERENCE_COLUMNS)
        self.lights = _table(LIGHT_COLUMNS)
        self.apply_button = QPushButton("Apply")
        self.apply_button.setToolTip("use the edited rig: the plan is made again for it")
        self.apply_button.clicked.connect(self.apply_rig)
        self.revert_button = QPushButton("Revert")
        self.revert_button.setToolTip("show the set-up's rig again, dropping the edits")
        self.revert_button.clicked.connect(self.show_rig)
        self.save_rig_button = QPushButton("Save rig...")
        self.save_rig_button.setToolTip("write the edited rig as a rig file")
        self.save_rig_button.clicked.connect(self.ask_save_rig)
        self.message = QLabel("")
        self.message.setWordWrap(True)
        self.message.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        self._said_when_made = ""  # for the set-up change under way, once it is made
        self._build_layout()
        state.setup_changed.connect(self.show_setup)
        state.method_changed.connect(self._show_method)
        state.run_state_changed.connect(self._run_state)
        controller.setup_refused.connect(self._setup_refused)
        self.show_setup()

    def _build_layout(self) -> None:
        devices = QGroupBox("Devices")
        device_form = QFormLayout(devices)
        device_form.addRow("Robot driver", self.robot_driver)
        device_form.addRow("Camera driver", self.camera_driver)
        device_form.addRow(self.driver_table)
        files = QGroupBox("Set-up")
        file_form = QFormLayout(files)
        file_form.addRow("Camera preset", self.preset)
        file_form.addRow("Solver", self.method)
        file_form.addRow("Plan", self.neighbours)
        file_form.addRow("Frames", self.frames)
        for title, label, row_buttons in (
                ("Robot", self.robot_file, (self.open_robot_button, self.import_robot_button)),
                ("Rig", self.rig_file, (self.open_rig_button, self.suggest_rig_button,
                                        self.save_rig_button)),
                ("Truth", self.truth_file, (self.open_truth_button,))):
            row = QHBoxLayout()
            row.addWidget(label, 1)
            for button in row_buttons:
                row.addWidget(button)
            file_form.addRow(title, row)
        editor = QGroupBox("Rig: references and their lights")
        editor_layout = QVBoxLayout(editor)
        editor_layout.addWidget(self.references)
        editor_layout.addWidget(self.lights, 1)
        buttons = QHBoxLayout()
        buttons.addStretch(1)
        buttons.addWidget(self.revert_button)
        buttons.addWidget(self.apply_button)
        editor_layout.addLayout(buttons)
        editor_layout.addWidget(self.message)
        layout = QVBoxLayout(self)
        layout.addWidget(devices)
        layout.addWidget(files)
        layout.addWidget(editor, 1)

    # --- drivers --------------------------------------------------------------------------
    def _driver_box(self, kind: DriverKind, current: str) -> QComboBox:
        box = QComboBox()
        names = [info.name for info in self.drivers[kind] if info.loaded]
        box.addItems(names)
        box.setCurrentIndex(names.index(current) if current in names else -1)
        box.setToolTip(f"the {kind} driver of the next run and the live picture (drivers that "
                       "failed to load are listed below with the reason)")
        box.activated.connect(lambda _: self.choose_drivers())
        return box

    def _fill_driver_table(self) -> None:
        rows = [info for kind in ("robot", "camera") for info in self.drivers[kind]]
        self.driver_table.setRowCount(len(rows))
        for row, info in enumerate(rows):
            status = "loaded" if info.loaded else f"failed to load: {info.reason}"
            for column, text in enumerate((info.kind, info.name, info.target, status)):
                self.driver_table.setItem(row, column, _cell(text, False, text))
        self.driver_table.resizeColumnsToContents()

    def choose_drivers(self) -> None:
        robot, camera = self.robot_driver.currentText(), self.camera_driver.currentText()
        if not self._reporting(lambda: self.controller.set_drivers(robot, camera)):
            for box, name in ((self.robot_driver, self.controller.robot_driver),
                              (self.camera_driver, self.controller.camera_driver)):
                box.setCurrentText(name)

    # --- files and presets ----------------------------------------------------------------
    def show_setup(self) -> None:
        self._show_choices()
        self.show_rig()
        self._say(self._said_when_made)
        self._said_when_made = ""

    def _show_method(self, method: str) -> None:
        self.method.setCurrentText(method)

    def _show_choices(self) -> None:
        setup = self.state.setup
        self.preset.setCurrentIndex(CAMERA_NAMES.index(setup.camera) if setup.camera in CAMERA_NAMES
                                    else -1)
        self.method.setCurrentText(self.state.method)
        with QSignalBlocker(self.neighbours):
            self.neighbours.setChecked(self.state.neighbours)
        with QSignalBlocker(self.frames):
            self.frames.setValue(self.state.frames)
        robot_file = Path(setup.robot_file).name if setup.robot_file else "not from a file"
        self.robot_file.setText(f"{setup.nominal.name} ({robot_file})")
        self.robot_file.setToolTip(setup.robot_file)
        self.rig_file.setText(Path(setup.rig_file).name if setup.rig_file else
                              "edited here or from a session, not a file")
        self.rig_file.setToolTip(setup.rig_file)
        self.truth_file.setText(f"{self.state.truth.name} (the simulated arm)")

    def choose_neighbours(self, on: bool) -> bool:
        """The plan again with or without the neighbours; the box follows the plan in use
        once it is made (or refused)."""
        return self._request(lambda: self.controller.set_neighbours(on))

    def choose_frames(self, frames: int) -> bool:
        """The plan again with each picture averaging `frames`; the box follows the plan."""
        return frames == self.state.frames or self._request(
            lambda: self.controller.set_frames(frames))

    def choose_preset(self, name: str) -> bool:
        """The preset's camera with its own rig; the robot stays."""
        return self._request(lambda: self.controller.change_setup(
            robot=self.state.setup.robot_file or None, camera=name))

    def open_robot(self, path: str | Path) -> bool:
        return self._change_keeping_rig(robot=str(path))

    def open_truth(self, path: str | Path) -> bool:
        return self._change_keeping_rig(truth=str(path))

    def open_rig(self, path: str | Path) -> bool:
        return self._request(lambda: self.controller.change_setup(
            robot=self.state.setup.robot_file or None, rig=str(path)))

    def suggest_rig(self) -> bool:
        return self._request(self.controller.suggest_rig, "suggesting a rig for the arm")

    def import_robot(self, path: str | Path, out: str | Path) -> bool:
        """Import a URDF or UR calibration file as the robot file `out` and use it, with a
        rig suggested for it (or the preset's, on the RM-101)."""
        try:
            model = import_robot_file(path, out)
        except InputError as error:
            self._say(str(error), error=True)
            return False
        camera = self.state.setup.camera if self.state.setup.camera in CAMERA_NAMES else None
        return self._request(lambda: self.controller.change_setup(robot=str(out), camera=camera),
                             f"imported {model.name} ({model.dof} joints) as {out}")

    def ask_import_robot(self) -> None:
        path, _ = QFileDialog.getOpenFileName(
            self, "Import a URDF or a UR calibration file", str(Path.home()),
            "Robot descriptions (*.urdf *.yaml *.yml)")
        if not path:
            return
        out, _ = QFileDialog.getSaveFileName(self, "Save the robot file",
                                             str(Path(path).with_suffix(".json")),
                                             "JSON files (*.json)")
        if out:
            self.import_robot(path, out)

    def _change_keeping_rig(self, *, robot: str | None = None, truth: str | None = None) -> bool:
        """Another robot or truth file with the rig in use: its file, or the edited rig put
        back once the files are loaded."""
        setup = self.state.setup
        edited = None if setup.rig_file else setup.rig
        rig_file = setup.rig_file or None
        # Without a rig file the preset's rig is loaded first; the edited rig replaces it.
        camera = None if rig_file else (setup.camera if setup.camera in CAMERA_NAMES else None)

        return self._request(lambda: self.controller.change_setup(
            robot=robot or setup.robot_file or None, rig=rig_file, camera=camera, truth=truth,
            edited_rig=edited))

    def _ask_open(self, title: str, folder: Path) -> str:
        path, _ = QFileDialog.getOpenFileName(self, title, str(folder), "JSON files (*.json)")
        return path

    def ask_open_robot(self) -> None:
        path = self._ask_open("Open the nominal robot file", RESOURCES / "robots")
        if path:
            self.open_robot(path)

    def ask_open_rig(self) -> None:
        path = self._ask_open("Open a rig file", RESOURCES / "rigs")
        if path:
            self.open_rig(path)

    def ask_open_truth(self) -> None:
        path = self._ask_open("Open the simulated arm's truth file", RESOURCES / "robots")
        if path:
            self.open_truth(path)

    # --- the rig editor -------------------------------------------------------------------
    def show_rig(self) -> None:
        references, lights = rig_rows(self.state.setup.rig)
        self.references.setRowCount(len(references))
        for row, reference in enumerate(references):
            values = (reference.name, reference.kind, reference.x_mm, reference.y_mm,
                      reference.position_sigma_mm, reference.height_sigma_mm)
            for column, text in enumerate(values):
                self.references.setItem(row, column, _cell(text, column >= 2))
        self.lights.setRowCount(len(lights))
        for row, light in enumerate(lights):
            name = _cell(light.light_id, False, f"{light.role} light, numbered from the bottom"
                         if light.role == "vertical" else "one of the cross's horizontal pair")
            name.setData(ROLE_DATA, light.role)
            self.lights.setItem(row, 0, _cell(light.reference, False))
            self.lights.setItem(row, 1, name)
            self.lights.setItem(row, 2, _cell(light.z_mm, True))
            self.lights.setItem(row, 3, _cell(light.sigma_mm, False, "taped per reference: "
                                              "edit the height σ of its reference"))
        self.references.resizeColumnsToContents()
        self.lights.resizeColumnsToContents()
        # The references' table as tall as its rows; the lights' table takes the rest.
        self.references.setMaximumHeight(
            self.references.horizontalHeader().height() + self.references.verticalHeader().length()
            + 2 * self.references.frameWidth())

    def _text(self, table: QTableWidget, row: int, column: int) -> str:
        item = table.item(row, column)
        return item.text() if item is not None else ""

    def rows(self) -> tuple[list[ReferenceRow], list[LightRow]]:
        """What the tables hold now, as the core reads it."""
        references = [ReferenceRow(*(self._text(self.references, row, column)
                                     for column in range(len(REFERENCE_COLUMNS))))
                      for row in range(self.references.rowCount())]
        lights = []
        for row in range(self.lights.rowCount()):
            name = self.lights.item(row, 1)
            lights.append(LightRow(self._text(self.lights, row, 0), self._text(self.lights, row, 1),
                                   self._text(self.lights, row, 2), self._text(self.lights, row, 3),
                                   str(name.data(ROLE_DATA)) if name is not None else ""))
        return references, lights

    def edited(self, refused: str) -> RigEdit:
        """The rig as the tables hold it; the errors shown under `refused` when it cannot be
        built."""
        edit = edited_rig(self.state.setup.rig, *self.rows())
        if edit.errors:
            self._say(f"{refused}:\n" + "\n".join(edit.errors), error=True)
        return edit

    def apply_rig(self) -> bool:
        rig = self.edited("The rig was not applied").rig
        if rig is None:
            return False
        return self._request(lambda: self.controller.change_rig(rig),
                             made="Applied: the plan is made for the edited rig.")

    def save_rig(self, path: str | Path) -> bool:
        """Write the rig as edited (applied or not)."""
        rig: Rig | None = self.edited("The rig was not saved").rig
        if rig is None:
            return False
        try:
            rig.save(path)
        except OSError as error:
            self._say(f"cannot write {path}: {error.strerror or error}; choose another folder",
                      error=True)
            return False
        self._say(f"Saved the rig to {path}.")
        return True

    def ask_save_rig(self) -> None:
        path, _ = QFileDialog.getSaveFileName(self, "Save the rig", "rig.json",
                                              "JSON files (*.json)")
        if path:
            self.save_rig(path)

    # --- messages and run state -----------------------------------------------------------
    def _say(self, text: str, *, error: bool = False) -> None:
        self.message.setText(text)
        self.message.setStyleSheet(ERROR_STYLE if error else "")

    def _request(self, action: Callable[[], bool], made: str = "") -> bool:
        """Ask the controller for a set-up change: True when it took it (the plan is then
        made off the window's thread, and `made` said once it is used); False, with why
        here, when it refused at once. A change it cannot make is said by _setup_refused."""
        if not self._reporting(action):
            return False
        self._said_when_made = made
        self._say("Making the plan...")
        return True

    def _setup_refused(self, reason: str) -> None:
        self._said_when_made = ""
        self._say(reason, error=True)
        self._show_choices()  # the set-up still in use; the rig's edits stay to be fixed

    def _reporting(self, action: Callable[[], bool]) -> bool:
        """Run a controller request and show here why it was refused (the controller reports
        through error_raised, which the main window shows too)."""
        reasons: list[str] = []
        collect = reasons.append
        self.controller.error_raised.connect(collect)
        try:
            done = action()
        finally:
            self.controller.error_raised.disconnect(collect)
        if done:
            self._say("")
        else:
            self._say("\n".join(reasons) or "The request was refused.", error=True)
            self._show_choices()  # the set-up still in use; the rig's edits stay to be fixed
        return done

    def _run_state(self, run_state: RunState) -> None:
        idle = not run_state.active
        for widget in (self.robot_driver, self.camera_driver, self.preset, self.method,
                       self.neighbours, self.frames, self.open_robot_button, self.open_rig_button,
                       self.open_truth_button, self.import_robot_button, self.suggest_rig_button,
                       self.apply_button, self.revert_button, self.references, self.lights):
            widget.setEnabled(idle)

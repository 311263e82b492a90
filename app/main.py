"""Start the window: display check, the application object, the scripted run (autorun,
screenshot, exit when done)."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from armcal.base.errors import InputError


class NoDisplayError(InputError):
    """No screen to open a window on."""


def display_available() -> bool:
    """Whether a window can be shown: a platform plugin other than the headless ones asked
    for, or an X11/Wayland display on Linux."""
    platform = os.environ.get("QT_QPA_PLATFORM", "")
    if platform in ("offscreen", "minimal"):
        return True  # headless by request (tests, screenshots): windows render off screen
    if sys.platform.startswith("linux"):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


def run_gui(args: argparse.Namespace) -> int:
    if not display_available():
        raise NoDisplayError("no display: set DISPLAY (or run under xvfb-run), or use "
                             "`armcal demo` for the headless simulated calibration")
    from PySide6.QtCore import QTimer
    from PySide6.QtGui import QIcon
    from PySide6.QtWidgets import QApplication

    from app.controller import Controller
    from app.gl import share_opengl_contexts
    from app.main_window import MainWindow
    from app.state import RunState
    from armcal.model.presets import RESOURCES

    share_opengl_contexts()  # before the application: every GL view shares pyqtgraph's shaders
    existing = QApplication.instance()
    application = existing if isinstance(existing, QApplication) else QApplication(sys.argv[:1])
    application.setApplicationName("ArmCal")
    application.setWindowIcon(QIcon(str(RESOURCES / "icons" / "armcal.png")))
    application.setDesktopFileName("armcal")  # matches packaging/armcal.desktop
    state = Controller.initial_state(args.robot, args.rig, args.camera, args.truth)
    state.set_method(args.method)
    controller = Controller(state, seed=args.seed, realtime_factor=0.0 if args.exit_when_done
                            else 0.05)
    window = MainWindow(state, controller, quiet=bool(args.exit_when_done))
    refused: list[str] = []
    controller.error_raised.connect(refused.append)
    if (args.robot_driver, args.camera_driver) != ("sim", "sim") and not controller.set_drivers(
            args.robot_driver, args.camera_driver):
        print(f"armcal gui: error: {refused[-1]}", file=sys.stderr)
        window.close()  # stops the panels' jobs and the controller's threads
        return 2
    window.show()
    if args.teaching:
        state.set_teaching(True)
    exit_code = [0]

    def finished(run_state: RunState) -> None:
        ended = run_state in (RunState.FINISHED, RunState.FAILED, RunState.ABORTED)
        stopped_by_fault = run_state is RunState.PAUSED and controller.paused_after_fault
        if not (ended or stopped_by_fault):
            return
        exit_code[0] = 0 if run_state is RunState.FINISHED and state.result is not None \
            and state.result.ok else 1
        if args.screenshot:
            # Let the panels draw the last result before the picture is taken.
            QTimer.singleShot(300, lambda: save_screenshot(window, args.screenshot))
        if args.exit_when_done:
            QTimer.singleShot(600, window.close)

    state.run_state_changed.connect(finished)
    if args.autorun:
        QTimer.singleShot(200, lambda: controller.start_run(args.session))
    else:
        controller.start_feed()
    application.exec()
    return exit_code[0]


def save_screenshot(window: object, path: str | Path) -> None:
    """The whole main window, OpenGL panels included, as PNG."""
    from app.main_window import MainWindow

    assert isinstance(window, MainWindow)
    if not window.grab().save(str(path)):
        window.show_error(f"cannot write the screenshot {path}")

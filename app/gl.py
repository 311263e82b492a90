"""Whether the 3-D panel can have OpenGL, asked before any pyqtgraph.opengl widget is made, so
that a machine without it still runs the rest of the window. Uses Qt only: PyOpenGL is
loaded here just to see that it loads."""

from __future__ import annotations

import os
from importlib import import_module
from typing import Final

from PySide6.QtCore import QCoreApplication, Qt
from PySide6.QtGui import QGuiApplication, QOffscreenSurface, QOpenGLContext

NO_OPENGL_VARIABLE: Final = "ARMCAL_NO_OPENGL"
# Qt platforms on which QOpenGLWidget is not supported.
HEADLESS_PLATFORMS: Final = ("offscreen", "minimal")
MINIMUM_VERSION: Final = (2, 1)  # what pyqtgraph.opengl needs


def share_opengl_contexts() -> None:
    """Let every OpenGL widget share one context; call before the QApplication is made.
    pyqtgraph.opengl keeps one shader program per item class for all its views, so without
    sharing a second view, or the 3-D dock floated into its own window, draws nothing."""
    QCoreApplication.setAttribute(Qt.ApplicationAttribute.AA_ShareOpenGLContexts)


def opengl_status() -> tuple[bool, str]:
    """(True, "") when the 3-D view can be drawn here, else (False, the reason and what to
    do). Needs the QApplication."""
    if os.environ.get(NO_OPENGL_VARIABLE, "").strip() not in ("", "0"):
        return False, f"OpenGL is switched off ({NO_OPENGL_VARIABLE}=" \
                      f"{os.environ[NO_OPENGL_VARIABLE]}); unset it for the 3-D view"
    application = QGuiApplication.instance()
    if not isinstance(application, QGuiApplication):
        return False, "there is no Qt GUI application yet; make it before the 3-D panel"
    requested = os.environ.get("QT_QPA_PLATFORM", "").partition(":")[0]
    for platform in (requested, QGuiApplication.platformName()):
        if platform in HEADLESS_PLATFORMS:
            return False, (f"the Qt platform '{platform}' has no OpenGL widgets; run with a "
                           "display (or under xvfb-run) for the 3-D view")
    if not QCoreApplication.testAttribute(Qt.ApplicationAttribute.AA_ShareOpenGLContexts):
        return False, ("OpenGL contexts are not shared (call app.gl.share_opengl_contexts() "
                       "before the QApplication is made)")
    try:
        import_module("OpenGL.GL")
    except (ImportError, OSError) as error:
        return False, f"PyOpenGL cannot be loaded ({error}); install PyOpenGL and an OpenGL driver"
    return _context_status()


def _context_status() -> tuple[bool, str]:
    """Make a context current on an off-screen surface, as the 3-D view will."""
    context = QOpenGLContext()
    if not context.create():
        return False, "no OpenGL context can be created (is an OpenGL driver, e.g. Mesa, " \
                      "installed?)"
    surface = QOffscreenSurface()
    surface.setFormat(context.format())
    surface.create()
    try:
        if not surface.isValid():
            return False, "no off-screen OpenGL surface can be created"
        if not context.makeCurrent(surface):
            return False, "the OpenGL context cannot be made current"
        version = context.format().version()
        context.doneCurrent()
        if tuple(version) < MINIMUM_VERSION:
            return False, (f"OpenGL {version[0]}.{version[1]} is too old; the 3-D view needs "
                           f"{MINIMUM_VERSION[0]}.{MINIMUM_VERSION[1]} or newer")
        return True, ""
    finally:
        surface.destroy()

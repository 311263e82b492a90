"""The OpenGL scene of the robot 3-D panel: one pyqtgraph.opengl item per drawn thing, made
once and then fed new points (never rebuilt while the arm moves). Imported only where
app.gl.opengl_status() says OpenGL works: importing pyqtgraph.opengl loads PyOpenGL."""

from __future__ import annotations

from typing import Final

import numpy as np
import pyqtgraph.opengl as gl
from OpenGL import GL
from PySide6.QtGui import QColor, QFont, QPainter, QVector3D
from PySide6.QtOpenGL import QOpenGLPaintDevice
from PySide6.QtWidgets import QWidget

from armcal.base.transforms import FloatArray
from armcal.views.scene import (
    ArmScene,
    FloorGrid,
    RigScene,
    ViewAngles,
    frame_points,
)

BACKGROUND: Final = QColor(24, 26, 31)
LINK_COLOUR: Final = QColor("#4aa3ff")  # the nominal arm
JOINT_COLOUR: Final = QColor("#ffffff")
AXIS_COLOUR: Final = QColor("#8a96a3")
CAMERA_COLOUR: Final = QColor("#2ecc40")
REFERENCE_COLOUR: Final = QColor("#b0b0b0")
LIGHT_COLOUR: Final = QColor("#ffdc00")
OVERLAY_COLOUR: Final = QColor("#ff851b")  # the calibrated arm, misalignments exaggerated
GRID_COLOUR: Final = QColor(255, 255, 255, 40)
# The flange frame's x, y and z axes: red, green, blue, one colour per segment end.
TRIAD_COLOURS: Final = np.repeat(np.array([[1.0, 0.25, 0.2, 1.0], [0.3, 0.9, 0.3, 1.0],
                                           [0.3, 0.5, 1.0, 1.0]]), 2, axis=0)
LINK_WIDTH_PX: Final = 5.0
OVERLAY_WIDTH_PX: Final = 3.0
# The overlay is drawn last and over everything, so that where the calibrated arm coincides
# with the nominal one (factor 1, or unchanged links) it is still seen.
ON_TOP: Final = {GL.GL_DEPTH_TEST: False, GL.GL_BLEND: False, GL.GL_CULL_FACE: False}
LABEL_FONT: Final = QFont("Sans", 9)


def _rgba(colour: QColor) -> tuple[float, float, float, float]:
    return colour.redF(), colour.greenF(), colour.blueF(), colour.alphaF()


class LightLabel(gl.GLTextItem):
    """A light's id next to it. Painted into the framebuffer being drawn rather than onto the
    widget as GLTextItem does: QWidget.grab() (the main window's screenshot) redirects the
    widget's painters and then covers what they drew with the framebuffer, so the ids would
    be missing from it."""

    def paint(self) -> None:
        if not self.text:
            return
        self.setupGLState()
        view = self.view()
        anchor = self.compute_projection().map(QVector3D(*self.pos)).toPointF()
        device = QOpenGLPaintDevice(view.deviceWidth(), view.deviceHeight())
        device.setDevicePixelRatio(view.devicePixelRatioF())
        painter = QPainter(device)
        painter.setPen(self.color)
        painter.setFont(self.font)
        painter.setRenderHints(QPainter.RenderHint.Antialiasing
                               | QPainter.RenderHint.TextAntialiasing)
        painter.drawText(self.align_text(anchor), self.text)
        painter.end()


class ArmView(gl.GLViewWidget):
    """Draws an ArmScene (links, joints, axes, flange, camera and field of view), a second
    arm as the overlay, a RigScene (plumb lines, lights and their ids) and the floor."""

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setBackgroundColor(BACKGROUND)
        self.setMinimumSize(240, 180)
        self.grid = gl.GLGridItem(color=GRID_COLOUR)
        self.grid.setDepthValue(-10)
        self.references = gl.GLLinePlotItem(mode="lines", color=_rgba(REFERENCE_COLOUR),
                                            width=1.5, glOptions="opaque")
        self.lights = gl.GLScatterPlotItem(color=_rgba(LIGHT_COLOUR), size=9.0,
                                           glOptions="translucent")
        self.links = gl.GLLinePlotItem(mode="line_strip", color=_rgba(LINK_COLOUR),
                                       width=LINK_WIDTH_PX, glOptions="opaque")
        self.joints = gl.GLScatterPlotItem(color=_rgba(JOINT_COLOUR), size=8.0,
                                           glOptions="translucent")
        self.axes = gl.GLLinePlotItem(mode="lines", color=_rgba(AXIS_COLOUR), width=1.5,
                                      glOptions="opaque")
        self.flange = gl.GLLinePlotItem(mode="lines", color=TRIAD_COLOURS, width=2.5,
                                        glOptions="opaque")
        self.field_of_view = gl.GLLinePlotItem(mode="lines", color=_rgba(CAMERA_COLOUR),
                                               width=1.5, glOptions="opaque")
        self.camera = gl.GLScatterPlotItem(color=_rgba(CAMERA_COLOUR), size=10.0,
                                           glOptions="translucent")
        self.overlay_links = gl.GLLinePlotItem(mode="line_strip", color=_rgba(OVERLAY_COLOUR),
                                               width=OVERLAY_WIDTH_PX, glOptions=ON_TOP)
        self.overlay_axes = gl.GLLinePlotItem(mode="lines", color=_rgba(OVERLAY_COLOUR),
                                              width=1.0, glOptions=ON_TOP)
        self.overlay_joints = gl.GLScatterPlotItem(color=_rgba(OVERLAY_COLOUR), size=7.0,
                                                   glOptions=ON_TOP)
        for item in (self.overlay_links, self.overlay_axes, self.overlay_joints):
            item.setDepthValue(10)
            item.setVisible(False)
        for item in (self.grid, self.references, self.lights, self.axes, self.links,
                     self.joints, self.flange, self.field_of_view, self.camera,
                     self.overlay_axes, self.overlay_links, self.overlay_joints):
            self.addItem(item)
        self.labels: list[LightLabel] = []

    # --- what is drawn ------------------------------------------------------------------
    def show_arm(self, scene: ArmScene) -> None:
        self.links.setData(pos=scene.links)
        self.joints.setData(pos=scene.links[1:-1])
        self.axes.setData(pos=scene.axis_segments)
        self.flange.setData(pos=scene.flange_triad)
        self.field_of_view.setData(pos=scene.frustum_segments)
        self.camera.setData(pos=scene.frustum[:1])

    def show_overlay(self, scene: ArmScene | None) -> None:
        """The second arm over the first, or none."""
        items = (self.overlay_links, self.overlay_axes, self.overlay_joints)
        if scene is None:
            for item in items:
                item.setVisible(False)
            return
        self.overlay_links.setData(pos=scene.links)
        self.overlay_axes.setData(pos=scene.axis_segments)
        self.overlay_joints.setData(pos=scene.links[1:-1])
        for item in items:
            item.setVisible(True)

    @property
    def overlay_shown(self) -> bool:
        return self.overlay_links.visible()

    def show_rig(self, scene: RigScene, floor: FloorGrid) -> None:
        self.references.setData(pos=scene.line_segments)
        self.lights.setData(pos=scene.lights)
        # One label per light: reuse the items there are, add or drop only the difference.
        while len(self.labels) < len(scene.light_ids):
            label = LightLabel(color=LIGHT_COLOUR, font=LABEL_FONT)
            label.setDepthValue(20)  # after the lines: the painter leaves its own GL state
            self.labels.append(label)
            self.addItem(label)
        while len(self.labels) > len(scene.light_ids):
            self.removeItem(self.labels.pop())
        for label, light_id, position in zip(self.labels, scene.light_ids, scene.lights,
                                             strict=True):
            label.setData(text=f" {light_id}", pos=position)
        # Spacing first: the grid redraws on each call, and the old 1 mm spacing over the new
        # size would make thousands of lines.
        self.grid.setSpacing(x=floor.spacing_mm, y=floor.spacing_mm, z=1.0)
        self.grid.setSize(x=floor.size_mm[0], y=floor.size_mm[1], z=1.0)
        self.grid.resetTransform()
        self.grid.translate(floor.centre_mm[0], floor.centre_mm[1], 0.0)

    @property
    def label_texts(self) -> list[str]:
        return [label.text.strip() for label in self.labels]

    # --- the viewer's camera ------------------------------------------------------------
    def look_from(self, angles: ViewAngles) -> None:
        self.setCameraPosition(elevation=angles.elevation_deg, azimuth=angles.azimuth_deg)

    def frame(self, points: FloatArray, centre_mm: FloatArray,
              angles: ViewAngles | None = None) -> None:
        """Look from `angles` (default: the current ones) at `centre_mm`, as close as keeps
        every point in view (`frame_points`)."""
        if angles is None:
            angles = ViewAngles(float(self.opts["elevation"]), float(self.opts["azimuth"]))
        framing = frame_points(points, angles, centre_mm, float(self.opts["fov"]),
                               self.width(), self.height())
        self.setCameraPosition(pos=QVector3D(*(float(x) for x in framing.centre_mm)),
                               distance=framing.distance_mm,
                               elevation=angles.elevation_deg, azimuth=angles.azimuth_deg)


"""Draw the application icon: an arm whose camera looks at a plumb line of three lights, one
of them with the cross of its expected position (the camera panel's colours).

Writes resources/icons/armcal.svg and resources/icons/armcal.png (256 x 256 px) from one
drawing, so the two never differ. Run: python packaging/draw_icon.py [FOLDER]
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Final

from PySide6.QtCore import QPointF, QRectF, QSize, Qt
from PySide6.QtGui import QColor, QGuiApplication, QImage, QPainter, QPainterPath, QPen
from PySide6.QtSvg import QSvgGenerator

SIZE_PX: Final = 256
FOLDER: Final = Path(__file__).resolve().parent.parent / "resources" / "icons"
BACKGROUND: Final = "#1f2d3d"
LINE: Final = "#c8d0d8"
LIGHT: Final = "#2ecc40"  # a detected light (camera panel)
EXPECTED: Final = "#39cccc"  # the model's expected position (camera panel)
ARM: Final = "#ff851b"
JOINT: Final = "#5b3a1a"
CAMERA: Final = "#e8e8e8"
LIGHTS_Y_PX: Final = (72.0, 124.0, 176.0)
PLUMB_X_PX: Final = 190.0


def round_pen(colour: str, width_px: float) -> QPen:
    pen = QPen(QColor(colour), width_px)
    pen.setCapStyle(Qt.PenCapStyle.RoundCap)
    return pen


def draw(painter: QPainter) -> None:
    """The icon on a SIZE_PX square."""
    painter.setRenderHint(QPainter.RenderHint.Antialiasing)
    painter.setPen(Qt.PenStyle.NoPen)
    painter.setBrush(QColor(BACKGROUND))
    painter.drawRoundedRect(QRectF(8, 8, SIZE_PX - 16, SIZE_PX - 16), 40, 40)

    # The camera's field of view, a wedge from the lens to the plumb line.
    lens = QPointF(132.0, 104.0)
    view = QPainterPath(lens)
    view.lineTo(PLUMB_X_PX + 6, 62.0)
    view.lineTo(PLUMB_X_PX + 6, 146.0)
    view.closeSubpath()
    field = QColor(EXPECTED)
    field.setAlpha(60)
    painter.setBrush(field)
    painter.drawPath(view)

    # The plumb line and its lights.
    painter.setPen(round_pen(LINE, 3))
    painter.drawLine(QPointF(PLUMB_X_PX, 30.0), QPointF(PLUMB_X_PX, 218.0))
    painter.setPen(Qt.PenStyle.NoPen)
    for y in LIGHTS_Y_PX:
        glow = QColor(LIGHT)
        glow.setAlpha(90)
        painter.setBrush(glow)
        painter.drawEllipse(QPointF(PLUMB_X_PX, y), 15.0, 15.0)
        painter.setBrush(QColor(LIGHT))
        painter.drawEllipse(QPointF(PLUMB_X_PX, y), 8.0, 8.0)
    painter.setPen(round_pen(EXPECTED, 4))
    cross = QPointF(PLUMB_X_PX - 5.0, LIGHTS_Y_PX[1] + 4.0)
    painter.drawLine(cross + QPointF(-11, 0), cross + QPointF(11, 0))
    painter.drawLine(cross + QPointF(0, -11), cross + QPointF(0, 11))

    # The arm: base, two links, the camera on the flange.
    painter.setPen(Qt.PenStyle.NoPen)
    painter.setBrush(QColor(ARM))
    base = QPainterPath(QPointF(38.0, 228.0))
    base.lineTo(110.0, 228.0)
    base.lineTo(96.0, 204.0)
    base.lineTo(52.0, 204.0)
    base.closeSubpath()
    painter.drawPath(base)
    shoulder, elbow, wrist = QPointF(74.0, 196.0), QPointF(58.0, 122.0), QPointF(112.0, 92.0)
    painter.setPen(round_pen(ARM, 20))
    painter.drawLine(shoulder, elbow)
    painter.setPen(round_pen(ARM, 16))
    painter.drawLine(elbow, wrist)
    painter.setPen(Qt.PenStyle.NoPen)
    painter.setBrush(QColor(JOINT))
    for joint, radius in ((shoulder, 7.0), (elbow, 6.0), (wrist, 5.0)):
        painter.drawEllipse(joint, radius, radius)
    painter.setBrush(QColor(CAMERA))
    painter.save()
    painter.translate(wrist)
    painter.rotate(12.0)
    painter.drawRoundedRect(QRectF(-2.0, -11.0, 24.0, 22.0), 4, 4)
    painter.drawRect(QRectF(20.0, -6.0, 8.0, 12.0))
    painter.restore()


def write_svg(path: Path) -> None:
    generator = QSvgGenerator()
    generator.setFileName(str(path))
    generator.setSize(QSize(SIZE_PX, SIZE_PX))
    generator.setResolution(96)  # CSS pixels: the file says 256 px wide
    generator.setViewBox(QRectF(0, 0, SIZE_PX, SIZE_PX))
    generator.setTitle("ArmCal")
    generator.setDescription("ArmCal application icon")
    painter = QPainter(generator)
    draw(painter)
    painter.end()


def write_png(path: Path) -> None:
    image = QImage(SIZE_PX, SIZE_PX, QImage.Format.Format_ARGB32_Premultiplied)
    image.fill(Qt.GlobalColor.transparent)
    painter = QPainter(image)
    draw(painter)
    painter.end()
    if not image.save(str(path)):
        raise OSError(f"cannot write {path}")


def main(argv: list[str]) -> int:
    folder = Path(argv[0]) if argv else FOLDER
    folder.mkdir(parents=True, exist_ok=True)
    _application = QGuiApplication.instance() or QGuiApplication(["draw_icon"])
    write_svg(folder / "armcal.svg")
    write_png(folder / "armcal.png")
    print(f"wrote {folder / 'armcal.svg'} and {folder / 'armcal.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

"""The window's two speed figures: the camera panel's frame rate and the event loop's latency
during a simulated run.

1. Camera-panel frame rate: 1280 x 720 frames of the hd preset (8 lights on a plumb line, 2
   saturated lights and 1 cut by the image edge, so the detector rejects 3 spots), each with
   its overlay (labelled lights with their ids, the model's expected positions, the fitted
   vertical, the rejected spots with their reason), handed to AppState.set_frame as fast as
   the panel takes them; each frame is painted before the next (the paints are counted).
   Frames/s by the wall clock, and the panel's CPU time per frame (what an idle core would
   give: the machine is shared). Target: at least 30 frames/s. Baseline, in the same run:
   the same frames without overlay (the bare picture). The frames are rendered and detected
   once, before the clock starts: this is the panel's cost alone.
2. Event-loop latency: a 10 ms timer on the GUI thread of the main window while
   Controller.start_run() runs the whole simulated calibration on its worker thread (the
   frames, joints and step events reach the window as they do in the application); the
   timer's lateness, p50 / p95 / max, for a run of the thesis rig (the default) and one of
   the hd rig (1280 x 720 frames), at full speed (realtime_factor 0: the run never waits, the
   worst case for the GIL the two threads share). Target: p95 at most 50 ms. Baseline, in the
   same run: the idle window's lateness (no run, no feed).

Runs under Xvfb (`xvfb-run -a python benchmarks/gui.py`) or QT_QPA_PLATFORM=offscreen (chosen
by itself when there is no display). It asserts nothing.
"""

from __future__ import annotations

import os
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Final

import numpy as np
from PySide6.QtCore import QEvent, QEventLoop, QObject, QSettings, Qt, QTimer
from PySide6.QtWidgets import QApplication

from app.controller import Controller
from app.main import display_available
from app.main_window import MainWindow
from app.panels.camera import CameraPanel
from app.state import AppState, LiveFrame
from armcal.imaging.detection import associate, detect_spots
from armcal.imaging.render import LightImage, nominal_flux_e_per_ms, render_frame
from armcal.model.camera import hd_camera
from armcal.views.overlay import PictureOverlay, picture_overlay

FRAMES: Final = 200  # painted per round
ROUNDS: Final = 3
DISTINCT_FRAMES: Final = 12  # rendered once, shown in turn so every frame is a new picture
LIGHTS: Final = 8
SATURATED_FLUX_FACTOR: Final = 40.0
EXPECTED_OFFSET_PX: Final = (3.0, -2.0)  # the model's prediction a little off the measured
TARGET_FPS: Final = 30.0
TIMER_INTERVAL_MS: Final = 10
IDLE_S: Final = 3.0
RUN_TIMEOUT_S: Final = 600.0
TARGET_P95_MS: Final = 50.0
ENDED: Final = ("finished", "failed", "aborted")
RUN_CAMERAS: Final = ("thesis", "hd")  # the default rig, and the 1280 x 720 camera


class PaintCounter(QObject):
    """Counts the paint events of a widget (the camera plot's viewport)."""

    def __init__(self) -> None:
        super().__init__()
        self.paints = 0

    def eventFilter(self, watched: QObject, event: QEvent) -> bool:
        if event.type() == QEvent.Type.Paint:
            self.paints += 1
        return False


def hd_frames(count: int, seed: int = 7) -> list[LiveFrame]:
    """`count` rendered hd pictures of a slightly tilted plumb line of LIGHTS lights, two
    saturated lights beside it and one cut by the left edge, with the overlay the run would
    show (detected, associated to the expected positions, vertical fitted)."""
    camera = hd_camera()
    flux = nominal_flux_e_per_ms(camera)
    width, height = camera.intrinsics.width_px, camera.intrinsics.height_px
    rng = np.random.default_rng(seed)
    frames = []
    for _ in range(count):
        x_top = rng.uniform(500.0, 780.0)
        tilt = rng.uniform(-0.05, 0.05)  # px of x per px of y
        ys = np.linspace(70.0, height - 70.0, LIGHTS) + rng.uniform(-2.0, 2.0, LIGHTS)
        xs = x_top + tilt * (ys - ys[0]) + rng.uniform(-0.5, 0.5, LIGHTS)
        lights = [LightImage(x, y, flux) for x, y in zip(xs, ys, strict=True)]
        lights += [LightImage(250.0, 200.0, SATURATED_FLUX_FACTOR * flux),
                   LightImage(1050.0, 500.0, SATURATED_FLUX_FACTOR * flux),
                   LightImage(0.5, 360.0, 2.0 * flux)]
        image = render_frame(camera, lights, rng=rng)
        detection = detect_spots(image)
        expected = {f"L{k + 1}": (float(x) + EXPECTED_OFFSET_PX[0], float(y)
                                  + EXPECTED_OFFSET_PX[1])
                    for k, (x, y) in enumerate(zip(xs, ys, strict=True))}
        labels = associate(list(detection.spots), expected).by_id()
        overlay = picture_overlay(detection, labels,
                                  {k: np.array(v) for k, v in expected.items()},
                                  (width, height))
        frames.append(LiveFrame(image, overlay, "", 0.0))  # the live picture, no step
    return frames


def describe(overlay: PictureOverlay | None) -> str:
    if overlay is None:
        return "no overlay"
    return (f"{len(overlay.labelled)} labelled, {len(overlay.expected)} expected, "
            f"{len(overlay.rejected)} rejected, vertical "
            f"{'yes' if overlay.vertical is not None else 'no'}")


@dataclass(frozen=True)
class Rate:
    frames_per_s: float  # wall clock
    cpu_ms_per_frame: float  # this process's CPU time: what the machine's other load leaves out
    paints: int


def frame_rate(application: QApplication, state: AppState, panel: CameraPanel,
               frames: list[LiveFrame]) -> Rate:
    """Each frame painted before the next: processEvents handles the scene's changes and
    paints the viewport once (the paints are counted to show it)."""
    counter = PaintCounter()
    viewport = panel.plot.viewport()
    viewport.installEventFilter(counter)
    for frame in frames[:5]:  # warm up: first uploads, item creation
        state.set_frame(frame)
        application.processEvents()
    counter.paints = 0
    start, start_cpu = time.perf_counter(), time.process_time()
    for index in range(FRAMES):
        state.set_frame(frames[index % len(frames)])
        application.processEvents()
    seconds, cpu_s = time.perf_counter() - start, time.process_time() - start_cpu
    viewport.removeEventFilter(counter)
    return Rate(FRAMES / seconds, 1000.0 * cpu_s / FRAMES, counter.paints)


def timer_lateness_ms(loop: QEventLoop) -> list[float]:
    """Lateness of each tick of a TIMER_INTERVAL_MS repeating precise timer (ms) while `loop`
    runs (the caller arranges for something to quit it)."""
    ticks: list[float] = []
    timer = QTimer()
    timer.setTimerType(Qt.TimerType.PreciseTimer)
    timer.setInterval(TIMER_INTERVAL_MS)
    timer.timeout.connect(lambda: ticks.append(time.perf_counter()))
    timer.start()
    loop.exec()
    timer.stop()
    gaps_ms = np.diff(ticks) * 1000.0
    return [max(0.0, float(gap) - TIMER_INTERVAL_MS) for gap in gaps_ms]


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


def camera_panel(application: QApplication, platform: str) -> None:
    state = Controller.initial_state(camera="hd")
    controller = Controller(state, live_feed=False)
    panel = CameraPanel(state, controller)
    panel.resize(1320, 820)  # the picture near 1:1
    panel.show()
    application.processEvents()
    frames = hd_frames(DISTINCT_FRAMES)
    plain = [replace(frame, overlay=None) for frame in frames]
    bare: list[Rate] = []
    overlaid: list[Rate] = []
    for _ in range(ROUNDS):  # alternated, so a busy moment of the machine hits both
        bare.append(frame_rate(application, state, panel, plain))
        overlaid.append(frame_rate(application, state, panel, frames))
    panel.close()
    bare_fps = statistics.median(r.frames_per_s for r in bare)
    overlay_fps = statistics.median(r.frames_per_s for r in overlaid)
    bare_cpu_ms = statistics.median(r.cpu_ms_per_frame for r in bare)
    overlay_cpu_ms = statistics.median(r.cpu_ms_per_frame for r in overlaid)
    all_painted = all(r.paints == FRAMES for r in (*bare, *overlaid))
    print(f"camera panel on {platform}: 1280 x 720 uint8 frames, {FRAMES} per round, median of "
          f"{ROUNDS} rounds; overlay {describe(frames[0].overlay)}; every frame painted once: "
          f"{'yes' if all_painted else 'NO'}")
    print(f"{'':<28} {'overlays':>9} {'baseline':>9} {'ratio':>7}  baseline")
    print(f"{'frames/s (wall clock)':<28} {overlay_fps:>9.1f} {bare_fps:>9.1f} "
          f"{overlay_fps / bare_fps:>6.2f}x  the bare picture, no overlay")
    print(f"{'':<28} {'':>9} {TARGET_FPS:>9.1f} {overlay_fps / TARGET_FPS:>6.2f}x  the target "
          f"(met: {'yes' if overlay_fps >= TARGET_FPS else 'NO'})")
    print(f"{'CPU ms/frame (this process)':<28} {overlay_cpu_ms:>9.1f} {bare_cpu_ms:>9.1f} "
          f"{overlay_cpu_ms / bare_cpu_ms:>6.2f}x  the bare picture; frames/s on an idle core: "
          f"{1000.0 / overlay_cpu_ms:.0f} with overlays, {1000.0 / bare_cpu_ms:.0f} bare")


def run_latency(application: QApplication, camera: str, folder: Path
                ) -> tuple[list[float], list[float], float, str, int]:
    """The idle window's timer lateness, then during a simulated run of the `camera` preset:
    (idle ms, run ms, run seconds, how the run ended, frames the window was handed)."""
    settings = QSettings(str(folder / f"settings-{camera}.ini"), QSettings.Format.IniFormat)
    state = Controller.initial_state(camera=camera)
    controller = Controller(state, live_feed=False)  # realtime_factor 0: the run never waits
    controller.session_root = folder
    window = MainWindow(state, controller, settings=settings, quiet=True)
    window.show()
    application.processEvents()
    loop = QEventLoop()
    QTimer.singleShot(int(IDLE_S * 1000), loop.quit)
    idle = timer_lateness_ms(loop)
    loop = QEventLoop()
    state.run_state_changed.connect(lambda run_state: loop.quit() if run_state in ENDED else None)
    QTimer.singleShot(int(RUN_TIMEOUT_S * 1000), loop.quit)
    frames = [0]
    state.frame_changed.connect(lambda: frames.__setitem__(0, frames[0] + 1))
    began = time.perf_counter()
    if not controller.start_run():
        window.close()
        return idle, [], 0.0, "not started", 0
    during = timer_lateness_ms(loop)
    seconds = time.perf_counter() - began
    ended = state.run_state + ("" if state.result is None or state.result.ok else " (solve failed)")
    window.close()
    return idle, during, seconds, ended, frames[0]


def event_loop(application: QApplication, platform: str) -> None:
    print(f"event loop of the main window on {platform}: lateness of a {TIMER_INTERVAL_MS} ms "
          f"precise timer (ms), idle for {IDLE_S:.0f} s (baseline) and during a simulated run "
          "at full speed")
    print(f"{'':<26} {'p50':>7} {'p95':>7} {'max':>7} {'ticks':>6} {'p95/idle':>9}")
    with tempfile.TemporaryDirectory() as folder:
        for camera in RUN_CAMERAS:
            idle, during, seconds, ended, frames = run_latency(application, camera, Path(folder))
            idle_p95, run_p95 = percentile(idle, 95), percentile(during, 95)
            print(f"{'idle window':<26} {percentile(idle, 50):>7.1f} {idle_p95:>7.1f} "
                  f"{max(idle, default=float('nan')):>7.1f} {len(idle):>6}")
            ratio = run_p95 / idle_p95 if idle_p95 > 0 else float("inf")
            print(f"{camera + ' run, ' + ended:<26} {percentile(during, 50):>7.1f} "
                  f"{run_p95:>7.1f} {max(during, default=float('nan')):>7.1f} "
                  f"{len(during):>6} {ratio:>8.1f}x  {seconds:.1f} s, {frames} frames shown; "
                  f"target p95 <= {TARGET_P95_MS:.0f} ms "
                  f"(met: {'yes' if run_p95 <= TARGET_P95_MS else 'NO'})")


def main() -> None:
    if not display_available():
        os.environ["QT_QPA_PLATFORM"] = "offscreen"  # `make bench` without a screen
    application = QApplication.instance() or QApplication(sys.argv[:1])
    assert isinstance(application, QApplication)
    platform = application.platformName()
    load_1min = os.getloadavg()[0]
    print(f"machine: {os.cpu_count()} cores, load average {load_1min:.1f} at the start (the "
          "wall-clock figures drop when other work shares the cores; the CPU figures do not)")
    camera_panel(application, platform)
    event_loop(application, platform)


if __name__ == "__main__":
    main()

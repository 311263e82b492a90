"""GUI test fixtures. A test that leaves a run or the camera feed going fails: every
Controller made during a test must be idle at its end, and no worker thread may outlive the
test (napari's leak check, for our threads)."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import Final

import pytest
from pytestqt.qtbot import QtBot

from app.controller import Controller
from app.gl import share_opengl_contexts
from app.state import AppState
from app.worker import Worker

share_opengl_contexts()  # as app.main does before the application exists

THREAD_GRACE_S: Final = 30.0  # for a worker asked to stop to reach its next yield


def threads_left(grace_s: float = THREAD_GRACE_S) -> list[str]:
    """The worker threads still running after waiting at most `grace_s` for them."""
    deadline = time.monotonic() + grace_s
    while Worker.threads_alive() and time.monotonic() < deadline:
        time.sleep(0.02)
    return Worker.threads_alive()


@pytest.fixture(autouse=True)
def no_thread_left_running(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    made: list[Controller] = []
    original = Controller.__init__

    def recording(self: Controller, *args: object, **kwargs: object) -> None:
        original(self, *args, **kwargs)  # type: ignore[arg-type]
        made.append(self)

    monkeypatch.setattr(Controller, "__init__", recording)
    yield
    leaked = [c for c in made if c.running or c.feed_running]
    for controller in made:
        controller.shutdown()
    assert not leaked, "a test left a run or the camera feed running"
    left = threads_left()
    assert not left, f"a test left worker threads running: {', '.join(left)}"


@pytest.fixture
def state() -> AppState:
    return Controller.initial_state()


@pytest.fixture
def controller(state: AppState, tmp_path: Path, qtbot: QtBot) -> Iterator[Controller]:
    made = Controller(state, live_feed=False)
    made.session_root = tmp_path
    yield made
    made.shutdown()


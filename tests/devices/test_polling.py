"""The move watcher the AR4, myCobot and SCP/1 drivers share, on a fake clock: it polls until
the move ends, stops the arm before failing a move, and fails a move that outlasts its time."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from devices.polling import ARRIVED, STILL_MOVING, MoveWatcher, Poll
from devices.protocols import MoveState, MoveStatus
from devices.serial_link import LinkError
from tests.devices.fake_clock import FakeClock


def _watcher(clock: FakeClock, timeout_reason: str = "") -> MoveWatcher:
    return MoveWatcher("test-move", interval_s=0.25, timeout_s=1.0,
                       timeout_reason=timeout_reason, clock=clock, sleep=clock.sleep)


def _status() -> MoveStatus:
    return MoveStatus(np.zeros(3), 0.0)


def _polls(*results: Poll | Exception) -> Callable[[], Poll]:
    """A poll that answers `results` in turn (an exception is raised)."""
    remaining = list(results)

    def poll() -> Poll:
        result = remaining.pop(0)
        if isinstance(result, Exception):
            raise result
        return result
    return poll


class _Stops:
    """Counts the stops and records whether the move was still open at each."""

    def __init__(self, status: MoveStatus) -> None:
        self.status = status
        self.open_at_stop: list[bool] = []

    def __call__(self) -> None:
        self.open_at_stop.append(not self.status.done)


def test_polls_every_interval_until_the_move_arrives() -> None:
    clock, status = FakeClock(), _status()
    stops = _Stops(status)
    _watcher(clock).watch(status, _polls(STILL_MOVING, STILL_MOVING, ARRIVED), stops)
    assert status.state is MoveState.DONE and status.reason == ""
    assert clock.sleeps_s == [0.25, 0.25]
    assert stops.open_at_stop == []


def test_a_failed_poll_stops_the_arm_before_failing_the_move() -> None:
    clock, status = FakeClock(), _status()
    stops = _Stops(status)
    _watcher(clock).watch(status, _polls(STILL_MOVING, Poll.failed("stalled")), stops)
    assert status.state is MoveState.FAILED and status.reason == "stalled"
    assert stops.open_at_stop == [True]


def test_a_failure_that_needs_no_stop_sends_none() -> None:
    clock, status = FakeClock(), _status()
    stops = _Stops(status)
    _watcher(clock).watch(status, _polls(Poll.failed("alarm", stop_first=False)), stops)
    assert status.state is MoveState.FAILED and status.reason == "alarm"
    assert stops.open_at_stop == []


def test_a_link_error_stops_the_arm_and_fails_the_move_with_its_reason() -> None:
    clock, status = FakeClock(), _status()
    stops = _Stops(status)
    _watcher(clock).watch(status, _polls(LinkError("no reply within 2.0 s")), stops)
    assert status.state is MoveState.FAILED and status.reason == "no reply within 2.0 s"
    assert stops.open_at_stop == [True]


@pytest.mark.parametrize(("timeout_reason", "expected"), [
    ("", "the move did not end within 1 s; stopped"),
    ("the arm did not reach the target in time", "the arm did not reach the target in time")])
def test_a_move_that_outlasts_its_time_is_stopped_and_failed(timeout_reason: str,
                                                             expected: str) -> None:
    clock, status = FakeClock(), _status()
    stops = _Stops(status)
    polls: list[float] = []

    def poll() -> Poll:
        polls.append(clock())
        return STILL_MOVING

    _watcher(clock, timeout_reason).watch(status, poll, stops)
    assert status.state is MoveState.FAILED and status.reason == expected
    assert stops.open_at_stop == [True]
    # Polled at 0, 0.25, ..., 1.0 (not yet past the limit) and 1.25 (past it).
    assert polls == [0.0, 0.25, 0.5, 0.75, 1.0, 1.25]


def test_a_move_finished_elsewhere_ends_the_watch() -> None:
    clock, status = FakeClock(), _status()
    stops = _Stops(status)

    def poll() -> Poll:
        status.finish(MoveState.STOPPED, "stopped by the user")
        return STILL_MOVING

    _watcher(clock).watch(status, poll, stops)
    assert status.state is MoveState.STOPPED and status.reason == "stopped by the user"
    assert stops.open_at_stop == []


def test_send_and_watch_returns_a_refused_move_without_sending() -> None:
    clock = FakeClock()
    refused = MoveStatus.finished(np.zeros(3), 0.0, MoveState.FAILED, "joint 1 beyond")
    sent: list[str] = []
    result = _watcher(clock).send_and_watch(refused, lambda: sent.append("move"),
                                            _polls(), _Stops(refused))
    assert result is refused and result.reason == "joint 1 beyond" and sent == []


@pytest.mark.parametrize("stop_if_unsent", [True, False])
def test_send_and_watch_fails_a_move_that_cannot_be_sent(stop_if_unsent: bool) -> None:
    clock, status = FakeClock(), _status()
    stops = _Stops(status)

    def send() -> None:
        raise LinkError("the E-stop is pressed")

    result = _watcher(clock).send_and_watch(status, send, _polls(), stops,
                                            stop_if_unsent=stop_if_unsent)
    assert result is status and status.state is MoveState.FAILED
    assert status.reason == "the E-stop is pressed"
    assert stops.open_at_stop == ([True] if stop_if_unsent else [])


def test_send_and_watch_watches_a_sent_move_on_its_own_thread() -> None:
    clock, status = FakeClock(), _status()
    sent: list[str] = []
    result = _watcher(clock).send_and_watch(status, lambda: sent.append("move"),
                                            _polls(STILL_MOVING, ARRIVED), _Stops(status))
    assert result is status and sent == ["move"]
    assert status.wait(5.0) is MoveState.DONE
    assert clock.sleeps_s == [0.25]

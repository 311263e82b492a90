"""Watching a move on a controller that acknowledges it at once and does not say when it
ends (AR4, myCobot, SCP/1): a thread polls the controller until the move is done or failed,
or its time is up, and then finishes the move's `MoveStatus`. What a poll sends and how its
reply reads stays in each driver; the loop, the time limit and the stop are here.

The clock and sleep are fields of the watcher (a driver keeps its own as `move_watcher`), not
driver options, which `armcal devices` lists for users: a test replaces the driver's watcher
with one on a fake clock instead of racing the wall clock."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Final

from devices.protocols import MoveState, MoveStatus
from devices.serial_link import LinkError


@dataclass(frozen=True)
class Poll:
    """What one look at the controller found: still moving, arrived, or failed, and whether
    the arm must be stopped before the move is failed."""

    state: MoveState = MoveState.MOVING
    reason: str = ""
    stop_first: bool = False

    @classmethod
    def failed(cls, reason: str, *, stop_first: bool = True) -> Poll:
        return cls(MoveState.FAILED, reason, stop_first)


STILL_MOVING: Final = Poll()
ARRIVED: Final = Poll(MoveState.DONE)


@dataclass(frozen=True)
class MoveWatcher:
    """How a driver watches its moves: `poll` every `interval_s` until it says the move ended;
    after `timeout_s` the arm is stopped and the move fails with `timeout_reason` (by default
    "the move did not end within ... s; stopped"). A poll that raises `LinkError` stops the
    arm and fails the move with the error's reason."""

    thread_name: str
    interval_s: float
    timeout_s: float
    timeout_reason: str = ""
    clock: Callable[[], float] = time.monotonic
    sleep: Callable[[float], None] = time.sleep

    def send_and_watch(self, status: MoveStatus, send: Callable[[], None],
                       poll: Callable[[], Poll], stop: Callable[[], object], *,
                       stop_if_unsent: bool = True) -> MoveStatus:
        """Send the move and watch it (`start`). A status already finished (a target refused
        before sending) is returned as it is; a `send` that raises `LinkError` fails the
        move with the error's reason, after a stop unless `stop_if_unsent` is off."""
        if status.done:
            return status
        try:
            send()
        except LinkError as error:
            if stop_if_unsent:
                stop()
            status.finish(MoveState.FAILED, str(error))
            return status
        return self.start(status, poll, stop)

    def start(self, status: MoveStatus, poll: Callable[[], Poll],
              stop: Callable[[], object]) -> MoveStatus:
        """Watch `status` on a daemon thread and return it at once."""
        threading.Thread(target=self.watch, args=(status, poll, stop), daemon=True,
                         name=self.thread_name).start()
        return status

    def watch(self, status: MoveStatus, poll: Callable[[], Poll],
              stop: Callable[[], object]) -> None:
        """Poll until `status` is finished (here or by anyone else, e.g. a `wait` timeout)."""
        deadline = self.clock() + self.timeout_s
        while not status.done:
            try:
                seen = poll()
            except LinkError as error:
                seen = Poll.failed(str(error))
            if seen.state is not MoveState.MOVING:
                # Stop before finishing: whoever waits on the status may close the port next.
                if seen.stop_first:
                    stop()
                status.finish(seen.state, seen.reason)
            elif self.clock() > deadline:
                stop()
                status.finish(MoveState.FAILED, self.timeout_reason or (
                    f"the move did not end within {self.timeout_s:.0f} s; stopped"))
            else:
                self.sleep(self.interval_s)

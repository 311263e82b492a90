"""The simulated robot: a `Robot` over a `SimWorld`.

Moves take simulated time on the world's clock. With `realtime_factor` > 0 a move also takes
that fraction of its duration in wall time (for the GUI and teaching), finishing on a timer
thread, and `stop` interrupts it where the arm stood.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from functools import partial
from typing import Protocol

import numpy as np

from armcal.base.transforms import FloatArray
from armcal.sim.simulation import SimWorld
from devices.protocols import DeviceResult, JointReading, MoveState, MoveStatus


class Timer(Protocol):
    def cancel(self) -> None: ...


def start_timer(delay_s: float, action: Callable[[], None]) -> Timer:
    """Run `action` on a daemon thread after `delay_s` of wall time."""
    timer = threading.Timer(delay_s, action)
    timer.daemon = True
    timer.start()
    return timer


class SimRobot:
    def __init__(self, world: SimWorld, *, realtime_factor: float = 0.0,
                 name: str = "simulated robot") -> None:
        self.name = name
        self.world = world
        self.realtime_factor = realtime_factor
        # Starts the wall-time wait of a paced move; set here and not as a driver option
        # (`armcal devices` lists those for users): a test gives one whose timers it fires.
        self.start_timer: Callable[[float, Callable[[], None]], Timer] = start_timer
        self._connected = False
        self._active: tuple[MoveStatus, Timer] | None = None
        self._lock = threading.Lock()

    def _disconnected(self) -> bool:
        limit = self.world.faults.disconnect_after_moves
        if limit is not None and self.world.moves >= limit:
            self._connected = False
        return not self._connected

    def connect(self, timeout_s: float = 5.0) -> DeviceResult:
        limit = self.world.faults.disconnect_after_moves
        if limit is not None and self.world.moves >= limit:
            return DeviceResult.failure("simulated robot does not answer (disconnect fault)")
        self._connected = True
        return DeviceResult.success()

    def joint_limits_rad(self) -> FloatArray:
        return self.world.truth.limits_rad

    def read_joints(self, timeout_s: float = 2.0) -> JointReading:
        if self._disconnected():
            return JointReading(None, self.world.time_s, False,
                                "robot not connected: connect it (or clear the disconnect fault)")
        return JointReading(self.world.readings(), self.world.time_s)

    def move_to(self, joints_rad: FloatArray) -> MoveStatus:
        target = np.asarray(joints_rad, dtype=float)
        now = self.world.time_s
        if self._disconnected():
            return MoveStatus.finished(target, now, MoveState.FAILED,
                                       "robot disconnected during the run")
        if target.shape != (self.world.truth.dof,) or not np.all(np.isfinite(target)):
            return MoveStatus.finished(target, now, MoveState.FAILED,
                                       f"bad joint target {target.tolist()}")
        violations = self.world.truth.limit_violations(target)
        if violations:
            return MoveStatus.finished(target, now, MoveState.FAILED, "; ".join(violations))
        status = MoveStatus(target, now)
        if self.realtime_factor <= 0:
            self.world.command(target)
            status.finish(MoveState.DONE)
            return status
        with self._lock:
            duration = float(np.max(np.abs(target - self.world.readings())))
            duration = duration / self.world.mechanics.speed_rad_s + self.world.mechanics.settle_s
            timer = self.start_timer(duration * self.realtime_factor,
                                     partial(self._complete, status))
            self._active = (status, timer)
        return status

    def _complete(self, status: MoveStatus) -> None:
        with self._lock:
            if status.done:
                return
            self.world.command(status.target_rad)
            self._active = None
        status.finish(MoveState.DONE)

    def stop(self) -> DeviceResult:
        with self._lock:
            if self._active is not None:
                status, timer = self._active
                timer.cancel()
                self._active = None
                status.finish(MoveState.STOPPED, "stopped before reaching the target")
        return DeviceResult.success()

    def close(self) -> None:
        self.stop()
        self._connected = False

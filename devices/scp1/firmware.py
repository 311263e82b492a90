"""The simulated SCP/1 controller: the protocol of resources/firmware/SCP1.md over a
`SimWorld`, so that the real driver's serial code runs end to end without hardware.

It is driven by its port: bytes written are fed in with `receive`, replies are taken with
`take_output`, and time advances on every call (`time_scale` wall seconds per second of
motion; 0 ends every move at the next call). Faults for the tests are switches on it."""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Final

import numpy as np

from armcal.sim.simulation import SimWorld

BANNER_NAME: Final = "armcal-sim"
VERSION: Final = "1.0"
MAX_LINE: Final = 80
CTRL_X: Final = b"\x18"
DEFAULT_STEPS_PER_DEG: Final = 100.0

UNKNOWN, BAD_NUMBER, JOINT_COUNT, SOFT_LIMIT, BAD_SETTING, LONG_LINE, BUSY, LOCKED = (
    1, 2, 3, 4, 5, 6, 8, 9)
ALARM_HARD_LIMIT, ALARM_STALL, ALARM_RESET_MOVING, ALARM_NOT_HOMED = 1, 2, 3, 6


@dataclass
class FirmwareFaults:
    """Switches for the fault tests: each acts once (or from a count) and then stays."""

    garble_next_reply: bool = False  # the next final reply comes back corrupted
    error_next_move: int | None = None  # the next MA/MR answers error:<code>
    alarm_during_move: int | None = None  # the next move ends in ALARM:<code>
    silent_after_moves: int | None = None  # stops answering after this many moves
    disconnect_after_moves: int | None = None  # the port drops after this many moves


@dataclass
class _Motion:
    start: np.ndarray  # steps
    target: np.ndarray
    began_s: float
    duration_s: float
    held_at_s: float | None = None


@dataclass
class _Joint:
    steps_per_deg: float
    min_deg: float
    max_deg: float
    vmax_deg_s: float


class Scp1Firmware:
    def __init__(self, world: SimWorld, *, time_scale: float = 0.0,
                 steps_per_deg: float | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.world = world
        self.time_scale = time_scale
        self.clock = clock
        self.faults = FirmwareFaults()
        spd = steps_per_deg or (math.radians(world.mechanics.steps_per_rad)
                                if world.mechanics.steps_per_rad else DEFAULT_STEPS_PER_DEG)
        limits = np.degrees(world.truth.limits_rad)
        speed = math.degrees(world.mechanics.speed_rad_s)
        self.joints = [_Joint(spd, float(low), float(high), speed) for low, high in limits]
        self.moves = 0
        self.disconnected = False
        self.silent = False
        self._lock = threading.RLock()
        self._input = bytearray()
        self._output = bytearray()
        self._waiters: list[str] = []
        self.reset()

    # --- the port's side ---------------------------------------------------------------
    def receive(self, data: bytes) -> None:
        with self._lock:
            if self.disconnected:
                return
            self._advance()
            for byte in data:
                if bytes([byte]) == CTRL_X:
                    self._input.clear()
                    self.reset()
                    continue
                self._input.append(byte)
            while b"\n" in self._input:
                line, _, rest = bytes(self._input).partition(b"\n")
                self._input = bytearray(rest)
                self._line(line.decode("ascii", errors="replace").rstrip("\r"))

    def take_output(self) -> bytes:
        with self._lock:
            self._advance()
            data, self._output = bytes(self._output), bytearray()
            return b"" if self.silent else data

    # --- state ------------------------------------------------------------------------
    def reset(self) -> None:
        """Power-up or soft reset: motion stops where it is, the position is lost."""
        was_moving = getattr(self, "_motion", None) is not None
        self._motion: _Motion | None = None
        self._waiters = []
        self.position = np.zeros(len(self.joints))
        self.alarm: int | None = ALARM_RESET_MOVING if was_moving else ALARM_NOT_HOMED
        self.homed = False
        self._send(f"SCP/1 {BANNER_NAME} {VERSION} joints={len(self.joints)} ['$' for help]")

    def steps_to_rad(self, steps: np.ndarray) -> np.ndarray:
        return np.radians(steps / np.array([j.steps_per_deg for j in self.joints]))

    def _send(self, line: str) -> None:
        self._output += (line + "\n").encode("ascii")

    def _final(self, code: int | None = None) -> None:
        reply = "ok" if code is None else f"error:{code}"
        if self.faults.garble_next_reply:
            self.faults.garble_next_reply = False
            reply = "o\x07k?" if code is None else "err#r:" + str(code)
        self._send(reply)

    def _state_name(self) -> str:
        if self.alarm is not None:
            return "Alarm"
        if self._motion is None:
            return "Idle"
        return "Hold" if self._motion.held_at_s is not None else "Run"

    def _advance(self) -> None:
        """Let the clock run: a move that has had its time ends."""
        motion = self._motion
        if motion is None or motion.held_at_s is not None:
            return
        if self.clock() - motion.began_s >= motion.duration_s * self.time_scale:
            self._end_motion(motion.target)

    def _end_motion(self, where: np.ndarray) -> None:
        self._motion = None
        alarm, self.faults.alarm_during_move = self.faults.alarm_during_move, None
        if alarm is not None:
            self.alarm = alarm
            self._send(f"ALARM:{alarm}")
            for _ in self._waiters:
                self._final(LOCKED)
            self._waiters = []
            return
        self.position = np.round(where)
        self.world.command(self.steps_to_rad(self.position))
        for _ in self._waiters:
            self._final()
        self._waiters = []
        self._count_move()

    def _count_move(self) -> None:
        self.moves += 1
        faults = self.faults
        if faults.silent_after_moves is not None and self.moves >= faults.silent_after_moves:
            self.silent = True
        if faults.disconnect_after_moves is not None and \
                self.moves >= faults.disconnect_after_moves:
            self.disconnected = True

    def _position_now(self) -> np.ndarray:
        motion = self._motion
        if motion is None:
            return self.position
        now = motion.held_at_s if motion.held_at_s is not None else self.clock()
        span = motion.duration_s * self.time_scale
        fraction = 1.0 if span <= 0 else min(1.0, (now - motion.began_s) / span)
        return np.round(motion.start + fraction * (motion.target - motion.start))

    # --- commands ---------------------------------------------------------------------
    def _line(self, line: str) -> None:
        if len(line) > MAX_LINE:
            self._final(LONG_LINE)
            return
        text = line.strip()
        if not text:
            return
        handlers: dict[str, Callable[[str], None]] = {
            "?": self._status, "$$": self._settings, "$I": self._info, "$X": self._unlock,
            "$": self._help, "W": self._wait, "H": self._home, "!": self._hold,
            "~": self._resume, "S": self._stop}
        if text in handlers:
            handlers[text](text)
        elif text.startswith(("MA ", "MR ")) or text in ("MA", "MR"):
            self._move(text)
        elif text.startswith("$") and "=" in text:
            self._set(text)
        else:
            self._final(UNKNOWN)

    def _status(self, _: str) -> None:
        steps = ",".join(str(int(s)) for s in self._position_now())
        self._send(f"<{self._state_name()}|MPos:{steps}>")
        self._final()

    def _settings(self, _: str) -> None:
        for index, joint in enumerate(self.joints, start=1):
            self._send(f"${index}.spd={joint.steps_per_deg:.4f}")
            self._send(f"${index}.min={joint.min_deg:.4f}")
            self._send(f"${index}.max={joint.max_deg:.4f}")
            self._send(f"${index}.vmax={joint.vmax_deg_s:.4f}")
        self._final()

    def _info(self, _: str) -> None:
        self._send(f"[VER:{BANNER_NAME} {VERSION}]")
        self._send(f"[JOINTS:{len(self.joints)}]")
        self._final()

    def _help(self, _: str) -> None:
        self._send("[HLP:$$ $<j>.<key>=<v> $I $X ? MA MR W H ! ~ S ^X]")
        self._final()

    def _unlock(self, _: str) -> None:
        self.alarm = None
        self._final()

    def _set(self, text: str) -> None:
        name, _, value = text[1:].partition("=")
        joint_text, _, key = name.partition(".")
        try:
            joint = self.joints[int(joint_text) - 1]
            number = float(value)
        except (ValueError, IndexError):
            self._final(BAD_SETTING if "." in name else BAD_NUMBER)
            return
        attribute = {"spd": "steps_per_deg", "min": "min_deg", "max": "max_deg",
                     "vmax": "vmax_deg_s"}.get(key)
        if attribute is None or self._motion is not None or not math.isfinite(number):
            self._final(BAD_SETTING)
            return
        setattr(joint, attribute, number)
        self._final()

    def _move(self, text: str) -> None:
        if self.alarm is not None:
            self._final(LOCKED)
            return
        if self._motion is not None:
            self._final(BUSY)
            return
        try:
            values = np.array([int(v) for v in text.split()[1:]], dtype=float)
        except ValueError:
            self._final(BAD_NUMBER)
            return
        if len(values) != len(self.joints):
            self._final(JOINT_COUNT)
            return
        target = values if text.startswith("MA") else self.position + values
        degrees = target / np.array([j.steps_per_deg for j in self.joints])
        for joint, angle in zip(self.joints, degrees, strict=True):
            if not joint.min_deg - 1e-9 <= angle <= joint.max_deg + 1e-9:
                self._final(SOFT_LIMIT)
                return
        error, self.faults.error_next_move = self.faults.error_next_move, None
        if error is not None:
            self._final(error)
            return
        speeds = np.array([j.vmax_deg_s for j in self.joints])
        travel = np.abs(degrees - self.position / np.array([j.steps_per_deg
                                                            for j in self.joints]))
        duration = float(np.max(travel / speeds)) + self.world.mechanics.settle_s
        self._motion = _Motion(self.position.copy(), target, self.clock(), duration)
        self._final()
        self._advance()

    def _wait(self, _: str) -> None:
        if self._motion is None:
            self._final()
        else:
            self._waiters.append("W")

    def _home(self, _: str) -> None:
        if self._motion is not None:
            self._final(BUSY)
            return
        self.alarm = None
        self.homed = True
        self.position = np.zeros(len(self.joints))
        self.world.command(np.zeros(len(self.joints)))
        self._final()

    def _hold(self, _: str) -> None:
        if self._motion is not None and self._motion.held_at_s is None:
            self._motion.held_at_s = self.clock()
        self._final()

    def _resume(self, _: str) -> None:
        motion = self._motion
        if motion is not None and motion.held_at_s is not None:
            motion.began_s += self.clock() - motion.held_at_s
            motion.held_at_s = None
        self._final()

    def _stop(self, _: str) -> None:
        if self._motion is not None:
            where = self._position_now()
            self._motion = None
            self.position = where
            self.world.command(self.steps_to_rad(where))
            for _waiter in self._waiters:
                self._final()
            self._waiters = []
        self._final()


_WORLDS: dict[str, tuple[SimWorld, dict[str, float], Callable[[], float]]] = {}
_WORLDS_LOCK = threading.Lock()
_OPENED: dict[str, Scp1Firmware] = {}


def register_world(name: str, world: SimWorld, *,
                   clock: Callable[[], float] = time.monotonic, **options: float) -> str:
    """Make `world` reachable as `simscp://name` (options: time_scale, steps_per_deg; the
    controller times its moves on `clock`, which a test makes a fake one)."""
    with _WORLDS_LOCK:
        _WORLDS[name] = (world, dict(options), clock)
    return f"simscp://{name}"


def firmware_for(name: str) -> Scp1Firmware:
    """A fresh controller on the world registered as `name` (a port opening = power-up)."""
    with _WORLDS_LOCK:
        if name not in _WORLDS:
            known = ", ".join(sorted(_WORLDS)) or "none"
            raise KeyError(f"no simulated SCP/1 controller named {name!r} (registered: {known})")
        world, options, clock = _WORLDS[name]
    firmware = Scp1Firmware(world, time_scale=float(options.get("time_scale", 0.0)),
                            steps_per_deg=options.get("steps_per_deg"), clock=clock)
    with _WORLDS_LOCK:
        _OPENED[name] = firmware
    return firmware


def opened(name: str) -> Scp1Firmware:
    """The controller the last port opened on `name` talks to (tests set its faults)."""
    with _WORLDS_LOCK:
        return _OPENED[name]

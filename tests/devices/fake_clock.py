"""A clock for the device tests that moves only when told to: `sleep` advances it at once,
so a loop that polls and sleeps runs through its time limit without waiting."""

from __future__ import annotations


class FakeClock:
    def __init__(self, start_s: float = 0.0) -> None:
        self.now_s = start_s
        self.sleeps_s: list[float] = []

    def __call__(self) -> float:
        return self.now_s

    def sleep(self, seconds: float) -> None:
        self.sleeps_s.append(seconds)
        self.now_s += seconds

    def advance(self, seconds: float) -> None:
        self.now_s += seconds

"""A clock in seconds that moves only when it is slept on (or ``advance`` d): the pace clock.

:func:`install` points :data:`hal.device.MONOTONIC` and :data:`hal.device.SLEEP` at it, so a
paced source (the file: camera, IMU and NMEA logs, a session replay) keeps its schedule on this
clock and a test checks the schedule exactly, with no real wait and no wall-clock window that a
loaded machine stretches. A stall of the machine is ``advance`` (time passes without a sleep).
"""

from __future__ import annotations

import hal.device as hal_device


class PaceClock:
    """Seconds that pass only in ``sleep`` and ``advance``; ``slept`` lists the sleeps."""

    def __init__(self, start_s: float = 1000.0) -> None:
        self.now_s = start_s
        self.slept: list[float] = []

    def __call__(self) -> float:
        return self.now_s

    def sleep(self, seconds: float) -> None:
        self.slept.append(seconds)
        self.now_s += max(0.0, seconds)

    def advance(self, seconds: float) -> None:
        self.now_s += max(0.0, seconds)


def install(monkeypatch) -> PaceClock:
    """A :class:`PaceClock` as hal.device's monotonic clock and sleep for this test."""
    clock = PaceClock()
    monkeypatch.setattr(hal_device, "MONOTONIC", clock)
    monkeypatch.setattr(hal_device, "SLEEP", clock.sleep)
    return clock

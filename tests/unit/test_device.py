from __future__ import annotations

import time

import pytest

from hal.device import Device, wait_until
from hal.errors import HalError
from tests.fakes import fake_clock


def test_wait_until_gives_up_at_the_timeout_and_returns_once_due(monkeypatch):
    clock = fake_clock.install(monkeypatch)  # the pace clock: sleeps take no real time
    start = clock()
    assert wait_until(start + 60.0, 0.02) is False  # 60 s away: gives up after 20 ms
    assert clock.slept == [0.02] and clock() == pytest.approx(start + 0.02)
    assert wait_until(clock() - 1.0, 0.0) is True  # already due: no sleep
    assert wait_until(clock(), None) is True and len(clock.slept) == 1
    due = clock() + 0.5
    assert wait_until(due, 1.0) is True and clock() == pytest.approx(due)  # sleeps to it
    clock.advance(0.3)  # a stall of the machine: the next due time is nearer, not moved
    assert wait_until(due + 0.5, None) is True and clock.slept[-1] == pytest.approx(0.2)


def test_wait_until_sleeps_on_the_real_clock_by_default():
    due = time.monotonic() + 0.02
    assert wait_until(due, None) is True and time.monotonic() >= due  # never early


class _Counter(Device[int]):
    def __init__(self, n: int) -> None:
        super().__init__()
        self.n, self.closed = n, 0

    def _open(self) -> None:
        self.i = 0

    def _close(self) -> None:
        self.closed += 1

    def _read(self, timeout):
        if self.i >= self.n:
            raise EOFError
        self.i += 1
        return self.i


def test_device_life_cycle():
    dev = _Counter(3)
    with pytest.raises(HalError, match="not open"):
        dev.read(0)
    with dev:
        assert dev.is_open and "open" in repr(dev)
        assert list(dev) == [1, 2, 3]
    dev.close()  # twice is fine
    assert dev.closed == 1 and not dev.is_open

"""RateMeter: the delivered rate from the samples' own timestamps."""

from __future__ import annotations

import pytest

from hal.rate import RateMeter


def test_rate_over_the_first_window_only():
    meter = RateMeter(1.0)
    assert meter.rate is None and not meter.complete
    for k in range(31):  # 30 Hz for one second
        meter.add(k * 33_333_333)
    assert meter.rate == pytest.approx(30.0, rel=1e-6) and meter.complete
    for k in range(31, 200):  # later samples at another rate do not change the figure
        meter.add(1_000_000_000 + k * 5_000_000)
    assert meter.rate == pytest.approx(30.0, rel=1e-6)


def test_repeated_or_backward_stamps_are_ignored_and_reset_starts_again():
    meter = RateMeter(1.0)
    for t in (0, 100_000_000, 100_000_000, 50_000_000, 200_000_000):
        meter.add(t)
    assert meter.rate == pytest.approx(10.0)
    meter.reset()
    assert meter.rate is None

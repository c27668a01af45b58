"""RateMeter: the delivered rate from the samples' own timestamps."""

from __future__ import annotations

import pytest

from hal.rate import RateMeter


def test_rate_over_the_first_window_only():
    meter = RateMeter(1.0)
    assert meter.rate is None and not meter.complete
    for k in range(31):  # 30 Hz for one second
        meter.add(k * 33_333_333)
    assert meter.rate == pytest.approx(30.0, rel=1e-6) and not meter.complete
    for k in range(31, 200):  # later samples at another rate do not change the figure
        meter.add(1_000_000_000 + k * 5_000_000)
    assert meter.rate == pytest.approx(30.0, rel=1e-6) and meter.complete


def test_repeated_or_backward_stamps_are_ignored_and_reset_starts_again():
    meter = RateMeter(1.0)
    for t in (0, 100_000_000, 100_000_000, 50_000_000, 200_000_000):
        meter.add(t)
    assert meter.rate == pytest.approx(10.0)
    meter.reset()
    assert meter.rate is None


def test_sequence_numbers_count_what_the_host_lost():
    meter = RateMeter(1.0)
    for k in (0, 1, 2, 10, 11, 40, 100):  # a 100 Hz source whose reader lost most samples
        meter.add(k * 10_000_000, seq=500 + k)
    assert meter.rate == pytest.approx(100.0)


def test_complete_when_a_sample_passes_the_window():
    meter = RateMeter(1.0)
    for k in range(210):  # 4.85 ms apart: no sample falls exactly on 1 s
        meter.add(k * 4_850_000)
    assert meter.complete and meter.rate == pytest.approx(1e9 / 4_850_000)

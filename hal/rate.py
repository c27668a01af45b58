"""The rate a live source really delivers, measured from its samples' own timestamps.

Drivers round, cap and halve rates (a V4L2 driver with one buffer, an OAK board's IMU chip): what
was asked is not what arrives. :class:`RateMeter` keeps the timestamps of the first
``window_s`` seconds of a stream and gives ``(n - 1) / (t_last - t_first)``; ``probe`` and the
daemon's health report it beside the asked rate.
"""

from __future__ import annotations


class RateMeter:
    """Samples per second over the first ``window_s`` s of a stream (ns timestamps).

    Parameters
    ----------
    window_s
        Length of the measured stretch, s; later samples do not change the figure.
    """

    def __init__(self, window_s: float = 1.0) -> None:
        self.window_ns = int(window_s * 1e9)
        self.reset()

    def reset(self) -> None:
        """Start a new measurement (a reopened device)."""
        self._first: int | None = None
        self._last: int | None = None
        self._count = 0
        self._seq0: int | None = None
        self._past = False  # a sample after the window came: the window is covered

    def add(self, t_ns: int, seq: int | None = None) -> None:
        """Note one sample taken at ``t_ns`` (any monotonic ns clock, one per stream).

        ``seq``: the source's sequence number, when it has one; the rate is then the source's
        own (samples the host lost between two received ones still count), not the host's.
        """
        if self._first is None:
            self._first = self._last = t_ns
            self._count = 1
            self._seq0 = seq
        elif t_ns - self._first > self.window_ns:
            self._past = True
        elif t_ns > self._last:
            self._last = t_ns
            self._count = (
                self._count + 1 if seq is None or self._seq0 is None else seq - self._seq0 + 1
            )

    @property
    def complete(self) -> bool:
        """True once a sample past the window came (or the window is exactly covered)."""
        return self._first is not None and (
            self._past or self._last - self._first >= self.window_ns
        )

    @property
    def rate(self) -> float | None:
        """Samples per second so far (None before two samples)."""
        if self._count < 2 or self._last <= self._first:
            return None
        return (self._count - 1) * 1e9 / (self._last - self._first)


class DeliveredRate:
    """Mixin for a camera that feeds its frames' timestamps to ``self._meter``."""

    _meter: RateMeter

    @property
    def delivered_fps(self) -> float | None:
        """Frames per second delivered, from the first second of timestamps (None before two)."""
        return self._meter.rate

    @property
    def rate_measured(self) -> bool:
        """True once ``delivered_fps`` covers its whole first second."""
        return self._meter.complete


__all__ = ["DeliveredRate", "RateMeter"]

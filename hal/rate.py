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

    def add(self, t_ns: int) -> None:
        """Note one sample taken at ``t_ns`` (any monotonic ns clock, one per stream)."""
        if self._first is None:
            self._first = self._last = t_ns
            self._count = 1
        elif t_ns - self._first <= self.window_ns and t_ns > self._last:
            self._last = t_ns
            self._count += 1

    @property
    def complete(self) -> bool:
        """True once the window is (within 0.1 %) covered."""
        return self._first is not None and self._last - self._first >= 0.999 * self.window_ns

    @property
    def rate(self) -> float | None:
        """Samples per second so far (None before two samples)."""
        if self._count < 2 or self._last <= self._first:
            return None
        return (self._count - 1) * 1e9 / (self._last - self._first)


__all__ = ["RateMeter"]

"""The life cycle every HAL device shares: open, read with a timeout, close."""

from __future__ import annotations

import abc
import time
from collections.abc import Callable, Iterator
from typing import Any, Generic, TypeVar

from hal.errors import HalError

T = TypeVar("T")


class Device(abc.ABC, Generic[T]):
    """Base of cameras, IMUs and GPS receivers.

    Subclasses implement ``_open``, ``_close`` and ``_read``. ``read`` returns None only when its
    timeout runs out, and raises a :class:`hal.errors.HalError` on a fault. A device is a context
    manager: ``with open_camera(uri) as cam: frame = cam.read(1.0)``.
    """

    #: the URI the device was opened from, for messages and ``repr``
    uri: str = ""

    #: True: samples arrive at the world's pace (a live sensor does not wait), so a consumer that
    #: falls behind loses them. False: the source waits to be read (a file or the simulator
    #: replayed as fast as possible, ``rate=0``), so a consumer may block it and lose nothing.
    realtime: bool = True

    #: True: ``t_host_ns`` is a host clock (this host's monotonic clock for live drivers and the
    #: simulator; the recording host's for sessions). False: the source has no host clock (a
    #: folder of frames, a video, an IMU table, an NMEA log) and stamps its samples on its own
    #: time axis until :meth:`anchor` puts it on a host timeline (``hal.stream`` does).
    clocked: bool = True

    def __init__(self) -> None:
        self._is_open = False
        #: host ns of the source's first sample once anchored (unclocked sources), else None
        self._anchor_ns: int | None = None

    def anchor(self, origin_ns: int) -> None:
        """Put an unclocked source on a host timeline: from now on each sample's ``t_host_ns``
        is ``origin_ns`` plus the sample's time on the source's own schedule (ns after the
        source's first sample, the pace of a replay at ``rate=1``).

        Raises
        ------
        ValueError
            The source has a clock of its own (:attr:`clocked`): its stamps are kept.
        """
        if self.clocked:
            raise ValueError(f"{self!r}: has a host clock, it cannot be anchored")
        self._anchor_ns = int(origin_ns)

    @property
    def is_open(self) -> bool:
        """True between a successful ``open`` and ``close``."""
        return self._is_open

    def open(self) -> None:
        """Open the device; a no-op when it is already open.

        Raises
        ------
        DeviceInitError
            The device is absent or refuses its configuration.
        DriverNotAvailableError
            The backend's SDK is missing.
        """
        if not self._is_open:
            self._open()
            self._is_open = True

    def close(self) -> None:
        """Close the device; safe to call twice."""
        if self._is_open:
            self._is_open = False
            self._close()

    def read(self, timeout: float | None = None) -> T | None:
        """Wait up to ``timeout`` seconds for the next sample.

        Parameters
        ----------
        timeout
            Seconds to wait; None waits without a deadline (only for file sources), 0 polls.

        Returns
        -------
        sample or None
            None only when the timeout ran out.

        Raises
        ------
        HalError
            The device is not open, or a fault happened (``DeviceIOError`` on a disconnect).
        """
        if not self._is_open:
            raise HalError(f"{self!r}: read() on a device that is not open")
        return self._read(timeout)

    def __iter__(self):
        """Yield samples until the source ends (``EOFError`` from ``_read``) or a fault."""
        return read_until_end(self.read)

    def __enter__(self):
        self.open()
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "open" if self._is_open else "closed"
        return f"<{type(self).__name__} {self.uri!r} {state}>"

    @abc.abstractmethod
    def _open(self) -> None: ...

    @abc.abstractmethod
    def _close(self) -> None: ...

    @abc.abstractmethod
    def _read(self, timeout: float | None) -> T | None:
        """Return a sample, None on timeout; raise ``EOFError`` when a finite source has ended."""


#: the monotonic clock (s) of :func:`deadline` and :func:`remaining`, and of a replayed
#: source's pace (:func:`pace_now`, :func:`wait_until`); a test whose fake device runs on a
#: virtual clock (``tests/fakes/fake_depthai.py``) sets the same clock here, and a test of a
#: paced file sets it with :data:`SLEEP` (``tests/fakes/fake_clock.py``): no test waits for
#: the pace in real time
MONOTONIC: Callable[[], float] = time.monotonic
#: the sleep of :func:`wait_until` (a test's fake clock moves when it is called)
SLEEP: Callable[[float], None] = time.sleep


def deadline(timeout: float | None) -> float | None:
    """Monotonic time (s) at which ``timeout`` runs out, or None for no deadline."""
    return None if timeout is None else MONOTONIC() + max(0.0, timeout)


def remaining(until: float | None) -> float | None:
    """Seconds left before ``until`` (never negative), or None for no deadline."""
    return None if until is None else max(0.0, until - MONOTONIC())


def pace_now() -> float:
    """:data:`MONOTONIC` now (s): where a replayed source starts the pace it keeps with
    :func:`wait_until`."""
    return MONOTONIC()


def wait_until(due: float, timeout: float | None) -> bool:
    """Sleep until monotonic time ``due`` (s, :data:`MONOTONIC`'s), the pace of a replayed
    sample.

    Returns False, after sleeping ``timeout`` seconds, when ``due`` is further away than that
    (the caller's ``read`` then returns None); True once ``due`` has come.
    """
    wait = due - MONOTONIC()
    if wait <= 0.0:
        return True
    if timeout is not None and wait > timeout:
        SLEEP(timeout)
        return False
    SLEEP(wait)
    return True


def read_until_end(read: Callable[[float | None], Any]) -> Iterator[Any]:
    """Yield ``read(None)``'s samples (None skipped) until it raises ``EOFError``."""
    while True:
        try:
            sample = read(None)
        except EOFError:
            return
        if sample is not None:
            yield sample

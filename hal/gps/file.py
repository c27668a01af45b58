"""GPS fixes from files: NMEA logs, and recorded sessions.

URI format::

    file:///path/log.nmea?rate=1.0&rollover=off      (any text file of NMEA sentences)
    file:///path/session.mcap?rate=0                 (hal.recording.replay.SessionGps)

``rate`` is the replay speed: 1.0 plays an NMEA log at the pace of its UTC times (one fix per
epoch, the gap between two epochs' times, capped at ``MAX_GAP_S``; epochs without a time follow
the previous one after ``DEFAULT_GAP_S``), 2.0 twice as fast, 0 as fast as possible. Lines
starting with ``#`` (the header of gpsd's regression logs) are skipped. ``rollover`` is the NMEA
decoder's week-rollover reference (see :mod:`hal.gps.nmea`). The end of the file ends the device
(``EOFError`` from ``_read``; iteration stops).

A log has no host clock (``clocked`` False): ``t_host_ns`` is the host time the epoch was decoded,
until :meth:`hal.device.Device.anchor` (as :mod:`hal.stream` does) makes it the anchor plus the
epoch's place on the log's schedule (the ``rate=1`` pace above: UTC gaps capped at ``MAX_GAP_S``).
"""

from __future__ import annotations

import collections
import logging
import time
from dataclasses import replace
from pathlib import Path

from hal.device import pace_now, wait_until
from hal.errors import SourceError, wrap_os_error
from hal.gps.base import Gps
from hal.gps.nmea import DEFAULT_ROLLOVER_BEFORE, NmeaDecoder
from hal.gps.serial import parse_rollover
from hal.types import GpsFix
from hal.uri import DeviceUri, parse_rate

log = logging.getLogger(__name__)

#: pace of epochs whose UTC time is unknown, s
DEFAULT_GAP_S = 1.0
#: longest pause between two epochs at rate 1 (a log with a gap of hours still replays)
MAX_GAP_S = 5.0
SESSION_SUFFIXES = (".mcap",)


class FileGps(Gps):
    """NMEA log or recorded session as a GPS receiver.

    Parameters
    ----------
    uri
        A parsed ``file:`` URI (see the module docstring).
    """

    def __init__(self, uri: DeviceUri) -> None:
        super().__init__()
        self.uri = uri.text
        if uri.authority not in ("", "localhost"):  # file://dir/x.csv would open /x.csv
            raise ValueError(
                f"device URI {uri.text!r}: expected file:///absolute/path (three slashes)"
            )
        self.path = Path(uri.path)
        self._session: Gps | None = None
        if self.path.suffix.lower() in SESSION_SUFFIXES:
            from hal.recording.replay import SessionGps  # only sessions need mcap

            self._session = SessionGps(uri)
            self.realtime = self._session.realtime
            return
        opts = uri.take_options({"rate": parse_rate, "rollover": parse_rollover})
        self.rate = opts.get("rate", 1.0)
        self.realtime = self.rate > 0.0  # rate 0: fixes come as fast as they are read
        self.rollover = opts.get("rollover", DEFAULT_ROLLOVER_BEFORE)
        self._file = None
        self._decoder: NmeaDecoder | None = None
        self._pending: collections.deque[GpsFix] = collections.deque()
        self._eof = False
        self._last_due = 0.0
        self._last_utc = None
        self._started = False
        self._schedule_s = 0.0
        self.clocked = False  # fixes are stamped when decoded; hal.stream anchors the log

    @property
    def bad_sentences(self) -> int:  # type: ignore[override]
        if self._session is not None:
            return self._session.bad_sentences
        return self._decoder.bad_sentences if self._decoder else 0

    def _open(self) -> None:
        if self._session is not None:
            self._session.open()
            return
        try:
            self._file = open(self.path, "rb")  # noqa: SIM115 - closed in _close
        except OSError as exc:  # missing, a directory, not readable: the path given is wrong
            raise SourceError(
                f"GPS log {self.path}: {exc.strerror or exc}; expected an NMEA log or a session "
                ".mcap",
                errno=exc.errno,
            ) from None
        self._decoder = NmeaDecoder(rollover_before=self.rollover)
        self._pending.clear()
        self._eof = False
        self._last_due = pace_now()
        self._last_utc = None
        self._started = False
        self._schedule_s = 0.0

    def _close(self) -> None:
        if self._session is not None:
            self._session.close()
            return
        if self._file is not None:
            self._file.close()
            self._file = None

    def _next_fix(self) -> GpsFix:
        """Decode lines until an epoch completes; EOFError after the last one."""
        while not self._pending:
            if self._eof:
                raise EOFError
            try:
                line = self._file.readline()
            except OSError as exc:  # the card or disk went away under the log
                raise wrap_os_error(exc, f"reading NMEA log {self.path}") from exc
            now = time.monotonic_ns()
            if not line:
                self._eof = True
                self._pending.extend(self._decoder.flush(now))
                continue
            self._pending.extend(
                f for f in self._decoder.feed_line(line, now) if isinstance(f, GpsFix)
            )
        return self._pending.popleft()

    def _read(self, timeout: float | None) -> GpsFix | None:
        if self._session is not None:
            return self._session.read(timeout)
        if not self._pending:
            self._pending.appendleft(self._next_fix())
        fix = self._pending[0]
        gap = self._gap(fix)
        if self.rate > 0.0:
            due = self._last_due + gap / self.rate
            if not wait_until(due, timeout):
                return None
            self._last_due = due
        # the fix is handed out: its place on the log's schedule is settled
        self._pending.popleft()
        self._started = True
        self._last_utc = fix.utc if fix.utc is not None else self._last_utc
        self._schedule_s += gap
        if self._anchor_ns is not None:
            fix = replace(fix, t_host_ns=self._anchor_ns + int(round(self._schedule_s * 1e9)))
        return fix

    def _gap(self, fix: GpsFix) -> float:
        """Seconds between the previous epoch and ``fix`` at recorded pace."""
        if not self._started:
            return 0.0
        if fix.utc is None or self._last_utc is None:
            return DEFAULT_GAP_S
        gap = (fix.utc - self._last_utc).total_seconds()
        return min(max(gap, 0.0), MAX_GAP_S)

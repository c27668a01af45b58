"""NMEA 0183 GNSS receivers on a serial line, through pyserial's ``serial_for_url``.

URI format::

    serial:///dev/ttyUSB0?baudrate=9600          (a bare /dev/... path means the same)
    loop://?logging=debug                        (pyserial's own URLs and their options)
    socket://192.168.1.5:10110
    hwgrep://0403:6001&n=1?baudrate=4800         (hwgrep's ``&n=``/``&skip_busy`` stay in the path)
    rfc2217://host:2217?ign_set_control&baudrate=115200

Our options: ``baudrate`` (default 9600, NMEA 0183's 4800 is common on older receivers) and
``rollover`` (``off`` keeps receiver dates before 2017 as they are, see :mod:`hal.gps.nmea`). Every
other query option is handed to pyserial, which rejects the ones its handler does not know; a
``serial://`` device node takes no other option.

A port that reports readiness but returns no data (a USB receiver unplugged), or whose read fails
(EIO on a pty whose master closed), raises :class:`DeviceIOError`; reconnecting is the
supervisor's job.

Exclusive use: a device node is opened with pyserial's ``exclusive=True`` (an advisory
``flock(LOCK_EX | LOCK_NB)``, which other pyserial users and ``flock``-aware tools respect) and
then marked ``TIOCEXCL``, so that a later ``open`` by another program (gpsd, ModemManager
probing a "modem") fails with EBUSY instead of stealing bytes unseen. A port another program
already holds exclusively (gpsd marks its ports ``TIOCEXCL`` itself; pyserial users lock them) is
a :class:`DeviceInitError` that says so; one held without either cannot be told from a free port
(``fuser`` can). ``TIOCEXCL`` does not stop root.

Reads: on a device node ``in_waiting`` is the count of buffered bytes and the driver reads what
is there. On ``socket://`` pyserial's ``in_waiting`` is only readiness (0 or 1, from
``select``), so there the backend waits for the first byte (up to ``POLL_S``) and then drains the
socket without waiting (``timeout`` 0) in blocks of ``BLOCK`` bytes, instead of a byte per read.
"""

from __future__ import annotations

import collections
import datetime as _dt
import errno as _errno
import logging
import time
from urllib.parse import parse_qsl, urlencode

from hal.device import deadline, remaining
from hal.errors import DeviceInitError, DeviceIOError
from hal.gps.base import Gps
from hal.gps.nmea import DEFAULT_ROLLOVER_BEFORE, NmeaDecoder
from hal.types import GpsFix
from hal.uri import DeviceUri

log = logging.getLogger(__name__)

#: options that are ours; everything else belongs to pyserial
OWN_OPTIONS = ("baudrate", "rollover")
#: options pyserial 3.5's URL handlers accept (their ``from_url``), checked here so a typo gets a
#: clear message (protocol_loop/protocol_socket format their own error text wrongly)
PYSERIAL_OPTIONS = {
    "loop": ("logging",),
    "socket": ("logging",),
    "rfc2217": ("ign_set_control", "logging", "poll_modem", "timeout"),
    "hwgrep": (),  # its &n=N / &skip_busy belong to the regex part: hwgrep://REGEX&n=2
}
#: how long one port read may block: short, so read(timeout) keeps its deadline
POLL_S = 0.05
#: most bytes taken in one read
BLOCK = 4096


def parse_rollover(text: str) -> _dt.date | None:
    """``off`` -> None (no correction); ``YYYY-MM-DD`` -> that date."""
    if text.strip().lower() in ("off", "0", "no", "false", "none"):
        return None
    return _dt.date.fromisoformat(text)


def split_url(uri: DeviceUri) -> tuple[str, dict]:
    """pyserial's URL for ``uri`` (our options removed) and our options, converted.

    Raises
    ------
    ValueError
        An option of ours does not convert, or a ``serial://`` node has options pyserial's plain
        ports cannot take.
    """
    text = uri.text
    base, sep, query = text.partition("?")
    pairs = parse_qsl(query, keep_blank_values=True)
    ours: dict = {}
    theirs = []
    for key, value in pairs:
        if key == "baudrate":
            try:
                ours["baudrate"] = int(value)
            except ValueError:
                raise ValueError(
                    f"GPS URI {text!r}: baudrate={value!r} is not an integer"
                ) from None
        elif key == "rollover":
            try:
                ours["rollover"] = parse_rollover(value)
            except ValueError:
                raise ValueError(
                    f"GPS URI {text!r}: rollover={value!r}: expected YYYY-MM-DD or off"
                ) from None
        else:
            theirs.append((key, value))
    if uri.scheme == "serial":
        if theirs:
            names = ", ".join(k for k, _ in theirs)
            raise ValueError(
                f"GPS URI {text!r}: unknown option(s) {names}; serial: accepts "
                f"{', '.join(OWN_OPTIONS)}"
            )
        return uri.path or uri.authority, ours
    accepted = PYSERIAL_OPTIONS.get(uri.scheme, ())
    unknown = [k for k, _ in theirs if k not in accepted]
    if unknown:
        raise ValueError(
            f"GPS URI {text!r}: unknown option(s) {', '.join(unknown)}; {uri.scheme}: accepts "
            f"{', '.join(OWN_OPTIONS + accepted)}"
        )
    # pyserial parses its options itself; flags without a value (ign_set_control) stay bare
    query_out = "&".join(k if v == "" else urlencode({k: v}) for k, v in theirs)
    return base + ("?" + query_out if query_out else ""), ours


class SerialGps(Gps):
    """A GNSS receiver streaming NMEA on a serial port or any pyserial URL.

    Parameters
    ----------
    uri
        Parsed URI (see the module docstring).
    """

    def __init__(self, uri: DeviceUri) -> None:
        super().__init__()
        self.uri = uri.text
        self.url, ours = split_url(uri)
        self.baudrate = ours.get("baudrate", 9600)
        self.rollover = ours.get("rollover", DEFAULT_ROLLOVER_BEFORE)
        self._port = None
        #: in_waiting is readiness only (socket://): read in blocks, see the module doc
        self._block_reads = uri.scheme == "socket"
        self._decoder: NmeaDecoder | None = None
        self._pending: collections.deque[GpsFix] = collections.deque()

    @property
    def bad_sentences(self) -> int:  # type: ignore[override]
        return self._decoder.bad_sentences if self._decoder else 0

    def _open(self) -> None:
        import serial  # pyserial: only this backend needs it

        node = "://" not in self.url  # a device node, not one of pyserial's URL handlers
        try:
            self._port = serial.serial_for_url(
                self.url, baudrate=self.baudrate, timeout=POLL_S, exclusive=node or None
            )
        except (ValueError, KeyError) as exc:
            # an option pyserial's handler does not know (protocol_loop's own message formatting
            # raises KeyError in pyserial 3.5, hence the generic text), or a value it refuses
            # ("Not a valid baudrate: -1"), which is kept in the message
            raise ValueError(
                f"GPS URI {self.uri!r}: pyserial refuses its options ({exc}; "
                f"{', '.join(OWN_OPTIONS)} are ours, the rest must be the URL handler's)"
            ) from None
        except (serial.SerialException, OSError) as exc:
            err = _errno_of(exc)
            if "exclusively lock" in str(exc) or err == _errno.EBUSY:
                raise DeviceInitError(
                    f"opening GPS {self.url}: the port is in use by another program (gpsd? "
                    f"ModemManager? see `fuser -v {self.url}`): {exc}",
                    errno=_errno.EBUSY,
                ) from exc
            raise DeviceInitError(f"opening GPS {self.url}: {exc}", errno=err) from exc
        if node:
            _mark_exclusive(self._port)
        self._decoder = NmeaDecoder(rollover_before=self.rollover)
        self._pending.clear()
        log.info("GPS %s open at %d baud", self.url, self.baudrate)

    def _close(self) -> None:
        if self._port is not None:
            try:
                self._port.close()
            except OSError as exc:
                log.warning("closing GPS %s: %s", self.url, exc)
            self._port = None

    def _read(self, timeout: float | None) -> GpsFix | None:
        import serial

        until = deadline(timeout)
        polled = False
        while not self._pending:
            left = remaining(until)
            expired = left is not None and left <= 0.0
            try:
                # read what is there (at least one byte, waiting up to POLL_S for it); once the
                # timeout has run out (or for read(0), a poll) one read of what is already
                # buffered, so a stream that never completes an epoch cannot hold us past it
                waiting = self._port.in_waiting
                if expired and (polled or not waiting):
                    return None
                polled = expired
                if self._block_reads:
                    data = self._read_block()
                else:
                    data = self._port.read(max(1, min(waiting, BLOCK)))
            except (serial.SerialException, OSError) as exc:
                raise DeviceIOError(
                    f"reading GPS {self.url}: {exc}", errno=_errno_of(exc) or _errno.EIO
                ) from exc
            if data:
                self._pending.extend(
                    f
                    for f in self._decoder.feed(data, time.monotonic_ns())
                    if isinstance(f, GpsFix)
                )
        return self._pending.popleft()

    def _read_block(self) -> bytes:
        """socket://: the first byte (waiting up to POLL_S), then what is there, not waiting."""
        first = self._port.read(1)
        if not first:
            return first
        self._port.timeout = 0  # pyserial's socket read then takes what select says is there
        try:
            return first + self._port.read(BLOCK - 1)
        finally:
            self._port.timeout = POLL_S


def _mark_exclusive(port) -> None:
    """``TIOCEXCL`` on an open tty: further opens by other (non-root) programs fail with EBUSY."""
    import fcntl
    import termios

    try:
        fcntl.ioctl(port.fileno(), termios.TIOCEXCL)
    except (OSError, AttributeError, ValueError) as exc:  # not a tty (a test double): no lock
        log.debug("GPS %s: no TIOCEXCL (%s)", getattr(port, "port", port), exc)


def _errno_of(exc: BaseException) -> int | None:
    """The errno behind a pyserial exception (it often wraps an OSError without copying it)."""
    for e in (exc, exc.__cause__, exc.__context__):
        if isinstance(e, OSError) and e.errno:
            return e.errno
    if exc.args and isinstance(exc.args[0], int):
        return exc.args[0]
    return None

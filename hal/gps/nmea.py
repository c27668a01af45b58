"""NMEA 0183 stream decoder: bytes in, one :class:`hal.types.GpsFix` per epoch out.

Sentences are parsed by pynmeagps (``NMEAReader.parse`` with checksum validation); this module only
frames the byte stream into sentences and merges the sentences of one epoch, the way gpsd does.

Framing
    A sentence runs from ``$`` to the end of its line. Bytes before the ``$`` on a line (binary
    noise, a UBX packet, a NUL) and lines that do not parse (bad checksum, truncated, unknown
    layout, not UTF-8) are counted in ``bad_sentences`` and skipped; they never stop the stream.
    Lines starting with ``#`` are comments of the gpsd log format and are ignored, not counted.

Sentences without a checksum
    The checksum is optional in NMEA 0183 (some receivers, e.g. the HP 58534A, never send one)
    and gpsd accepts such sentences. Without a checksum nothing proves the sentence is whole, so
    one is used only when it is provably well formed: a type we decode, printable ASCII, exactly
    one of the field counts the NMEA versions define for that type (``UNCHECKED_FIELD_COUNTS``:
    a sentence cut short, or two merged, has another count) and every non-empty field converting
    to its type (pynmeagps silently blanks a field it cannot read; here that rejects the
    sentence). Such sentences are counted in ``unchecked`` (and in ``sentences``); those failing
    the rule are bad sentences. A checksum-less sentence of a type we do not decode is counted
    in ``unchecked`` and otherwise ignored, as any sentence we do not decode.

Epochs (the grouping rule)
    GGA, RMC, GLL, GNS and ZDA carry the UTC time of day; GSA and VTG do not and belong to the
    epoch in progress. An epoch ends when a sentence carries a *different* time of day (the first
    sentence of the next epoch), or when its *cycle ender* arrives: the decoder learns, from the
    first complete epoch, which decoded sentence type came last before the time changed (as gpsd
    learns its "cycle ender"), so later epochs are reported without waiting for the next one. If a
    sentence of an already reported epoch turns up later (the ender was wrong), the ender is
    forgotten and learned again; at the end of a stream ``flush()`` reports the epoch in progress.
    Unlike gpsd, a cycle whose ender never came is still reported (when the next epoch starts):
    gpsd clears it unreported, losing a valid fix (or the first "no fix"), which is wrong for
    guidance. The differences this leaves on gpsd's logs are listed in tests/unit/test_nmea.py.
    Any talker is accepted (GP, GN, GL, GA, GB, BD, ...): the sentence type is the formatter.

Fields (gpsd's conventions, checked against gpsd's own decodings in ``*.log.chk``)
    ``utc`` needs a date, from RMC with a valid fix (2-digit year, century 2000) or ZDA
    (4-digit year), carried over to later epochs and advanced past midnight. The time of day is
    taken from GGA and ZDA always, from RMC/GLL/GNS only when they claim a fix (without one it
    is the receiver's clock guess: 1999-08-21 on an MTK chip). A date before
    ``rollover_before`` (default 2017-01-01, the last leap second gpsd's build knows, 18 s) is
    taken to come from a receiver hit by the 10-bit GPS week rollover and is moved forward by
    1024 weeks, as gpsd does.
    ``mode`` (0 unknown, 1 no fix, 2 = 2D, 3 = 3D): GGA's when the epoch has one (quality 0, 8
    = simulated, or 0 satellites -> no fix; an altitude -> 3D, else 2D), else GSA's fix type,
    else RMC/GLL status (A -> a fix whose dimension is the last known one, 2D at first; V -> no
    fix). Position comes from sentences that claim a real fix only (the last one of the epoch
    wins); ``alt`` is GGA's (mean sea level) and only with a 3D fix. ``speed`` is m/s (knots
    times 1852/3600). A field the receiver left empty is None, never 0; so is an HDOP of 99.99
    (receivers' "no DOP").
"""

from __future__ import annotations

import datetime as _dt
import logging
import re
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Literal

from pynmeagps import VALNONE, NMEAReader
from pynmeagps.exceptions import NMEAMessageError, NMEAParseError, NMEATypeError

from hal.types import GpsFix

log = logging.getLogger(__name__)

#: knots -> m/s (1 nautical mile = 1852 m, exactly)
KNOT = 1852.0 / 3600.0
#: the 10-bit GPS week counter wraps after 1024 weeks
WEEK_ROLLOVER = _dt.timedelta(weeks=1024)
#: gpsd's build-time reference: the leap second of 2017-01-01 (GPS - UTC = 18 s)
DEFAULT_ROLLOVER_BEFORE = _dt.date(2017, 1, 1)
#: sentence types that carry the UTC time of day
TIMED = frozenset({"GGA", "RMC", "GLL", "GNS", "ZDA"})
#: sentence types merged into a fix
DECODED = TIMED | {"GSA", "VTG"}
#: GGA quality of a simulated position
SIMULATED_QUALITY = 8
#: NMEA 2.3+ mode indicators meaning "no real fix": N not valid, S simulator
NO_FIX_MODES = ("N", "S")
#: a line longer than this without a newline is noise (NMEA allows 82 characters)
MAX_LINE = 1024
#: data field counts a sentence without checksum must have exactly, per type: NMEA 2.0, plus
#: the mode indicator of 2.3 (RMC, GLL, VTG) and the nav status / system id of 4.1 (RMC, GNS, GSA)
UNCHECKED_FIELD_COUNTS = {
    "GGA": (14,),
    "RMC": (11, 12, 13),
    "GLL": (6, 7),
    "GNS": (12, 13),
    "ZDA": (6,),
    "GSA": (17, 18),
    "VTG": (8, 9),
}

#: address field of a sentence: talker + type, or P + maker + type (proprietary)
_HEADER = re.compile(rb"[A-Z][A-Z0-9]{2,9}")

ErrorPolicy = Literal["ignore", "yield", "raise"]


class NmeaError(ValueError):
    """A sentence that could not be used (bad checksum, truncated, malformed)."""

    def __init__(self, message: str, raw: bytes = b"") -> None:
        super().__init__(message)
        self.raw = raw


#: a time of day after the first and then before the second is a pass through midnight
_MIDNIGHT_WRAP = (_dt.time(23, 0), _dt.time(1, 0))


def _same_time(a: _dt.time, b: _dt.time) -> bool:
    """Same epoch: equal to the 10 ms that NMEA's hhmmss.ss carries (a Magellan prints GLL's
    time to the ms, 120827.523, and GGA's of the same epoch as 120827.52)."""
    ca = round(((a.hour * 60 + a.minute) * 60 + a.second) * 100 + a.microsecond / 1e4)
    cb = round(((b.hour * 60 + b.minute) * 60 + b.second) * 100 + b.microsecond / 1e4)
    return ca == cb


def _dop(value) -> float | None:
    """A DOP, or None for the 99.99 that receivers send for "no DOP" (BT-451, the simulator)."""
    return None if value is None or float(value) >= 99.0 else float(value)


def _value(msg: object, name: str):
    """A field of a pynmeagps message, or None when it is empty or absent."""
    value = getattr(msg, name, "")
    return None if value == "" or value is None else value


@dataclass
class _Epoch:
    """Sentences of one epoch merged so far (mutable while the epoch is open)."""

    tod: _dt.time | None = None
    tod_valid: bool = False
    date: _dt.date | None = None
    lat: float | None = None
    lon: float | None = None
    alt: float | None = None
    gsa_mode: int | None = None
    gga_mode: int | None = None
    status_mode: int | None = None
    sats: int | None = None
    hdop: float | None = None
    speed: float | None = None
    course: float | None = None
    kinds: list[str] = field(default_factory=list)
    sentences: list[str] = field(default_factory=list)


class NmeaDecoder:
    """Turn an NMEA byte stream into GPS fixes, one per epoch.

    Parameters
    ----------
    errors
        What to do with a bad sentence: ``"ignore"`` counts and skips it (the default, what the
        backends use), ``"yield"`` also returns it as an :class:`NmeaError` among the fixes,
        ``"raise"`` raises :class:`NmeaError`.
    rollover_before
        Dates before this one are moved forward by 1024 weeks (GPS week rollover); None keeps the
        receiver's date as it is.
    clock
        Host clock for ``GpsFix.t_host_ns`` (``time.monotonic_ns``).

    Attributes
    ----------
    bad_sentences
        Sentences or fragments skipped so far.
    sentences
        Sentences parsed so far (of any type), the unchecked ones included.
    unchecked
        Sentences accepted without a checksum (see the module docstring).
    """

    def __init__(
        self,
        *,
        errors: ErrorPolicy = "ignore",
        rollover_before: _dt.date | None = DEFAULT_ROLLOVER_BEFORE,
        clock: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        if errors not in ("ignore", "yield", "raise"):
            raise ValueError(f"errors={errors!r}: expected 'ignore', 'yield' or 'raise'")
        self.errors = errors
        self.rollover_before = rollover_before
        self._clock = clock
        self.bad_sentences = 0
        self.sentences = 0
        self.unchecked = 0

        self._buf = b""
        self._epoch = _Epoch()
        self._ender: str | None = None  # learned last sentence type of a cycle
        self._ender_failures = 0
        self._last_mode = 0  # mode of the last reported epoch
        self._reported_tod: _dt.time | None = None  # time of day of the last reported epoch
        self._date: _dt.date | None = None  # last date seen, carried to later epochs
        self._date_tod: _dt.time | None = None  # time of day at which _date was last valid

    # ------------------------------------------------------------------ stream side
    def feed(self, data: bytes, t_host_ns: int | None = None) -> list[GpsFix | NmeaError]:
        """Decode ``data`` (any chunk of the stream) and return the epochs it completed.

        Parameters
        ----------
        data
            Bytes as read from the port or file; sentences may be split across chunks.
        t_host_ns
            Host time of reception; ``clock()`` when None.

        Raises
        ------
        NmeaError
            Only with ``errors="raise"``, on the first bad sentence.
        """
        out: list[GpsFix | NmeaError] = []
        self._buf += data
        while True:
            cut = self._buf.find(b"\n")
            if cut < 0:
                if len(self._buf) > MAX_LINE:  # a flood without newline: noise
                    self._bad(out, "line too long", self._buf[:80])
                    self._buf = b""
                break
            line, self._buf = self._buf[: cut + 1], self._buf[cut + 1 :]
            out.extend(self.feed_line(line, t_host_ns))
        return out

    def feed_line(self, line: bytes, t_host_ns: int | None = None) -> list[GpsFix | NmeaError]:
        """Decode one line (with or without its line ending); see :meth:`feed`."""
        out: list[GpsFix | NmeaError] = []
        line = line.strip(b"\r\n")
        if not line.strip() or line.startswith(b"#"):
            return out
        start = line.find(b"$")
        if start < 0:
            self._bad(out, "no sentence start '$'", line)
            return out
        if line[:start].strip(b" \t"):
            self._bad(out, "noise before '$'", line[:start])
        # a second '$' means a sentence was cut short and another one starts
        while True:
            nxt = line.find(b"$", start + 1)
            if nxt < 0:
                break
            self._bad(out, "truncated sentence", line[start:nxt])
            start = nxt
        self._sentence(line[start:], out, t_host_ns)
        return out

    def flush(self, t_host_ns: int | None = None) -> list[GpsFix]:
        """End of stream: report the epoch in progress; returns [] when there is none."""
        fix = self._close_epoch(t_host_ns)
        return [fix] if fix is not None else []

    def decode_lines(self, lines: Iterable[bytes]) -> Iterator[GpsFix | NmeaError]:
        """Decode a whole finite stream of lines, the last epoch included."""
        for line in lines:
            yield from self.feed_line(line)
        yield from self.flush()

    # ------------------------------------------------------------------ parsing
    def _bad(self, out: list, reason: str, raw: bytes) -> None:
        self.bad_sentences += 1
        err = NmeaError(f"bad NMEA ({reason}): {raw[:80]!r}", raw)
        log.debug("%s", err)
        if self.errors == "raise":
            raise err
        if self.errors == "yield":
            out.append(err)

    def _sentence(self, raw: bytes, out: list, t_host_ns: int | None) -> None:
        if b"\x00" in raw:
            self._bad(out, "NUL byte", raw)
            return
        checked = b"*" in raw
        if not checked:
            header = raw[1:].split(b",", 1)[0]
            if b"," not in raw or not _HEADER.fullmatch(header):
                self._bad(out, "no checksum and no sentence type", raw)
                return
            if header[2:].decode() not in UNCHECKED_FIELD_COUNTS or header.startswith(b"P"):
                self.sentences += 1  # a type we do not decode: nothing to check it against
                self.unchecked += 1
                return
        try:
            if checked:
                msg = NMEAReader.parse(raw)  # VALCKSUM: a wrong checksum raises
            else:
                msg = self._parse_unchecked(raw)
        except (NMEAParseError, NMEAMessageError, NMEATypeError, UnicodeDecodeError) as exc:
            self._bad(out, str(exc).splitlines()[0][:60] if str(exc) else "parse error", raw)
            return
        except Exception as exc:  # noqa: BLE001
            # pynmeagps raises assorted types (ValueError, IndexError, ...) on fields that do not
            # convert; a sentence it cannot read is a bad sentence, counted, never fatal
            self._bad(out, f"{type(exc).__name__}: {exc}"[:60], raw)
            return
        if msg is None:  # a well-formed sentence of a type pynmeagps does not know
            self.sentences += 1
            return
        self.sentences += 1
        self.unchecked += not checked
        kind = msg.msgID
        if kind not in DECODED:
            return
        text = raw.decode("ascii", "replace")
        # a timed sentence with its time field empty joins the epoch in progress
        tod = _value(msg, "time") if kind in TIMED else None
        ep = self._epoch
        if tod is not None and ep.tod is not None and not _same_time(tod, ep.tod):
            fix = self._close_epoch(t_host_ns, next_kind=kind)
            if fix is not None:
                out.append(fix)
            ep = self._epoch
        elif (
            tod is not None
            and ep.tod is None
            and not ep.kinds
            and self._reported_tod is not None
            and _same_time(tod, self._reported_tod)
        ):
            # a sentence of the epoch already reported: the learned ender was wrong
            self._forget_ender()
        elif tod is None and not ep.kinds and self._reported_tod is not None and self._ender:
            # an untimed sentence right after the ender: probably still the reported epoch
            self._forget_ender()
        if tod is not None:
            ep.tod = tod
        try:
            getattr(self, f"_merge_{kind.lower()}")(msg, ep)
        except (TypeError, ValueError) as exc:  # a field of an unexpected type: skip the sentence
            self._bad(out, f"{kind}: {exc}"[:60], raw)
            return
        ep.kinds.append(kind)
        ep.sentences.append(text)
        if self._ender is not None and kind == self._ender and ep.tod is not None:
            fix = self._close_epoch(t_host_ns)
            if fix is not None:
                out.append(fix)

    @staticmethod
    def _parse_unchecked(raw: bytes):
        """Parse a sentence sent without checksum, or raise NMEAParseError if it is not provably
        whole (see the module docstring)."""
        if any(b < 0x20 or b > 0x7E for b in raw):
            raise NMEAParseError("no checksum and not printable ASCII")
        header, *fields = raw.decode("ascii").split(",")
        kind = header[3:]  # after "$" and the talker
        if len(fields) not in UNCHECKED_FIELD_COUNTS[kind]:
            raise NMEAParseError(
                f"no checksum and {len(fields)} fields (a {kind} has "
                f"{' or '.join(map(str, UNCHECKED_FIELD_COUNTS[kind]))})"
            )
        msg = NMEAReader.parse(raw + b"*00", validate=VALNONE)
        # pynmeagps sets one attribute per field, in order, and leaves a field it cannot
        # convert empty: a non-empty field read as empty is damage no checksum would catch
        values = [v for k, v in vars(msg).items() if not k.startswith("_")]
        if len(values) != len(fields):
            raise NMEAParseError(f"no checksum and {len(values)} of {len(fields)} fields read")
        for i, (text, value) in enumerate(zip(fields, values, strict=True)):
            if text != "" and (value == "" or value is None):
                raise NMEAParseError(f"no checksum and field {i + 1} {text!r} unreadable")
        return msg

    def _forget_ender(self) -> None:
        self._ender_failures += 1
        log.debug("NMEA cycle ender %s was wrong; learning again", self._ender)
        self._ender = None

    def _close_epoch(self, t_host_ns: int | None, next_kind: str | None = None) -> GpsFix | None:
        ep, self._epoch = self._epoch, _Epoch()
        if not ep.kinds:
            return None
        if (
            set(ep.kinds) <= {"ZDA"}
            and ep.tod is not None
            and self._reported_tod is not None
            and _same_time(ep.tod, self._reported_tod)
        ):
            return None  # a repeated ZDA of the epoch just reported adds nothing
        last = ep.kinds[-1]
        if (
            next_kind is not None
            and self._ender is None
            and self._ender_failures < 3
            and ep.kinds.count(last) == 1  # two GSA (GPS + GLONASS) cannot end a cycle
        ):
            self._ender = last  # the type that ended this cycle
        self._reported_tod = ep.tod
        return self._make_fix(ep, self._clock() if t_host_ns is None else t_host_ns)

    # one merge method per sentence type; fields are pynmeagps attribute names
    def _merge_gga(self, msg, ep: _Epoch) -> None:
        quality = _value(msg, "quality")
        alt = _value(msg, "alt")
        sats = _value(msg, "numSV")
        # a fix from zero satellites is no fix (Garmin 25LP and Hemisphere send quality 1 with
        # 00 satellites; gpsd agrees); 3D when the altitude is given
        # quality 8 is a simulated position (a Garmin Geko in demo mode): never a fix to walk by
        fixed = (
            quality is not None
            and int(quality) not in (0, SIMULATED_QUALITY)
            and (sats is None or int(sats) > 0)
        )
        if quality is not None:
            ep.gga_mode = 1 if not fixed else (3 if alt is not None else 2)
            ep.tod_valid = True  # gpsd takes GGA's time with or without a fix
        if fixed:
            self._position(msg, ep)
            if alt is not None:
                ep.alt = float(alt)
        if sats is not None:
            ep.sats = int(sats)
        hdop = _dop(_value(msg, "HDOP"))
        if hdop is not None:
            ep.hdop = float(hdop)

    def _merge_rmc(self, msg, ep: _Epoch) -> None:
        valid = _value(msg, "status") == "A" and _value(msg, "posMode") not in NO_FIX_MODES
        ep.status_mode = 2 if valid else 1
        date = _value(msg, "date")
        if valid and isinstance(date, _dt.date):
            # without a fix the date is the receiver's clock guess (gpsd ignores it too)
            ep.date = date
        if valid:
            ep.tod_valid = True
            self._position(msg, ep)
            speed = _value(msg, "spd")
            if speed is not None:
                ep.speed = float(speed) * KNOT
            course = _value(msg, "cog")
            if course is not None:
                ep.course = float(course)

    def _merge_gll(self, msg, ep: _Epoch) -> None:
        valid = _value(msg, "status") == "A" and _value(msg, "posMode") not in NO_FIX_MODES
        if ep.status_mode is None or ep.status_mode < 2:
            ep.status_mode = 2 if valid else 1
        if valid:
            ep.tod_valid = True
            self._position(msg, ep)

    def _merge_gns(self, msg, ep: _Epoch) -> None:
        modes = str(_value(msg, "posMode") or "")
        valid = bool(modes) and any(c not in "NS" for c in modes)
        if valid:
            ep.tod_valid = True
            self._position(msg, ep)
            alt = _value(msg, "alt")
            if alt is not None:
                ep.alt = float(alt)
        sats = _value(msg, "numSV")
        if sats is not None and ep.sats is None:
            ep.sats = int(sats)
        hdop = _dop(_value(msg, "HDOP"))
        if hdop is not None and ep.hdop is None:
            ep.hdop = float(hdop)

    def _merge_zda(self, msg, ep: _Epoch) -> None:
        day, month, year = (_value(msg, k) for k in ("day", "month", "year"))
        if day is None or month is None or year is None:
            return
        try:
            ep.date = _dt.date(int(year), int(month), int(day))
        except ValueError:
            return
        ep.tod_valid = True

    def _merge_gsa(self, msg, ep: _Epoch) -> None:
        nav = _value(msg, "navMode")
        if nav is not None and int(nav) in (1, 2, 3):
            # several GSA (one per constellation) may come; the best fix type wins
            ep.gsa_mode = max(ep.gsa_mode or 0, int(nav))
        hdop = _dop(_value(msg, "HDOP"))
        if hdop is not None and ep.hdop is None:
            ep.hdop = float(hdop)

    def _merge_vtg(self, msg, ep: _Epoch) -> None:
        if _value(msg, "posMode") == "N":
            return
        speed = _value(msg, "sogn")
        if speed is not None:
            ep.speed = float(speed) * KNOT
        elif _value(msg, "sogk") is not None:
            ep.speed = float(_value(msg, "sogk")) / 3.6
        course = _value(msg, "cogt")
        if course is not None:
            ep.course = float(course)

    @staticmethod
    def _position(msg, ep: _Epoch) -> None:
        lat, lon = _value(msg, "lat"), _value(msg, "lon")
        if lat is not None and lon is not None:
            ep.lat, ep.lon = float(lat), float(lon)

    # ------------------------------------------------------------------ fix
    def _epoch_date(self, ep: _Epoch) -> _dt.date | None:
        """The date of ``ep``: its own, or the last one seen, advanced past midnight."""
        if ep.date is not None:
            date = ep.date
            if (
                date == self._date
                and ep.tod is not None
                and self._date_tod is not None
                and ep.tod.replace(tzinfo=None) < _MIDNIGHT_WRAP[1]
                and self._date_tod.replace(tzinfo=None) >= _MIDNIGHT_WRAP[0]
            ):
                # the time of day passed midnight but the sentence's date did not (a receiver's
                # date lags by an epoch; seen with ZDA-only logs): without this UTC steps back
                # a day
                date += _dt.timedelta(days=1)
            self._date, self._date_tod = date, ep.tod
            return date
        if self._date is None:
            return None
        if ep.tod is not None and self._date_tod is not None and ep.tod < self._date_tod:
            self._date += _dt.timedelta(days=1)  # the day changed since the last dated epoch
        if ep.tod is not None:
            self._date_tod = ep.tod
        return self._date

    def _make_fix(self, ep: _Epoch, t_host_ns: int) -> GpsFix:
        if ep.gga_mode is not None:
            mode = ep.gga_mode
        elif ep.gsa_mode is not None:
            mode = ep.gsa_mode
        elif ep.status_mode is not None:
            mode = ep.status_mode
        else:
            mode = 0
        if ep.gga_mode is None and ep.gsa_mode is None and mode == 2 and self._last_mode == 3:
            # RMC/GLL say "valid fix" but not its dimension: keep the last known one (as gpsd)
            mode = 3
        self._last_mode = mode
        utc = None
        date = self._epoch_date(ep)
        if date is not None and ep.tod is not None and ep.tod_valid:
            if self.rollover_before is not None and date < self.rollover_before:
                date += WEEK_ROLLOVER
            utc = _dt.datetime.combine(date, ep.tod.replace(tzinfo=None), tzinfo=_dt.UTC)
        t_device_ns = None
        if utc is not None:
            delta = utc - _dt.datetime(1970, 1, 1, tzinfo=_dt.UTC)
            t_device_ns = (delta.days * 86_400 + delta.seconds) * 1_000_000_000 + (
                delta.microseconds * 1000
            )
        return GpsFix(
            t_host_ns=t_host_ns,
            utc=utc,
            lat=ep.lat if mode != 1 else None,
            lon=ep.lon if mode != 1 else None,
            alt=ep.alt if mode == 3 else None,
            mode=mode,
            sats=ep.sats,
            hdop=ep.hdop,
            speed=ep.speed if mode >= 2 else None,
            course=ep.course if mode >= 2 else None,
            t_device_ns=t_device_ns,
            sentences=tuple(ep.sentences),
        )


def fix_to_json(fix: GpsFix) -> dict:
    """The JSON object of ``omnihelm gps --json`` for ``fix`` (None fields kept as null)."""
    utc = None
    if fix.utc is not None:
        utc = fix.utc.isoformat(timespec="milliseconds").replace("+00:00", "Z")
    return {
        "utc": utc,
        "lat": fix.lat,
        "lon": fix.lon,
        "alt": fix.alt,
        "mode": fix.mode,
        "sats": fix.sats,
        "hdop": fix.hdop,
        "speed": fix.speed,
        "course": fix.course,
        "t_host_ns": fix.t_host_ns,
    }

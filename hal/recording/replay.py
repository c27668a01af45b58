"""Recorded sessions as devices: SessionCamera, SessionImu, SessionGps.

Each reads one session file (``SessionWriter``'s format) and gives back exactly the samples that
were recorded (same ``t_host_ns``, ``t_device_ns``, values, bit-identical images): replay does not
restamp. ``rate`` sets the pace: 1.0 at recorded pace (the session's first message is released
when the device opens), 2.0 twice as fast, 0 as fast as possible.

A damaged file (cut by power loss, corrupted) replays up to the damage; then the device logs one
warning naming the file and ends like a finished file (``EOFError`` from ``_read``), or, with
``strict=True``, raises :class:`hal.errors.DeviceIOError`.

Used by the ``file:`` backends of cameras, IMUs and GPS receivers for ``.mcap`` paths::

    file:///data/run1.mcap?rate=1.0&strict=0
"""

from __future__ import annotations

import datetime as _dt
import logging
import math
import os
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from hal.camera.base import Camera
from hal.device import pace_now, wait_until
from hal.errors import DeviceIOError, RecordingError
from hal.gps.base import Gps
from hal.imu.base import Imu
from hal.recording import schemas as sch
from hal.recording.reader import SessionMessage, SessionReader
from hal.types import Frame, GpsFix, ImuSample
from hal.uri import DeviceUri, parse_bool, parse_rate

log = logging.getLogger(__name__)

#: URI options every session device accepts (``uri.take_options(SESSION_OPTIONS)``)
SESSION_OPTIONS = {"rate": parse_rate, "strict": parse_bool}


class _SessionSource:
    """Pacing and damage handling shared by the three session devices (a mixin of Device)."""

    #: topics this device reads
    TOPICS: tuple[str, ...] = ()
    #: the device whose clock exceptions apply (format 2's /omnihelm/clock_exceptions)
    DEVICE = ""

    def _init_session(self, source: str | os.PathLike | DeviceUri, rate: float, strict: bool):
        if isinstance(source, DeviceUri):  # built by open_camera/open_imu/open_gps
            options = source.take_options(SESSION_OPTIONS)
            rate = options.get("rate", rate)
            strict = options.get("strict", strict)
            path = source.path
        else:
            path = source
        if not rate >= 0.0:  # also refuses NaN
            raise ValueError(f"session {path}: rate={rate!r}: expected a number >= 0")
        self.path = Path(path)
        self.uri = f"file://{self.path}"
        self.rate = float(rate)
        self.realtime = self.rate > 0.0  # rate 0: samples come as fast as they are read
        self.strict = bool(strict)
        self._reader: SessionReader | None = None
        self._samples: Iterator[Any] | None = None
        self._next: Any = None
        self._t0_log = 0
        self._t0_wall = 0.0

    def _open(self) -> None:
        try:
            self._reader = SessionReader(self.path)
        except RecordingError as exc:
            raise DeviceIOError(str(exc), errno=exc.errno) from exc
        self._samples = self._convert(self._reader.messages(self.TOPICS))
        self._t0_log = self._reader.start_time or 0
        self._t0_wall = pace_now()
        self._next = None

    def _close(self) -> None:
        if self._samples is not None:
            self._samples.close()
        if self._reader is not None:
            self._reader.close()
        self._reader = self._samples = self._next = None

    def _read(self, timeout: float | None):
        if self._next is None:
            self._next = self._pull()
        if self.rate > 0.0:
            due = self._t0_wall + (self._next.t_host_ns - self._t0_log) / 1e9 / self.rate
            if not wait_until(due, timeout):
                return None
        sample, self._next = self._next, None
        return sample

    def _pull(self):
        try:
            return next(self._samples)
        except StopIteration:
            raise EOFError from None
        except RecordingError as exc:
            if self.strict:
                raise DeviceIOError(str(exc)) from exc
            log.warning("%s; replay ends there", exc)
            raise EOFError from None

    def _convert(self, messages: Iterator[SessionMessage]) -> Iterator[Any]:
        raise NotImplementedError

    def _with_device_times(
        self, messages: Iterator[SessionMessage]
    ) -> Iterator[tuple[SessionMessage, int | None]]:
        """``(message, its sample's device time)``: the channel's mapping, or a clock exception
        written just before it (same log time) for a sample that broke its channel's rule."""
        pending: dict[int, int | None] = {}
        for msg in messages:
            if msg.topic == sch.TOPIC_CLOCK_EXCEPTIONS:
                if msg.message.get("device") == self.DEVICE:
                    pending[int(msg.message["t_host_ns"])] = msg.message.get("t_device_ns")
                continue
            if pending and msg.log_time in pending:
                yield msg, pending.pop(msg.log_time)
            else:
                yield msg, msg.device_time


class SessionCamera(_SessionSource, Camera):
    """Frames of a session file (``/camera/image/compressed``), bit-identical to the recorded ones.

    Parameters
    ----------
    source
        The session ``.mcap`` path, or a parsed URI ``file:///path.mcap?rate=&strict=`` (its
        options override the keywords; unknown options are a ``ValueError``).
    rate
        Pace: 1.0 recorded, 0 as fast as possible.
    strict
        Raise ``DeviceIOError`` at damage instead of ending.

    Attributes
    ----------
    calibration
        The recorded calibration (``calibration.toml`` attachment, its rig mask from the
        recording: :meth:`SessionReader.calibration`), or None; read on first use.
    """

    TOPICS = (sch.TOPIC_IMAGE, sch.TOPIC_EXPOSURE, sch.TOPIC_CLOCK_EXCEPTIONS)
    DEVICE = "camera"

    def __init__(
        self, source: str | os.PathLike | DeviceUri, *, rate: float = 1.0, strict: bool = False
    ) -> None:
        Camera.__init__(self)
        self._init_session(source, rate, strict)
        self._calibration: Any = None
        self._calibration_read = False

    @property
    def calibration(self):  # type: ignore[override]
        """The calibration recorded with the session, or None.

        Raises
        ------
        CalibrationError
            The attachment is there but does not load, or its rig mask is not attached (one
            line naming it; the frames still replay).
        """
        if not self._calibration_read:
            with SessionReader(self.path) as reader:
                self._calibration = reader.calibration()
            self._calibration_read = True
        return self._calibration

    def _convert(self, messages):
        # the writer puts a frame's exposure right before its image, with the same log time
        exposure: tuple[int, float] | None = None
        for msg, t_device in self._with_device_times(messages):
            if msg.topic == sch.TOPIC_EXPOSURE:
                exposure = (msg.log_time, exposure_from_message(msg, self.path))
                continue
            frame = frame_from_message(msg, self.path, t_device)
            if exposure is not None and exposure[0] == msg.log_time:
                frame = replace(frame, exposure_s=exposure[1])
            exposure = None
            yield frame


class SessionImu(_SessionSource, Imu):
    """IMU samples of a session file (``/imu/data_raw`` + ``/imu/temperature``).

    Parameters are those of :class:`SessionCamera`.
    """

    TOPICS = (sch.TOPIC_IMU, sch.TOPIC_IMU_TEMPERATURE, sch.TOPIC_CLOCK_EXCEPTIONS)
    DEVICE = "imu"

    def __init__(
        self, source: str | os.PathLike | DeviceUri, *, rate: float = 1.0, strict: bool = False
    ) -> None:
        Imu.__init__(self)
        self._init_session(source, rate, strict)

    def _convert(self, messages):
        # the writer puts a sample's Temperature right after its Imu, with the same log time
        pending: ImuSample | None = None
        for msg, t_device in self._with_device_times(messages):
            if msg.topic == sch.TOPIC_IMU:
                if pending is not None:
                    yield pending
                pending = imu_from_message(msg, t_device)
            elif pending is not None and msg.log_time == pending.t_host_ns:
                yield replace(pending, temperature=float(msg.message.temperature))
                pending = None
        if pending is not None:
            yield pending


class SessionGps(_SessionSource, Gps):
    """GPS fixes of a session file, from ``/gps/fix_detail`` (every ``GpsFix`` field).

    Parameters are those of :class:`SessionCamera`.
    """

    TOPICS = (sch.TOPIC_FIX_DETAIL,)

    def __init__(
        self, source: str | os.PathLike | DeviceUri, *, rate: float = 1.0, strict: bool = False
    ) -> None:
        Gps.__init__(self)
        self._init_session(source, rate, strict)

    def _convert(self, messages):
        for msg in messages:
            yield fix_from_json(msg.message)


_CHANNEL = object()


def frame_from_message(
    msg: SessionMessage, path: Path | str = "?", t_device_ns: Any = _CHANNEL
) -> Frame:
    """A :class:`Frame` from a decoded ``CompressedImage`` message of a session; its device time
    ``t_device_ns`` (default: the message's, from its channel's clock).

    Raises
    ------
    RecordingError
        The image does not decode to a 2-D ``uint8`` array.
    """
    buf = np.frombuffer(msg.message.data, dtype=np.uint8)
    image = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED) if buf.size else None
    if image is None or image.ndim != 2 or image.dtype != np.uint8:
        raise RecordingError(
            f"session {path}: frame {msg.sequence} at {msg.log_time} ns is not a mono8 "
            f"image (format {msg.message.format!r})"
        )
    return Frame(
        image=np.ascontiguousarray(image),
        seq=msg.sequence,
        t_host_ns=msg.log_time,
        t_device_ns=msg.device_time if t_device_ns is _CHANNEL else t_device_ns,
    )


def exposure_from_message(msg: SessionMessage, path: Path | str = "?") -> float | None:
    """The exposure (s) of a ``/camera/exposure`` message; None, logged, when it holds no
    exposure (its frame then replays as from a camera that gave none)."""
    value = msg.message.get("exposure_s") if isinstance(msg.message, dict) else None
    number = isinstance(value, int | float) and not isinstance(value, bool)
    if number and math.isfinite(value) and value >= 0:
        return float(value)
    log.warning(
        "session %s: exposure at %d ns: expected seconds >= 0, got %r; its frame replays "
        "without one",
        path,
        msg.log_time,
        value,
    )
    return None


def imu_from_message(msg: SessionMessage, t_device_ns: Any = _CHANNEL) -> ImuSample:
    """An :class:`ImuSample` (without temperature) from a decoded ``Imu`` message; its device
    time ``t_device_ns`` (default: the message's)."""
    w, a = msg.message.angular_velocity, msg.message.linear_acceleration
    return ImuSample(
        gyro=(float(w.x), float(w.y), float(w.z)),
        accel=(float(a.x), float(a.y), float(a.z)),
        t_host_ns=msg.log_time,
        t_device_ns=msg.device_time if t_device_ns is _CHANNEL else t_device_ns,
    )


def fix_from_json(obj: dict) -> GpsFix:
    """The :class:`GpsFix` that :func:`hal.recording.writer.fix_to_json` wrote."""
    utc = obj.get("utc")
    return GpsFix(
        t_host_ns=int(obj["t_host_ns"]),
        utc=None if utc is None else _dt.datetime.fromisoformat(utc),
        lat=obj.get("lat"),
        lon=obj.get("lon"),
        alt=obj.get("alt"),
        mode=int(obj.get("mode", 0)),
        sats=obj.get("sats"),
        hdop=obj.get("hdop"),
        speed=obj.get("speed"),
        course=obj.get("course"),
        t_device_ns=obj.get("t_device_ns"),
        sentences=tuple(obj.get("sentences", ())),
    )

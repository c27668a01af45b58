"""SessionWriter: one MCAP file per session, ROS 2 message types, safe against power loss.

Layout of a session file (see ``hal/recording/__init__.py`` for the full description):

- attachments ``calibration.toml`` (the product's calibration format), ``device.json`` and,
  when the calibration names a rig mask, its file's bytes as ``rig-mask.png`` (the attached
  calibration names it so: the recording replays anywhere, :meth:`SessionReader.calibration
  <hal.recording.reader.SessionReader.calibration>`);
  metadata ``omnihelm.session`` (format version, writer) and ``device`` (top-level keys);
- chunks (zstd) closed by time: every ``flush_interval`` seconds (0.5 s) the chunk in progress is
  written out and the file is ``fsync``-ed, so a process killed by SIGKILL or a power cut loses at
  most the last ``flush_interval`` seconds plus what was still queued.

Timestamps (format 2, :mod:`hal.recording.clock`): ``log_time`` is the sample's ``t_host_ns`` (the
stream's timebase); ``publish_time`` = ``header.stamp`` is on the same base: a device's own clock
mapped by the offset fixed at its first sample (recorded in the channel metadata with the drift,
so replay gives the device time back), else the host time. A pipeline result carries its frame's
log time and stamp. Each topic has one channel.

A :class:`RecordingListener` (the live view) sees every channel and message as the file gets
them, the same bytes; with ``path=None`` the writer has no file and only the listener sees them.
"""

from __future__ import annotations

import datetime as _dt
import errno as _errno
import json
import logging
import math
import os
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO

import cv2
import numpy as np
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from mcap_ros2._dynamic import serialize_dynamic

from hal.errors import RecordingError
from hal.recording import schemas as sch
from hal.recording.clock import ClockMap, host_metadata
from hal.recording.listener import NoFile, RecordingListener, Tee
from hal.types import Frame, GpsFix, ImuSample

if TYPE_CHECKING:
    from hal.calibration import Calibration

log = logging.getLogger(__name__)

#: "2": one clock (clock.py), each topic once, /tf, SceneUpdate, Log, DiagnosticArray;
#: "1" (or no version): log_time host, stamp device-or-host per channel (still read and replayed)
FORMAT_VERSION = "2"
#: the attachment of the calibration's rig mask file (the attached calibration names it)
RIG_MASK_ATTACHMENT = "rig-mask.png"
#: every topic the writer fills itself; write_json may not use them
RESERVED_TOPICS = frozenset(
    {
        sch.TOPIC_IMAGE,
        sch.TOPIC_IMU,
        sch.TOPIC_IMU_TEMPERATURE,
        sch.TOPIC_FIX,
        sch.TOPIC_NMEA,
        sch.TOPIC_FIX_DETAIL,
        sch.TOPIC_CLOCK_EXCEPTIONS,
        sch.TOPIC_EXPOSURE,
    }
)
#: JSON schemas write_json takes (the GPS detail is the writer's own)
JSON_WRITE_SCHEMAS = (sch.JSON_ANY, sch.PLACE, sch.IMAGE_ANNOTATIONS, sch.SCENE_UPDATE, sch.LOG)
#: ROS 2 types write_ros takes
ROS_WRITE_SCHEMAS = (sch.POSE_STAMPED, sch.TF_MESSAGE, sch.DIAGNOSTIC_ARRAY)
_GPS_CLOCK_NOTE = (
    "stamped on receipt (host time): the receiver's UTC, from its first fix on, is "
    "/gps/fix_detail t_device_ns and utc"
)


class _SessionFile:
    """The output file as mcap's Writer sees it: every byte goes to the kernel at once.

    No user-space buffer: data handed to ``write`` survives a SIGKILL of the process (it is in the
    page cache); ``sync`` (fsync) makes it survive a power cut too. Deliberately not an
    ``io.RawIOBase``: mcap's Writer would wrap one in a ``BufferedWriter``.
    """

    def __init__(self, raw: BinaryIO) -> None:
        self._raw = raw
        self._offset = raw.tell()

    def write(self, data) -> int:
        view = memoryview(data).cast("B")
        done = 0
        while done < len(view):
            n = self._raw.write(view[done:])
            if n is None or n <= 0:  # a raw file may accept part of the data, never none of it
                raise OSError(_errno.EIO, "write accepted no data")
            done += n
            self._offset += n
        return done

    def tell(self) -> int:
        return self._offset

    def flush(self) -> None:
        self._raw.flush()

    def sync(self) -> None:
        self._raw.flush()
        os.fsync(self._raw.fileno())

    def truncate_to(self, offset: int) -> None:
        os.ftruncate(self._raw.fileno(), offset)

    def close(self) -> None:
        self._raw.close()


def _default_opener(path: Path) -> BinaryIO:
    return open(path, "wb", buffering=0)  # noqa: SIM115 - closed by SessionWriter.close


class SessionWriter:
    """Write one session (frames, IMU samples, GPS fixes, JSON channels) to an MCAP file.

    Not thread-safe: call it from one thread (the record loop's writer thread).

    Parameters
    ----------
    path
        Output ``.mcap`` file; replaced if it exists. None: no file (only ``listener`` sees
        the session: the live view without ``--record``).
    calibration
        The camera's calibration, stored as the attachment ``calibration.toml``; its rig mask
        file, if it names one, as the attachment ``rig-mask.png`` (:data:`RIG_MASK_ATTACHMENT`),
        which the attached calibration names instead of the file's path.
    device
        Description of the device (URIs, models, serial numbers), JSON-serialisable; stored as the
        attachment ``device.json`` and the metadata record ``device``.
    flush_interval
        Seconds between chunk flushes + fsync: the most a SIGKILL or power cut can lose.
    chunk_size
        A chunk is also closed when it holds this many bytes.
    png_level
        zlib level of the PNG frames (0-9): 1 is faster than OpenCV's default 3 for a slightly
        larger file.
    opener
        Opens ``path`` for binary writing with no buffering (tests inject a failing file here).
    listener
        Sees every channel and message as written (:class:`RecordingListener`); None: none.

    Raises
    ------
    RecordingError
        The file cannot be created or its header written (errno kept), or the calibration's
        rig mask file cannot be read or is not its mask (checked before the file is made).
    """

    def __init__(
        self,
        path: str | os.PathLike | None,
        *,
        calibration: Calibration | None = None,
        device: dict | None = None,
        flush_interval: float = 0.5,
        chunk_size: int = 4 * 1024 * 1024,
        png_level: int = 1,
        opener: Callable[[Path], BinaryIO] = _default_opener,
        listener: RecordingListener | None = None,
    ) -> None:
        self.path = None if path is None else Path(path)
        self.flush_interval = float(flush_interval)
        self._png_params = [cv2.IMWRITE_PNG_COMPRESSION, int(png_level)]
        self._schemas: dict[str, int] = {}
        self._encoders: dict[str, Callable[[Any], bytes]] = {}
        self._channels: dict[str, tuple[int, str]] = {}
        #: device -> its clock's mapping onto the base (None: host stamps), set by its first sample
        self._clocks: dict[str, ClockMap | None] = {}
        self._clock_warned: set[str] = set()
        self._sequence: Counter[str] = Counter()
        #: messages written per topic (after a write failure: those in the file, up to its cut)
        self.counts: Counter[str] = Counter()
        self._synced_counts: Counter[str] = Counter()
        self.error: RecordingError | None = None
        self._closed = False
        self._dirty = False
        self._good_offset = 0
        self._last_sync = time.monotonic()
        # everything that can refuse its input is serialised before the file exists
        device_json = None if device is None else json.dumps(device, sort_keys=True, default=str)
        calibration_toml, mask_png = self._calibration_attachments(calibration)
        if self.path is None:
            self._file = self._mcap = NoFile()
        else:
            try:
                self._file = _SessionFile(opener(self.path))
            except OSError as exc:
                raise self._error("cannot create the recording", exc) from exc
            compression = CompressionType.ZSTD
            self._mcap = McapWriter(self._file, chunk_size=chunk_size, compression=compression)
        if listener is not None:
            self._mcap = Tee(self._mcap, listener)
        try:
            self._mcap.start(profile="ros2", library=f"omnihelm-session/{FORMAT_VERSION}")
            self._mcap.add_metadata(
                "omnihelm.session",
                {
                    "format_version": FORMAT_VERSION,
                    "created_utc": _dt.datetime.now(_dt.UTC).isoformat(),
                    "log_time": "the stream's timebase (t_host_ns: host monotonic clock, or "
                    "the anchored time of a source without one), ns",
                    "stamp": "header.stamp = publish_time: the time the sample was taken, on the "
                    "log_time base; device clocks mapped (channel metadata omnihelm.clock.*)",
                    "flush_interval_s": repr(self.flush_interval),
                },
            )
            if device is not None:
                data = device_json.encode()
                self._mcap.add_attachment(0, 0, "device.json", "application/json", data)
                flat = {
                    str(k): v if isinstance(v, str) else json.dumps(v, default=str)
                    for k, v in device.items()
                }
                self._mcap.add_metadata("device", flat)
            if calibration_toml is not None:
                data = calibration_toml.encode()
                self._mcap.add_attachment(0, 0, "calibration.toml", "application/toml", data)
            if mask_png is not None:
                self._mcap.add_attachment(0, 0, RIG_MASK_ATTACHMENT, "image/png", mask_png)
            self._sync()
        except OSError as exc:
            error = self._fail("cannot write the recording header", exc)
            self._close_file()  # the caller never gets this writer to close
            raise error from exc

    # ---------------------------------------------------------------- public writes
    def write_frame(self, frame: Frame) -> None:
        """Write one frame as ``sensor_msgs/msg/CompressedImage`` (mono8 PNG, lossless), after
        its exposure on ``/camera/exposure`` when the camera gave one.

        Raises
        ------
        ValueError
            The image is not a 2-D ``uint8`` array, or the exposure not seconds >= 0.
        RecordingError
            The file could not be written (disk full, card removed); the recording has ended.
        """
        image = frame.image
        exposure = frame.exposure_s
        if exposure is not None and not (math.isfinite(exposure) and exposure >= 0):
            raise ValueError(f"frame {frame.seq}: expected an exposure >= 0 s, got {exposure}")
        if not isinstance(image, np.ndarray) or image.ndim != 2 or image.dtype != np.uint8:
            raise ValueError(
                f"frame {frame.seq}: expected a 2-D uint8 image, got "
                f"{getattr(image, 'dtype', type(image))} of shape {getattr(image, 'shape', '?')}"
            )
        ok, png = cv2.imencode(".png", np.ascontiguousarray(image), self._png_params)
        if not ok:
            raise ValueError(f"frame {frame.seq}: OpenCV could not encode it as PNG")
        stamp = self._sample_stamp("camera", frame.t_host_ns, frame.t_device_ns)
        if exposure is not None:
            self._add_json(
                sch.TOPIC_EXPOSURE,
                {"exposure_s": float(exposure)},
                frame.t_host_ns,
                stamp,
                self._clock_metadata("camera"),
                sch.EXPOSURE,
            )
        data = sch.encode_compressed_image(
            *sch.split_stamp(stamp), sch.FRAME_CAMERA, "png", png.data
        )
        self._add(
            sch.TOPIC_IMAGE,
            sch.COMPRESSED_IMAGE,
            data,
            frame.t_host_ns,
            stamp,
            self._clock_metadata("camera"),
            sequence=frame.seq,
        )

    def frame_stamp(self, frame: Frame) -> int:
        """The ``header.stamp`` of ``frame`` (and of every result of it), ns on the base."""
        return self._stamp("camera", frame.t_host_ns, frame.t_device_ns)

    def write_imu(self, sample: ImuSample) -> None:
        """Write one sample as ``sensor_msgs/msg/Imu`` (+ ``Temperature`` when it has one).

        Raises
        ------
        RecordingError
            The file could not be written; the recording has ended.
        """
        stamp = self._sample_stamp("imu", sample.t_host_ns, sample.t_device_ns)
        clock = self._clock_metadata("imu")
        header = sch.ros_header(stamp, sch.FRAME_IMU)
        gx, gy, gz = (float(v) for v in sample.gyro)
        ax, ay, az = (float(v) for v in sample.accel)
        msg = {
            "header": header,
            "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
            # REP 145: orientation_covariance[0] = -1 means "no orientation estimate"
            "orientation_covariance": [-1.0] + [0.0] * 8,
            "angular_velocity": {"x": gx, "y": gy, "z": gz},
            "angular_velocity_covariance": [0.0] * 9,  # all zeros = unknown
            "linear_acceleration": {"x": ax, "y": ay, "z": az},
            "linear_acceleration_covariance": [0.0] * 9,
        }
        self._add_ros(sch.TOPIC_IMU, sch.IMU, msg, sample.t_host_ns, stamp, clock)
        if sample.temperature is not None:
            temp = {"header": header, "temperature": float(sample.temperature), "variance": 0.0}
            self._add_ros(
                sch.TOPIC_IMU_TEMPERATURE, sch.TEMPERATURE, temp, sample.t_host_ns, stamp, clock
            )

    def write_gps(self, fix: GpsFix) -> None:
        """Write one fix: its NMEA sentences (``nmea_msgs/msg/Sentence``), a ``NavSatFix`` and
        the JSON channel ``/gps/fix_detail`` holding every ``GpsFix`` field for exact replay.

        Raises
        ------
        RecordingError
            The file could not be written; the recording has ended.
        """
        # the receiver's UTC starts at its first fix: GPS topics are stamped on receipt
        stamp, clock = int(fix.t_host_ns), host_metadata("gps", _GPS_CLOCK_NOTE)
        header = sch.ros_header(stamp, sch.FRAME_GPS)
        for sentence in fix.sentences:
            msg = {"header": header, "sentence": sentence}
            self._add_ros(sch.TOPIC_NMEA, sch.SENTENCE, msg, fix.t_host_ns, stamp, clock)
        has_fix = fix.mode >= 2 and fix.lat is not None and fix.lon is not None
        cov = [0.0] * 9
        cov_type = sch.COVARIANCE_TYPE_UNKNOWN
        if fix.hdop is not None and math.isfinite(fix.hdop):
            sigma = fix.hdop * sch.UERE_M
            cov[0] = cov[4] = sigma**2
            cov[8] = (2.0 * sigma) ** 2
            cov_type = sch.COVARIANCE_TYPE_APPROXIMATED
        navsat = {
            "header": header,
            "status": {
                "status": sch.STATUS_FIX if has_fix else sch.STATUS_NO_FIX,
                "service": sch.SERVICE_GPS,
            },
            "latitude": _nan_if_none(fix.lat),
            "longitude": _nan_if_none(fix.lon),
            "altitude": _nan_if_none(fix.alt),  # NavSatFix: NaN = altitude unknown
            "position_covariance": cov,
            "position_covariance_type": cov_type,
        }
        self._add_ros(sch.TOPIC_FIX, sch.NAVSATFIX, navsat, fix.t_host_ns, stamp, clock)
        detail = fix_to_json(fix)
        self._add_json(
            sch.TOPIC_FIX_DETAIL, detail, fix.t_host_ns, stamp, clock, sch.GPS_FIX_DETAIL
        )

    def write_pose(
        self,
        topic: str,
        t_ns: int,
        position: tuple[float, float, float],
        orientation_wxyz: tuple[float, float, float, float],
        frame_id: str = sch.FRAME_WORLD,
        *,
        frame: Frame | None = None,
    ) -> None:
        """Write one ``geometry_msgs/msg/PoseStamped`` (a pose estimate, e.g. the odometry's).

        Parameters
        ----------
        topic
            Channel name, e.g. ``/pipeline/pose``; not one of the sensor topics.
        t_ns
            The pose's time on the stream's timebase (its frame's ``t_host_ns``), ns: log time,
            and the stamp when ``frame`` is None.
        position
            (x, y, z) in ``frame_id``, m.
        orientation_wxyz
            Unit quaternion (w, x, y, z).
        frame
            The frame the pose is of: the message gets its stamp (:meth:`frame_stamp`).

        Raises
        ------
        ValueError
            Reserved topic.
        RecordingError
            The file could not be written; the recording has ended.
        """
        w, x, y, z = (float(v) for v in orientation_wxyz)
        px, py, pz = (float(v) for v in position)
        stamp = int(t_ns) if frame is None else self.frame_stamp(frame)
        msg = {
            "header": sch.ros_header(stamp, frame_id),
            "pose": {
                "position": {"x": px, "y": py, "z": pz},
                "orientation": {"x": x, "y": y, "z": z, "w": w},
            },
        }
        self.write_ros(topic, sch.POSE_STAMPED, t_ns, msg, frame=frame)

    def write_ros(
        self, topic: str, schema: str, t_ns: int, msg: dict, *, frame: Frame | None = None
    ) -> None:
        """Write one ROS 2 message (CDR) of a type in :data:`ROS_WRITE_SCHEMAS`.

        Parameters
        ----------
        topic
            Channel name (``/tf``, ``/diagnostics``...); not one of the sensor topics.
        schema
            ``geometry_msgs/msg/PoseStamped``, ``tf2_msgs/msg/TFMessage`` or
            ``diagnostic_msgs/msg/DiagnosticArray``.
        t_ns
            Log time on the stream's timebase, ns; the stamp too unless ``frame`` is given.
        msg
            The message as nested dicts; its stamps are the caller's (use
            :meth:`frame_stamp`).
        frame
            The frame the message belongs to: stamp :meth:`frame_stamp`, the camera's clock.

        Raises
        ------
        ValueError
            Reserved topic or unknown schema.
        RecordingError
            The file could not be written; the recording has ended.
        """
        if not topic or topic in RESERVED_TOPICS:
            raise ValueError(f"write_ros: topic {topic!r} is empty or reserved for sensors")
        if schema not in ROS_WRITE_SCHEMAS:
            raise ValueError(f"write_ros: schema {schema!r}; expected one of {ROS_WRITE_SCHEMAS}")
        stamp, clock = self._result_time(t_ns, frame)
        self._add_ros(topic, schema, msg, int(t_ns), stamp, clock)

    def write_json(
        self,
        topic: str,
        t_ns: int,
        obj: dict,
        schema: str = sch.JSON_ANY,
        *,
        frame: Frame | None = None,
    ) -> None:
        """Write ``obj`` as one JSON message on ``topic`` (ground truth, events, Foxglove types).

        Parameters
        ----------
        topic
            Channel name, e.g. ``/truth/pose``; not one of the sensor topics.
        t_ns
            Time of the message on the stream's timebase, ns: its log time, and its stamp
            (``publish_time``) unless ``frame`` is given.
        obj
            JSON-serialisable dict; numpy scalars and arrays are converted; NaN is refused.
        schema
            One of :data:`JSON_WRITE_SCHEMAS`: ``omnihelm/Json`` (any object), or a Foxglove type
            (``foxglove.ImageAnnotations``, ``foxglove.SceneUpdate``, ``foxglove.Log``) that
            Foxglove draws natively; their ``timestamp`` fields are the caller's.
        frame
            The frame the message is a result of: stamp :meth:`frame_stamp`.

        Raises
        ------
        ValueError
            Reserved topic, unknown schema, or ``obj`` is not JSON-serialisable (NaN...).
        RecordingError
            The file could not be written; the recording has ended.
        """
        if not topic or topic in RESERVED_TOPICS:
            raise ValueError(f"write_json: topic {topic!r} is empty or reserved for sensors")
        if schema not in JSON_WRITE_SCHEMAS:
            raise ValueError(
                f"write_json: schema {schema!r}; expected one of {', '.join(JSON_WRITE_SCHEMAS)}"
            )
        stamp, clock = self._result_time(t_ns, frame)
        self._add_json(topic, obj, int(t_ns), stamp, clock, schema)

    # ---------------------------------------------------------------- life cycle
    def flush_if_due(self) -> None:
        """Close the chunk and fsync if ``flush_interval`` has passed; call it when idle too.

        Raises
        ------
        RecordingError
            The file could not be written; the recording has ended.
        """
        self._check()
        if self._dirty and time.monotonic() - self._last_sync >= self.flush_interval:
            self.flush()

    def flush(self) -> None:
        """Close the chunk in progress, write it and fsync the file now."""
        self._check()
        try:
            self._mcap.flush()
            self._sync()
        except OSError as exc:
            raise self._fail("write failed", exc) from exc

    def close(self) -> None:
        """Write the summary and footer and close the file; safe to call twice.

        After a write error the file is closed as it is (cut at the last good chunk).

        Raises
        ------
        RecordingError
            The summary could not be written (the data before it remains readable).
        """
        if self._closed:
            return
        self._closed = True
        if self.error is not None:
            self._close_file()
            return
        try:
            self._mcap.finish()
            self._sync()
        except OSError as exc:
            raise self._fail("cannot write the summary", exc) from exc
        finally:
            self._close_file()

    @property
    def bytes_written(self) -> int:
        """Bytes handed to the kernel so far."""
        return self._file.tell()

    def __enter__(self) -> SessionWriter:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "failed" if self.error else ("closed" if self._closed else "open")
        return f"<SessionWriter {str(self.path)!r} {state} {sum(self.counts.values())} messages>"

    # ---------------------------------------------------------------- internals
    def _calibration_attachments(
        self, calibration: Calibration | None
    ) -> tuple[str | None, bytes | None]:
        """(the ``calibration.toml`` text, the rig mask file's bytes or None): a calibration with
        a rig mask is attached naming :data:`RIG_MASK_ATTACHMENT`, not the file's path (which
        another machine does not have); the mask is checked as loading a calibration checks it.
        """
        if calibration is None:
            return None, None
        mirror = calibration.mirror
        if mirror is None or mirror.rig_mask is None:
            return calibration.dumps(), None
        from hal.calibration.rig_mask import read_rig_mask

        try:
            read_rig_mask(mirror.rig_mask, calibration.size)
            data = Path(mirror.rig_mask).read_bytes()
        except (ValueError, OSError) as exc:
            reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
            raise RecordingError(
                f"recording {self.path}: the calibration's rig mask: {reason}"
            ) from None
        attached = calibration.with_mirror(replace(mirror, rig_mask=RIG_MASK_ATTACHMENT))
        return attached.dumps(), data

    def _stamp(self, device: str, t_host_ns: int, t_device_ns: int | None) -> int:
        """The base stamp of a ``device`` sample; the device's mapping is fixed at its first."""
        if device not in self._clocks:
            self._clocks[device] = (
                None
                if t_device_ns is None
                else ClockMap.at_first_sample(device, t_host_ns, t_device_ns)
            )
        clock = self._clocks[device]
        if clock is not None and t_device_ns is not None:
            return clock.to_base(t_device_ns)
        return int(t_host_ns)

    def _sample_stamp(self, device: str, t_host_ns: int, t_device_ns: int | None) -> int:
        """:meth:`_stamp` of a sensor sample; a sample whose device time its channel's clock
        cannot give back (none on a mapped device, one on a host-clocked device) is written on
        ``/omnihelm/clock_exceptions`` first, so replay stays exact."""
        stamp = self._stamp(device, t_host_ns, t_device_ns)
        if (self._clocks[device] is None) != (t_device_ns is None):
            if device not in self._clock_warned:
                self._clock_warned.add(device)
                log.warning(
                    "recording %s: %s: a sample %s device time, unlike the device's first "
                    "(kept on %s)",
                    self.path,
                    device,
                    "with a" if t_device_ns is not None else "without",
                    sch.TOPIC_CLOCK_EXCEPTIONS,
                )
            record = {"device": device, "t_host_ns": int(t_host_ns), "t_device_ns": t_device_ns}
            self._add_json(
                sch.TOPIC_CLOCK_EXCEPTIONS,
                record,
                int(t_host_ns),
                int(t_host_ns),
                host_metadata("host"),
                sch.CLOCK_EXCEPTION,
            )
        return stamp

    def _clock_metadata(self, device: str) -> dict[str, str]:
        clock = self._clocks.get(device)
        return host_metadata(device) if clock is None else clock.metadata()

    def _result_time(self, t_ns: int, frame: Frame | None) -> tuple[int, dict[str, str]]:
        """(stamp, channel metadata) of a message written at ``t_ns`` for ``frame``."""
        if frame is None:
            return int(t_ns), host_metadata("host")
        if int(t_ns) != int(frame.t_host_ns):
            raise ValueError(
                f"a result of frame {frame.seq} at {t_ns} ns: expected its frame's time "
                f"{frame.t_host_ns} ns"
            )
        return self.frame_stamp(frame), self._clock_metadata("camera")

    def _add_ros(
        self,
        topic: str,
        schema: str,
        msg: dict,
        log_time: int,
        stamp: int,
        clock: dict[str, str],
    ) -> None:
        encoder = self._encoders.get(schema)
        if encoder is None:
            encoder = serialize_dynamic(schema, sch.MSGDEFS[schema])[schema]
            self._encoders[schema] = encoder
        self._add(topic, schema, encoder(msg), log_time, stamp, clock)

    def _add_json(
        self,
        topic: str,
        obj: Any,
        log_time: int,
        stamp: int,
        clock: dict[str, str],
        schema: str,
    ) -> None:
        try:
            text = json.dumps(obj, allow_nan=False, default=_json_default, separators=(",", ":"))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{self.path}: message on {topic!r} is not valid JSON: {exc}") from exc
        self._add(topic, schema, text.encode(), log_time, stamp, clock)

    def _add(
        self,
        topic: str,
        schema: str,
        data: bytes,
        log_time: int,
        publish_time: int,
        clock: dict[str, str],
        *,
        sequence: int | None = None,
    ) -> None:
        """Every message passes here: ``log_time`` and ``publish_time`` (= header.stamp) on the
        stream's timebase, ns; ``clock`` the channel metadata of its stamp's clock."""
        self._check()
        if log_time < 0 or publish_time < 0:
            raise ValueError(
                f"{topic}: negative timestamp (log {log_time} ns, stamp {publish_time} ns)"
            )
        if sequence is None:
            sequence = self._sequence[topic]
            self._sequence[topic] += 1
        try:
            channel = self._channel(topic, schema, clock)
            self._mcap.add_message(
                channel_id=channel,
                log_time=int(log_time),
                publish_time=int(publish_time),
                sequence=int(sequence) & 0xFFFFFFFF,
                data=data,
            )
            self._dirty = True
            self.counts[topic] += 1
            if time.monotonic() - self._last_sync >= self.flush_interval:
                self._mcap.flush()
                self._sync()
        except OSError as exc:
            raise self._fail("write failed", exc) from exc

    def _channel(self, topic: str, schema: str, clock: dict[str, str]) -> int:
        """The one channel of ``topic`` (registered at its first message, with ``clock`` as its
        metadata)."""
        known = self._channels.get(topic)
        if known is not None:
            channel, known_schema = known
            if known_schema != schema:
                raise ValueError(f"{topic}: has schema {known_schema}, not {schema}")
            return channel
        is_json = schema in sch.JSON_SCHEMAS
        schema_id = self._schemas.get(schema)
        if schema_id is None:
            if is_json:
                schema_id = self._mcap.register_schema(
                    schema, SchemaEncoding.JSONSchema, sch.json_schema_bytes(schema)
                )
            else:
                data = sch.MSGDEFS[schema].encode()
                schema_id = self._mcap.register_schema(schema, SchemaEncoding.ROS2, data)
            self._schemas[schema] = schema_id
        encoding = MessageEncoding.JSON if is_json else MessageEncoding.CDR
        channel = self._mcap.register_channel(topic, encoding, schema_id, dict(clock))
        self._channels[topic] = (channel, schema)
        return channel

    def _sync(self) -> None:
        self._file.sync()
        self._good_offset = self._file.tell()
        self._synced_counts = self.counts.copy()
        self._last_sync = time.monotonic()
        self._dirty = False

    def _check(self) -> None:
        if self.error is not None:
            raise self.error
        if self._closed:
            raise RecordingError(f"recording {self.path}: already closed")

    def _error(self, what: str, exc: OSError) -> RecordingError:
        reason = exc.strerror or str(exc)
        return RecordingError(f"recording {self.path}: {what}: {reason}", errno=exc.errno)

    def _fail(self, what: str, exc: OSError) -> RecordingError:
        """End the recording after an OS error; cut the file at the last fsync-ed chunk."""
        self.error = self._error(what, exc)
        # messages of the chunk that did not reach the disk are cut off with it: not written
        self.counts = self._synced_counts.copy()
        log.error("%s; the file keeps %d bytes up to the last flush", self.error, self._good_offset)
        try:
            self._file.truncate_to(self._good_offset)
        except OSError as trunc_exc:  # a removed card refuses this too; the reader copes
            log.warning("recording %s: cannot cut the partial chunk: %s", self.path, trunc_exc)
        return self.error

    def _close_file(self) -> None:
        try:
            self._file.close()
        except OSError as exc:
            log.warning("recording %s: close failed: %s", self.path, exc)


def fix_to_json(fix: GpsFix) -> dict:
    """Every field of ``fix`` as JSON values (``utc`` in ISO 8601; non-finite floats as null)."""

    def num(value: float | None) -> float | None:
        return None if value is None or not math.isfinite(value) else float(value)

    return {
        "t_host_ns": int(fix.t_host_ns),
        "t_device_ns": None if fix.t_device_ns is None else int(fix.t_device_ns),
        "utc": None if fix.utc is None else fix.utc.isoformat(),
        "lat": num(fix.lat),
        "lon": num(fix.lon),
        "alt": num(fix.alt),
        "mode": int(fix.mode),
        "sats": None if fix.sats is None else int(fix.sats),
        "hdop": num(fix.hdop),
        "speed": num(fix.speed),
        "course": num(fix.course),
        "sentences": list(fix.sentences),
    }


def _nan_if_none(value: float | None) -> float:
    return math.nan if value is None else float(value)


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, _dt.datetime):
        return obj.isoformat()
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")

"""``omnihelm record``: record camera, IMU and GPS into one session file (MCAP).

The devices are read through :class:`hal.stream.SensorStream` (one reader thread per device, a
bounded buffer each); this thread writes its samples, oldest first, into the
:class:`hal.recording.SessionWriter` (which is not thread-safe, so only this thread calls it).
What a full buffer does depends on the device (:attr:`hal.device.Device.realtime`):

- a realtime device (a live sensor: it does not wait) drops its oldest sample, counted;
- an unpaced device (a file or the simulator at ``rate=0``) waits for room, and the merge waits
  for a sample (or the end) of every unpaced device still running before it writes the oldest
  one, a k-way merge: the file is in host-time order and nothing is dropped. In a mixed set, a
  live device whose buffer is full is written without that wait, so the live sensor loses
  nothing to the replay's pace.

Files without a host clock (a folder of frames, an IMU CSV, an NMEA log) are anchored to the
recording's start by the stream, so they overlap in time (see :mod:`hal.stream`).

Faults:

- a device fault (``HalError`` from ``read``) is logged, that device stops, the others go on;
- a write failure (disk full, card removed) ends the recording with a ``RecordingError``: the
  file is kept readable up to its last flushed chunk, the devices keep being read (as in the
  daemon, the sensors do not stop) until the duration or a signal, and the exit status is 1.

Stops at ``--duration``, at SIGINT/SIGTERM, or when every device has ended (file sources).

``[record]`` of the configuration (``--config`` or the system file, as ``omnihelm run`` reads it):
``images = false`` writes no camera frame (IMU and GPS only; the camera is still read, its
calibration kept), and ``keep_days`` / ``max_gb`` are applied to ``--out``'s folder when the
recording starts and every ``prune_interval_min`` while it runs (:mod:`device.retention`).
"""

from __future__ import annotations

import argparse
import collections
import logging
import platform
import signal
import sys
import threading
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from device.commands._common import print_json
from device.retention import Retention
from hal.device import Device
from hal.errors import RecordingError
from hal.recording import SessionWriter
from hal.stream import SensorStream, StreamConfig, kind_of

log = logging.getLogger(__name__)

KINDS = ("camera", "imu", "gps")
#: the SessionWriter method that writes each kind of sample
_WRITE = {"camera": "write_frame", "imu": "write_imu", "gps": "write_gps"}


@dataclass(frozen=True)
class RecordConfig:
    """Tunables of the record loop.

    Attributes
    ----------
    buffer
        Samples each device may have waiting for the writer before the oldest is dropped, or
        an unpaced device waits (default: :class:`hal.stream.StreamConfig`'s ``queue_size``,
        about 1 s of 30 fps frames, 2 s of 200 Hz IMU, 16 s of 1 Hz GPS).
    read_timeout
        Seconds a device thread waits in ``read`` before it checks for a stop (default: the
        stream's).
    join_timeout
        Seconds to wait for a device thread to end at stop (default: the stream's).
    """

    buffer: Mapping[str, int] = field(default_factory=lambda: dict(StreamConfig().queue_size))
    read_timeout: float = StreamConfig.read_timeout
    join_timeout: float = StreamConfig.join_timeout


@dataclass
class RecordSummary:
    """What a recording did; ``as_json()`` is the ``--json`` output."""

    out: str
    duration_s: float = 0.0
    read: dict[str, int] = field(default_factory=dict)  # samples read per device
    dropped: dict[str, int] = field(default_factory=dict)  # buffer overflows per device
    unrecorded: dict[str, int] = field(default_factory=dict)  # read after a write failure
    messages: dict[str, int] = field(default_factory=dict)  # written per topic
    bytes: int = 0
    faults: dict[str, str] = field(default_factory=dict)  # device -> error message
    error: str | None = None  # the write failure that ended the recording

    def as_json(self) -> dict[str, Any]:
        return asdict(self)


def record_session(
    devices: Mapping[str, Device],
    writer: SessionWriter,
    *,
    duration: float | None = None,
    stop: threading.Event | None = None,
    config: RecordConfig | None = None,
    images: bool = True,
    retention: Retention | None = None,
) -> RecordSummary:
    """Record opened ``devices`` into ``writer`` until ``duration``, ``stop`` or their end.

    Parameters
    ----------
    devices
        ``"camera"`` / ``"imu"`` / ``"gps"`` -> an opened device of that kind.
    writer
        The session writer; called from this thread only. Not closed here.
    duration
        Seconds to record; None until ``stop`` is set or every device has ended.
    stop
        Set it (from a signal handler or another thread) to end the recording.
    config
        Buffer sizes and timeouts.
    images
        Write the camera's frames (``[record] images``); False: they are read and not written.
    retention
        The ``[record]`` limits over the recordings' folder, applied again from this loop at
        most every ``prune_interval_min``.

    Returns
    -------
    RecordSummary
        ``error`` is set when a write failure ended the recording early.
    """
    config = config or RecordConfig()
    stop = stop or threading.Event()
    unknown = sorted(set(devices) - set(KINDS))
    if unknown:
        raise ValueError(f"record: unknown device kind(s) {unknown}; expected {KINDS}")
    stream_config = StreamConfig(
        queue_size={kind: config.buffer[kind] for kind in devices},
        read_timeout=config.read_timeout,
        join_timeout=config.join_timeout,
    )
    # reader threads even for unpaced sources: decoding overlaps the writer's compression
    stream = SensorStream(**devices, live=True, config=stream_config)
    unrecorded: collections.Counter[str] = collections.Counter()
    start = time.monotonic()
    end = None if duration is None else start + duration
    error: RecordingError | None = None
    with stream:
        while True:
            if stop.is_set() or (end is not None and time.monotonic() >= end):
                stop.set()
                stream.stop()  # what was read is still handed out, then EOFError
            try:
                sample = stream.read(0.1)
            except EOFError:
                break
            if retention is not None:
                retention.due()
            if sample is None:
                if error is None:
                    error = _flush_if_due(writer)
                continue
            kind = kind_of(sample)
            if kind == "camera" and not images:
                continue
            if error is not None:
                unrecorded[kind] += 1
                continue
            try:
                getattr(writer, _WRITE[kind])(sample)
            except RecordingError as exc:
                error = exc
                unrecorded[kind] += 1
                log.error("%s; the devices keep running, nothing more is recorded", exc)
    return RecordSummary(
        out=str(writer.path),
        duration_s=round(time.monotonic() - start, 3),
        read=dict(stream.counts),
        dropped=stream.drops,
        unrecorded=dict(unrecorded),
        messages=dict(writer.counts),
        bytes=writer.bytes_written,
        faults=dict(stream.faults),
        error=None if error is None else str(error),
    )


def _flush_if_due(writer: SessionWriter) -> RecordingError | None:
    try:
        writer.flush_if_due()
    except RecordingError as exc:
        log.error("%s; the devices keep running, nothing more is recorded", exc)
        return exc
    return None


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``omnihelm record``."""
    parser = subparsers.add_parser(
        "record",
        description="Record camera, IMU and GPS into one MCAP session file (ROS 2 messages). "
        "Stops at --duration, SIGINT/SIGTERM, or when every device has ended. Exit status 1 "
        "after a device fault or a write failure (the file stays readable).",
    )
    parser.add_argument("--camera", metavar="URI", help="camera URI (v4l2:, depthai:, file:, sim:)")
    parser.add_argument("--imu", metavar="URI", help="IMU URI (i2c:, depthai-imu:, file:, sim:)")
    parser.add_argument("--gps", metavar="URI", help="GPS URI (/dev/ttyUSB0, serial:, file:, sim:)")
    parser.add_argument("--out", required=True, type=Path, metavar="S.mcap", help="session file")
    parser.add_argument("--duration", type=float, metavar="SEC", help="stop after SEC seconds")
    parser.add_argument("--force", action="store_true", help="replace --out if it exists")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.add_argument(
        "--config",
        type=Path,
        metavar="FILE",
        help="TOML configuration: its [record] images, keep_days, max_gb apply to --out's folder",
    )
    parser.set_defaults(func=run)


def _open_devices(args: argparse.Namespace) -> dict[str, Device]:
    from hal.camera import open_camera
    from hal.gps import open_gps
    from hal.imu import open_imu

    openers = {"camera": open_camera, "imu": open_imu, "gps": open_gps}
    devices: dict[str, Device] = {}
    try:
        for kind in KINDS:
            uri = getattr(args, kind)
            if uri:
                device = openers[kind](uri)
                device.open()
                devices[kind] = device
    except BaseException:
        for device in devices.values():
            device.close()
        raise
    return devices


def run(args: argparse.Namespace) -> int:
    """Run ``omnihelm record``; exit status 0, or 1 after a device fault or write failure."""
    if not (args.camera or args.imu or args.gps):
        raise ValueError("give at least one of --camera, --imu, --gps")
    if args.duration is not None and not args.duration > 0:
        raise ValueError(f"--duration {args.duration}: expected seconds > 0")
    if args.out.exists() and not args.force:
        raise ValueError(f"{args.out} exists; use --force to replace it")
    from device.config import load_config

    kept = load_config({}, config_file=args.config).record
    devices = _open_devices(args)
    stop = threading.Event()
    previous = {}
    try:
        camera = devices.get("camera")
        description = {
            kind: {"uri": getattr(args, kind), "backend": type(dev).__name__}
            for kind, dev in devices.items()
        }
        board_imu = getattr(camera, "imu_extrinsics", None)
        if board_imu is not None:  # a DepthAI board's own camera-IMU extrinsics, kept with the file
            description["camera"]["imu_extrinsics"] = board_imu.to_dict()
        description["host"] = platform.node()
        description["record"] = {"images": kept.images}
        writer = SessionWriter(
            args.out,
            calibration=getattr(camera, "calibration", None),
            device=description,
        )
        retention = Retention.of(args.out, kept)
        retention.apply()  # at the start; then at most every prune_interval_min
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, lambda *_: stop.set())
        try:
            summary = record_session(
                devices,
                writer,
                duration=args.duration,
                stop=stop,
                images=kept.images,
                retention=retention,
            )
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
            try:
                writer.close()
            except RecordingError as exc:
                summary_error = str(exc)
            else:
                summary_error = None
        if summary_error and not summary.error:
            summary.error = summary_error
        summary.bytes = writer.bytes_written  # with the final chunk and summary
        summary.messages = dict(writer.counts)
    finally:
        for device in devices.values():
            device.close()
    _print_summary(summary, args.json)
    if summary.error:
        print(f"omnihelm record: error: {summary.error}", file=sys.stderr)
    return 1 if summary.error or summary.faults else 0


def _print_summary(summary: RecordSummary, as_json: bool) -> None:
    if as_json:
        print_json(summary.as_json())
        return
    print(f"{summary.out}: {summary.duration_s:.1f} s, {summary.bytes} bytes")
    for topic, count in sorted(summary.messages.items()):
        print(f"  {topic:28s} {count:8d} messages")
    for kind, count in sorted(summary.read.items()):
        extra = ""
        if summary.dropped.get(kind):
            extra += f", {summary.dropped[kind]} dropped (writer behind)"
        if summary.unrecorded.get(kind):
            extra += f", {summary.unrecorded[kind]} not recorded (write failure)"
        print(f"  {kind:28s} {count:8d} read{extra}")
    for kind, fault in sorted(summary.faults.items()):
        print(f"  {kind}: fault: {fault}")

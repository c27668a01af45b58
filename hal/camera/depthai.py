"""Luxonis OAK cameras through the DepthAI v3 SDK.

URI format::

    depthai:[//DEVICE_ID]?width=1280&height=800&fps=30&socket=CAM_A&type=gray8&imu=1&imu_rate=200

- ``DEVICE_ID``: the board's id (``DeviceInfo.getDeviceId()``, the MXID on RVC2; see
  ``omnihelm probe``); without it the first available board is used.
- ``width``, ``height`` (px, default 1280x800), ``fps`` (Hz, default 30): the camera output asked
  of the board (``Camera.requestOutput``); the board scales/crops the sensor image to it.
- ``socket``: the board socket of the helmet camera (``CAM_A`` default, ``CAM_B``, ...).
- ``type``: ``gray8`` (default: the board sends grayscale, a third of NV12's bytes) or ``nv12``
  (converted on the host), for sensors whose output cannot be grayscale.
- ``imu`` (0/1, default 1) and ``imu_rate`` (Hz, default 200): when the board carries an IMU, its
  stream is started in the same pipeline, so ``depthai-imu:`` can share the board (below).

One board, two backends: a booted board belongs to one pipeline, so the camera and the IMU of one
board (``depthai:`` and ``depthai-imu:``) share one :class:`DepthAISession` per process. Open the
camera first (its pipeline then carries the IMU stream); ``depthai-imu:`` alone opens an IMU-only
pipeline, and a camera opened after it gets a clear :class:`DeviceInitError`.

Errors: the SDK missing or older than v3 is :class:`DriverNotAvailableError` (raised by ``open``;
``import hal`` never imports depthai); no board, or a refused output, is :class:`DeviceInitError`
(``dai.Device(info)`` for a board that went away meanwhile searches about 10 s, the SDK's
DEFAULT_SEARCH_TIME, then raises ``RuntimeError``). While reading, a lost board shows as the SDK
has it: its XLink thread fails, the pipeline stops (``isRunning()`` False) and the queues close,
so ``get``/``tryGet``/``has`` raise ``MessageQueue.QueueException``, even with messages still
buffered (an ``XLinkReadError`` never reaches the reader); that, a stopped pipeline or any
``RuntimeError`` of the SDK is :class:`DeviceIOError`. Automatic reconnection inside the SDK is
switched off (``setMaxReconnectionAttempts(0)``): reconnecting is the supervisor's job, and a
board lost in the middle of a frame must surface as an error, not as a silent pause.

Timestamps: ``t_device_ns`` is the *middle* of the exposure on the board's monotonic clock
(``ImgFrame.getTimestampDevice(CameraExposureOffset.MIDDLE)``, microsecond resolution): the plain
``getTimestampDevice()`` is the end of the exposure, an exposure (up to 33 ms indoors) later
than the middle that motion estimation wants. ``t_host_ns`` is ``time.monotonic_ns()`` when the
host took the frame. ``seq`` is the board's sequence number relative to the first frame, so a gap
shows a frame the non-blocking queue (``maxSize=4``) dropped; drops are counted in ``dropped``.
``delivered_fps`` is the rate frames really arrive at, from the board's timestamps over the
first second.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import importlib
import logging
import os
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from types import ModuleType
from typing import Any

from hal.camera._image import to_gray
from hal.camera.base import Camera
from hal.device import deadline, remaining
from hal.errors import DeviceInitError, DeviceIOError, DriverNotAvailableError
from hal.rate import DeliveredRate, RateMeter
from hal.types import Frame
from hal.uri import DeviceUri, parse_bool

log = logging.getLogger(__name__)

#: longest single blocking wait on a DepthAI queue; between waits the pipeline's health is checked
POLL_SLICE_S = 0.5

#: host queue depth of each stream: small and non-blocking, so a slow reader drops old messages
QUEUE_SIZE = 4

_MIN_MAJOR_VERSION = 3


# ---------------------------------------------------------------------------------- SDK helpers
@contextlib.contextmanager
def stdout_to_stderr() -> Iterator[None]:
    """Send what native code writes to file descriptor 1 to descriptor 2 meanwhile.

    The DepthAI SDK logs on stdout (e.g. "USB protocol not available" when it is imported);
    commands that print JSON on stdout (``omnihelm probe --json``, ``omnihelm imu --json``) must
    keep it clean. Python-level ``sys.stdout`` is flushed first so nothing is reordered.
    """
    with contextlib.suppress(Exception):
        sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:  # no descriptor 1 at all: nothing to protect
        yield
        return
    try:
        os.dup2(2, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def import_depthai(module: ModuleType | None = None) -> ModuleType:
    """The depthai v3 module, imported now.

    Parameters
    ----------
    module
        A module to use instead (tests pass a fake one).

    Raises
    ------
    DriverNotAvailableError
        depthai is missing, broken, or older than v3.
    """
    if module is not None:
        return module
    try:
        with stdout_to_stderr():
            dai = importlib.import_module("depthai")
    except ImportError as exc:
        raise DriverNotAvailableError(
            f"depthai backend: the DepthAI SDK is not importable ({exc}); "
            "install it with `pip install 'depthai>=3'`"
        ) from exc
    version = str(getattr(dai, "__version__", "0"))
    try:
        major = int(version.split(".")[0])
    except ValueError:
        major = 0
    if major < _MIN_MAJOR_VERSION or not hasattr(getattr(dai, "node", None), "Camera"):
        raise DriverNotAvailableError(
            f"depthai backend: depthai {version} is installed; this backend needs the v3 API "
            "(`pip install 'depthai>=3'`)"
        )
    return dai


def sdk_errors(dai: ModuleType) -> tuple[type[BaseException], ...]:
    """Exceptions the SDK raises when a board or its link fails.

    ``dai.XLinkError`` (and its read/write subclasses) derive from ``RuntimeError``; a queue
    closed under a reader raises ``dai.MessageQueue.QueueException``, which does not.
    """
    errors: list[type[BaseException]] = [RuntimeError]
    queue_exc = getattr(getattr(dai, "MessageQueue", None), "QueueException", None)
    if isinstance(queue_exc, type):
        errors.append(queue_exc)
    return tuple(errors)


def timedelta_ns(value: _dt.timedelta) -> int:
    """A ``datetime.timedelta`` (how DepthAI gives timestamps) as int nanoseconds."""
    return (value // _dt.timedelta(microseconds=1)) * 1000


def board_socket(dai: ModuleType, name: str, uri: str) -> Any:
    """``dai.CameraBoardSocket.<name>``, or a ValueError listing the sockets."""
    sockets = dai.CameraBoardSocket
    try:
        return getattr(sockets, name)
    except AttributeError:
        known = [n for n in dir(sockets) if n.startswith("CAM_")]
        raise ValueError(
            f"device URI {uri!r}: unknown socket {name!r}; expected one of {', '.join(known)}"
        ) from None


# ---------------------------------------------------------------------------------- the session
@dataclass(frozen=True)
class StreamSpec:
    """One output of a session's pipeline.

    Attributes
    ----------
    key
        ``"camera"`` or ``"imu"``.
    settings
        What was asked (size, rate...); a second user of the stream must ask the same.
    build
        ``build(dai, pipeline) -> Node.Output``: creates the node(s) of the stream.
    """

    key: str
    settings: tuple
    build: Callable[[ModuleType, Any], Any]


class DepthAISession:
    """One booted board and its running pipeline, shared by the backends of this process.

    Use :meth:`acquire` and :meth:`release`; never build one directly.
    """

    _registry: dict[str, DepthAISession] = {}
    _lock = threading.Lock()

    def __init__(self, dai: ModuleType, device: Any, device_id: str) -> None:
        self.dai = dai
        self.device = device
        self.device_id = device_id
        self.pipeline: Any = None
        self.streams: dict[str, StreamSpec] = {}
        self.queues: dict[str, Any] = {}
        self.users = 0

    @classmethod
    def acquire(
        cls,
        dai: ModuleType,
        device_id: str,
        want: str,
        streams: Callable[[Any], list[StreamSpec]],
        uri: str,
    ) -> tuple[DepthAISession, Any]:
        """Join the session of ``device_id`` (or start one) and return it with the ``want`` queue.

        Parameters
        ----------
        dai
            The depthai module.
        device_id
            The board's id, or "" for the first available board (or the only open session).
        want
            The stream the caller reads (``"camera"`` or ``"imu"``).
        streams
            ``streams(device) -> [StreamSpec]``: what to run when this call starts the session.
        uri
            For messages.

        Raises
        ------
        DeviceInitError
            No such board, it cannot boot, the pipeline is refused, or the running session
            lacks ``want`` or runs it with other settings.
        """
        errors = sdk_errors(dai)
        with cls._lock:
            session = cls._registry.get(device_id)
            if session is None and not device_id and len(cls._registry) == 1:
                session = next(iter(cls._registry.values()))
            if session is None:
                session = cls._start(dai, device_id, streams, uri, errors)
                cls._registry[session.device_id] = session
                if device_id and device_id != session.device_id:
                    cls._registry[device_id] = session
            else:
                mine = {s.key: s for s in streams(session.device)}
                have = session.streams.get(want)
                if have is None:
                    raise DeviceInitError(
                        f"{uri}: board {session.device_id} already runs a pipeline without the "
                        f"{want} stream in this process (open depthai: before depthai-imu:)"
                    )
                if want in mine and mine[want].settings != have.settings:
                    raise DeviceInitError(
                        f"{uri}: board {session.device_id} already runs its {want} stream with "
                        f"{have.settings}, not {mine[want].settings}; ask the same settings"
                    )
            session.users += 1
            return session, session.queues[want]

    @classmethod
    def _start(cls, dai, device_id, streams, uri, errors) -> DepthAISession:
        try:
            infos = list(dai.Device.getAllAvailableDevices())
        except errors as exc:
            raise DeviceInitError(f"{uri}: cannot list DepthAI devices: {exc}") from exc
        ids = [info.getDeviceId() for info in infos]
        if device_id:
            if device_id not in ids:
                raise DeviceInitError(
                    f"{uri}: no available DepthAI device {device_id}; available: "
                    f"{', '.join(ids) or 'none'} (in use by another program?)"
                )
            info = infos[ids.index(device_id)]
        elif infos:
            info = infos[0]
        else:
            raise DeviceInitError(
                f"{uri}: no DepthAI device found (plugged in? udev rule for USB vendor 03e7?)"
            )
        try:
            device = dai.Device(info)
        except errors as exc:
            raise DeviceInitError(
                f"{uri}: cannot boot DepthAI device {info.getDeviceId()}: {exc}"
            ) from exc
        session = cls(dai, device, info.getDeviceId())
        try:
            device.setMaxReconnectionAttempts(0)
            session.pipeline = dai.Pipeline(device)
            for spec in streams(device):
                output = spec.build(dai, session.pipeline)
                session.streams[spec.key] = spec
                session.queues[spec.key] = output.createOutputQueue(
                    maxSize=QUEUE_SIZE, blocking=False
                )
            session.pipeline.start()
        except errors as exc:
            session._shutdown()
            raise DeviceInitError(
                f"{uri}: DepthAI device {session.device_id} refused the pipeline: {exc}"
            ) from exc
        except BaseException:
            session._shutdown()
            raise
        log.info("depthai %s: pipeline running with %s", session.device_id, sorted(session.streams))
        return session

    def release(self) -> None:
        """Leave the session; the last user stops the pipeline and closes the board."""
        with self._lock:
            self.users -= 1
            if self.users > 0:
                return
            for key in [k for k, s in self._registry.items() if s is self]:
                del self._registry[key]
        self._shutdown()

    def _shutdown(self) -> None:
        errors = sdk_errors(self.dai)
        steps = [("close the device", self.device.close)]
        if self.pipeline is not None:
            steps.insert(0, ("stop the pipeline", self.pipeline.stop))
        for step, call in steps:
            try:
                call()
            except errors as exc:  # the board may already be gone; closing must still finish
                log.warning("depthai %s: cannot %s: %s", self.device_id, step, exc)

    def get(self, queue: Any, timeout: float | None, uri: str) -> Any:
        """The next message of ``queue``, None when ``timeout`` runs out.

        Waits in slices of at most :data:`POLL_SLICE_S`, checking between them that the pipeline
        still runs, so a board that stops without an exception is still an error.

        Raises
        ------
        DeviceIOError
            An XLink error, a closed queue, or a stopped pipeline.
        """
        errors = sdk_errors(self.dai)
        until = deadline(timeout)
        try:
            while True:
                left = remaining(until)
                step = POLL_SLICE_S if left is None else min(left, POLL_SLICE_S)
                msg = queue.tryGet() if step <= 0 else queue.get(_dt.timedelta(seconds=step))
                if msg is not None:
                    return msg
                if not self.pipeline.isRunning():
                    raise DeviceIOError(
                        f"{uri}: the DepthAI pipeline of {self.device_id} stopped (device lost?)"
                    )
                if left is not None and remaining(until) <= 0:
                    return None
        except errors as exc:
            running = _safe_running(self.pipeline)
            why = "" if running else " (pipeline stopped: device lost?)"
            raise DeviceIOError(f"{uri}: DepthAI device {self.device_id}: {exc}{why}") from exc


def _safe_running(pipeline: Any) -> bool:
    try:
        return bool(pipeline.isRunning())
    except Exception:  # a pipeline that cannot even say is not running
        return False


# ---------------------------------------------------------------------------------- the camera
def camera_stream(
    dai: ModuleType, socket: Any, size: tuple[int, int], fps: float, frame_type: str
) -> StreamSpec:
    """The stream of one camera output at ``size`` (width, height) px and ``fps`` Hz."""

    def build(dai: ModuleType, pipeline: Any) -> Any:
        cam = pipeline.create(dai.node.Camera).build(socket)
        img_type = getattr(dai.ImgFrame.Type, frame_type.upper())
        return cam.requestOutput(size, img_type, fps=fps)

    return StreamSpec("camera", (str(socket), size, fps, frame_type), build)


class DepthAICamera(DeliveredRate, Camera):
    """One camera of an OAK board, grayscale, with the board's timestamps.

    Parameters
    ----------
    uri
        The parsed ``depthai:`` URI.
    dai_module
        The depthai module to use (tests pass a fake); default: import ``depthai`` at ``open``.

    Attributes
    ----------
    dropped
        Frames the board sent that the host queue dropped before ``read`` took them (from
        sequence-number gaps).
    delivered_fps
        Frames per second really delivered (board timestamps, first second), None before two.

    Raises
    ------
    ValueError
        Unknown or invalid URI option.
    """

    OPTIONS = {
        "width": int,
        "height": int,
        "fps": float,
        "socket": str,
        "type": str,
        "imu": parse_bool,
        "imu_rate": int,
    }
    FRAME_TYPES = ("gray8", "nv12")

    def __init__(self, uri: DeviceUri, *, dai_module: ModuleType | None = None) -> None:
        super().__init__()
        self.uri = uri.text
        opts = uri.take_options(self.OPTIONS)
        if uri.path.strip("/"):
            raise ValueError(f"device URI {uri.text!r}: expected depthai:[//DEVICE_ID], no path")
        for key in ("width", "height", "fps", "imu_rate"):
            if key in opts and opts[key] <= 0:
                raise ValueError(f"device URI {uri.text!r}: {key} must be positive")
        self.device_id = uri.authority
        self.size = (opts.get("width", 1280), opts.get("height", 800))
        self.fps = opts.get("fps", 30.0)
        self.socket_name = opts.get("socket", "CAM_A").upper()
        self.frame_type = opts.get("type", "gray8").lower()
        if self.frame_type not in self.FRAME_TYPES:
            raise ValueError(f"device URI {uri.text!r}: type must be one of {self.FRAME_TYPES}")
        self.with_imu = opts.get("imu", True)
        self.imu_rate = opts.get("imu_rate", 200)
        self._dai_module = dai_module
        self._session: DepthAISession | None = None
        self._queue: Any = None
        self._first_seq: int | None = None
        self._last_seq: int | None = None
        self.dropped = 0
        self._meter = RateMeter(1.0)

    def _streams(self, dai: ModuleType) -> Callable[[Any], list[StreamSpec]]:
        socket = board_socket(dai, self.socket_name, self.uri)

        def streams(device: Any) -> list[StreamSpec]:
            out = [camera_stream(dai, socket, self.size, self.fps, self.frame_type)]
            if self.with_imu:
                from hal.imu.depthai import board_has_imu, imu_stream

                if board_has_imu(device):
                    out.append(imu_stream(dai, self.imu_rate))
            return out

        return streams

    def _open(self) -> None:
        dai = import_depthai(self._dai_module)
        streams = self._streams(dai)
        self._session, self._queue = DepthAISession.acquire(
            dai, self.device_id, "camera", streams, self.uri
        )
        self._first_seq = self._last_seq = None
        self.dropped = 0
        self._meter.reset()

    def _close(self) -> None:
        session, self._session, self._queue = self._session, None, None
        if session is not None:
            session.release()

    def _read(self, timeout: float | None) -> Frame | None:
        session = self._session
        msg = session.get(self._queue, timeout, self.uri)
        if msg is None:
            return None
        t_host_ns = time.monotonic_ns()
        try:
            dai = session.dai
            if msg.getType() in (dai.ImgFrame.Type.GRAY8, dai.ImgFrame.Type.RAW8):
                image = msg.getFrame()
            else:
                image = msg.getCvFrame()
            gray = to_gray(image, self.uri)
            t_device_ns = timedelta_ns(msg.getTimestampDevice(dai.CameraExposureOffset.MIDDLE))
            board_seq = int(msg.getSequenceNum())
        except sdk_errors(session.dai) as exc:
            raise DeviceIOError(f"{self.uri}: bad frame from {session.device_id}: {exc}") from exc
        except ValueError as exc:
            raise DeviceIOError(str(exc)) from exc
        if self._first_seq is None:
            self._first_seq = board_seq
        elif board_seq > self._last_seq + 1:
            self.dropped += board_seq - self._last_seq - 1
        self._last_seq = board_seq
        self._meter.add(t_device_ns, board_seq)  # the board's rate, host-queue drops included
        return Frame(gray, board_seq - self._first_seq, t_host_ns, t_device_ns)

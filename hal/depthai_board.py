"""One Luxonis OAK board per process, shared by its camera (``depthai:``) and IMU
(``depthai-imu:``) backends through the DepthAI v3 SDK.

A booted board belongs to one pipeline, so the two backends of one board share one
:class:`DepthAISession` per process: the first to open starts the pipeline with the streams it
asks for (:class:`StreamSpec`: the camera's output, and the IMU's when the board has one:
:func:`imu_stream`), the other joins it. Also here: importing the SDK (:func:`import_depthai`,
with its stdout kept off ours), the SDK's link errors (:func:`sdk_errors`), its timestamps
(:func:`timedelta_ns`) and board sockets (:func:`board_socket`).

Errors: the SDK missing or older than v3 is :class:`DriverNotAvailableError` (``import hal`` never
imports depthai); no board, or a refused pipeline, is :class:`DeviceInitError`; a lost link, a
closed queue or a stopped pipeline while reading is :class:`DeviceIOError` (the backends' module
docstrings say how the SDK shows each).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import importlib
import logging
import os
import sys
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from types import ModuleType
from typing import Any

from hal.device import deadline, remaining
from hal.errors import DeviceInitError, DeviceIOError, DriverNotAvailableError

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


# ---------------------------------------------------------------------------------- the IMU stream
#: packets per batch message; with threshold 1 the board sends as soon as a packet is ready and
#: batches only when the link is busy
MAX_BATCH_REPORTS = 10


def board_has_imu(device: Any) -> bool:
    """True when the booted board reports an IMU chip."""
    try:
        name = str(device.getConnectedIMU())
    except RuntimeError as exc:
        log.warning("depthai: cannot ask the board for its IMU: %s", exc)
        return False
    return name.strip().upper() not in ("", "NONE")


def imu_sensors(dai: ModuleType) -> tuple[str, str]:
    """Names of the accelerometer and gyroscope streams this SDK offers (calibrated first)."""
    for accel, gyro in (
        ("ACCELEROMETER_CALIBRATED", "GYROSCOPE_CALIBRATED"),
        ("ACCELEROMETER_RAW", "GYROSCOPE_RAW"),
    ):
        if hasattr(dai.IMUSensor, accel) and hasattr(dai.IMUSensor, gyro):
            return accel, gyro
    raise DriverNotAvailableError(
        "depthai-imu backend: this depthai has no accelerometer/gyroscope streams (need v3)"
    )


def imu_stream(dai: ModuleType, rate: int) -> StreamSpec:
    """The IMU stream of a session: accelerometer and gyroscope at ``rate`` Hz."""
    accel, gyro = imu_sensors(dai)

    def build(dai: ModuleType, pipeline: Any) -> Any:
        imu = pipeline.create(dai.node.IMU)
        sensors = [getattr(dai.IMUSensor, accel), getattr(dai.IMUSensor, gyro)]
        imu.enableIMUSensor(sensors, int(rate))  # reportRate: int (a float is a TypeError)
        imu.setBatchReportThreshold(1)
        imu.setMaxBatchReports(MAX_BATCH_REPORTS)
        return imu.out

    return StreamSpec("imu", (rate, accel, gyro), build)

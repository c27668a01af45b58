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
board (``depthai:`` and ``depthai-imu:``) share one :class:`hal.depthai_board.DepthAISession` per
process. Open the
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
host took the frame. ``exposure_s`` is the frame's own exposure (``getExposureTime()``, what
auto-exposure chose for it), which the layout's motion-blur check multiplies the gyro by.
``seq`` is the board's sequence number relative to the first frame, so a gap
shows a frame the non-blocking queue (``maxSize=4``) dropped; drops are counted in ``dropped``.
``delivered_fps`` is the rate frames really arrive at, from the board's timestamps over the
first second.

Camera-IMU extrinsics: at ``open`` the board's EEPROM calibration (``device.readCalibration()``)
is asked for the IMU-to-camera transform of ``socket``
(:func:`hal.calibration.imu_extrinsics_from_depthai`: ``getImuToCameraExtrinsics``, centimetres
turned into metres). When the board has one it is
:attr:`DepthAICamera.imu_extrinsics` (the board IMU frame of ``depthai-imu:`` into this sensor's
frame); most boards have none (the SDK: "IMU calibration data is not available on device yet"),
and then it is None. It describes the board, not the mirror: a ``calibration.toml``'s ``[imu]``
table, measured through the mirror (Kalibr), takes precedence over it.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from types import ModuleType
from typing import Any

from hal.calibration import imu_extrinsics_from_depthai
from hal.camera._image import to_gray
from hal.camera.base import Camera
from hal.depthai_board import (
    DepthAISession,
    StreamSpec,
    board_has_imu,
    board_socket,
    import_depthai,
    imu_stream,
    sdk_errors,
    timedelta_ns,
)
from hal.errors import CalibrationError, DeviceIOError
from hal.rate import DeliveredRate, RateMeter
from hal.types import Frame
from hal.uri import DeviceUri, parse_bool

log = logging.getLogger(__name__)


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
    imu_extrinsics
        The board's IMU-to-camera extrinsics (:class:`hal.calibration.ImuExtrinsics`, metres)
        read at ``open``, or None when its calibration holds none.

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
        self.imu_extrinsics = None
        self._meter = RateMeter(1.0)

    def _streams(self, dai: ModuleType) -> Callable[[Any], list[StreamSpec]]:
        socket = board_socket(dai, self.socket_name, self.uri)

        def streams(device: Any) -> list[StreamSpec]:
            out = [camera_stream(dai, socket, self.size, self.fps, self.frame_type)]
            if self.with_imu and board_has_imu(device):
                out.append(imu_stream(dai, self.imu_rate))
            return out

        return streams

    def _open(self) -> None:
        dai = import_depthai(self._dai_module)
        streams = self._streams(dai)
        self._session, self._queue = DepthAISession.acquire(
            dai, self.device_id, "camera", streams, self.uri
        )
        self.imu_extrinsics = self._board_imu_extrinsics(self._session)
        self._first_seq = self._last_seq = None
        self.dropped = 0
        self._meter.reset()

    def _board_imu_extrinsics(self, session: DepthAISession) -> Any:
        """The board calibration's IMU-to-camera extrinsics of this socket, or None."""
        dai = session.dai
        try:
            handler = session.device.readCalibration()
            imu = imu_extrinsics_from_depthai(
                handler, board_socket(dai, self.socket_name, self.uri)
            )
        except (CalibrationError, *sdk_errors(dai)) as exc:
            log.info(
                "%s: no camera-IMU extrinsics in board %s: %s", self.uri, session.device_id, exc
            )
            return None
        log.info(
            "%s: camera-IMU extrinsics from board %s's calibration", self.uri, session.device_id
        )
        return imu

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
            exposure_s = timedelta_ns(msg.getExposureTime()) / 1e9  # auto-exposure's, per frame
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
        return Frame(gray, board_seq - self._first_seq, t_host_ns, t_device_ns, exposure_s)

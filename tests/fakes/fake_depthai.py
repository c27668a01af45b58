"""A fake ``depthai`` module: the subset of the v3 API that the omnihelm DepthAI backends use.

Names, signatures and behaviour follow depthai 3.12 (checked against the installed package):
``Device.getAllAvailableDevices()``, ``DeviceInfo.getDeviceId()``, ``Device(info)``,
``Device.setMaxReconnectionAttempts``, ``Device.getConnectedIMU``, ``Pipeline(device)``,
``pipeline.create(node.Camera).build(CameraBoardSocket.CAM_A)``,
``camera.requestOutput((w, h), ImgFrame.Type.GRAY8, fps=...)``,
``pipeline.create(node.IMU)`` with ``enableIMUSensor([...], rate)``, ``setBatchReportThreshold``,
``setMaxBatchReports`` and ``.out``, ``Output.createOutputQueue(maxSize, blocking)``,
``MessageQueue.get(timedelta) / tryGet() / has()`` (a timed-out ``get`` returns None, a non-blocking
queue drops its oldest message when full), ``ImgFrame.getFrame/getCvFrame/getType/
getTimestampDevice/getTimestamp/getSequenceNum``, ``IMUData.packets`` of ``acceleroMeter`` /
``gyroscope`` reports (``x y z getTimestampDevice()``), ``pipeline.start/isRunning/stop``,
``XLinkError`` / ``XLinkReadError`` (``RuntimeError`` subclasses) and
``MessageQueue.QueueException``.

Behaviour as the SDK has it (depthai 3.12, checked against the installed package and its docs):

- A link failure (the USB cable pulled) happens in the SDK's own XLink thread: the pipeline stops
  (``isRunning()`` False) and its queues close; our ``get``/``tryGet``/``has`` then raise
  ``MessageQueue.QueueException`` ("MessageQueue was closed"), even with messages still
  buffered. An ``XLinkReadError`` never reaches the reader.
- ``enableIMUSensor(sensors, reportRate: int)``: a float rate is a ``TypeError`` (pybind11). The
  chip rounds the rate, never refuses it (Luxonis IMU docs): the BMI270 rounds down to
  25/50/100/200/250 Hz (above 250 it gives 250; below 25, 25: the gyroscope's lowest output
  rate, not documented by Luxonis); the BNO08x rounds up, accelerometer to
  15/31/62/125/250/500 Hz, gyroscope to 25/33/50/100/200/400 Hz, and its calibrated gyroscope
  is capped at 100 Hz. Every packet carries one report of each enabled sensor, each with its
  own sequence number and timestamp. At different rates the board sends one packet per report
  of the slower sensor, with the newest report of the faster one: the faster sensor's other
  reports never reach the host, and its sequence numbers jump (depthai-core issue #585:
  accelerometer 125 Hz, gyroscope 100 Hz gives accelerometer sequence numbers 79, 80, 82 beside
  gyroscope 43, 44, 45).
- ``ImgFrame.getTimestampDevice()`` is the end of the exposure; ``getTimestampDevice(offset)``
  with ``CameraExposureOffset.START/MIDDLE/END`` moves it by ``getExposureTime()``.
- ``Device(info)`` for a board that is not there searches for ``search_time_s`` (about 10 s:
  the SDK's DEFAULT_SEARCH_TIME) and raises ``RuntimeError``; the fake adds the time to
  ``searched_s`` instead of sleeping.

Each board is scripted by a :class:`Board`: its sensor, its IMU, how many messages it sends before
its link fails, or before its pipeline stops without an error. Messages become available at
their pace (1/fps, batches at 1/rate * packets) on the module's :class:`VirtualClock`
(``dai.clock``), never on the machine's: ``MessageQueue.get(timeout)`` moves that clock to the
next message or to the timeout instead of sleeping, and a test points ``hal.device.MONOTONIC``
(the backends' deadlines) at the same clock, so timeouts and drops are exact on a busy machine.
"""

from __future__ import annotations

import datetime as _dt
import enum
import threading
import types
from collections import deque
from dataclasses import dataclass, field

import cv2
import numpy as np

VERSION = "3.12.0"

#: how long ``Device(info)`` searches for a board that is not there (the SDK: about 10 s)
SEARCH_TIME_S = 10.0


@dataclass
class Board:
    """One fake OAK board.

    Attributes
    ----------
    device_id
        What ``DeviceInfo.getDeviceId()`` returns (an MXID).
    scene
        ``uint8`` (H, W) image the camera "sees"; scaled to each requested output size.
    sensor_size, max_fps
        Largest output (width, height) px and rate the camera accepts.
    imu
        ``getConnectedIMU()`` answer: "BMI270", "BNO086" (a BNO08x), or "NONE" (no IMU).
    exposure_s
        Exposure time of every frame (``getExposureTime()``).
    frames_before_error, imu_batches_before_error
        Messages sent before the link fails (the queues close); None = never.
    frames_before_stop
        Frames sent before the pipeline stops without an exception; None = never.
    packets_per_batch
        IMU packets per ``IMUData`` message.
    empty_batches
        The first IMU messages carry no packet at all.
    clock0_s
        Device clock (s) at pipeline start.
    seq0
        Sequence number of the first frame.
    """

    device_id: str
    scene: np.ndarray = field(default_factory=lambda: np.zeros((400, 640), np.uint8))
    sensor_size: tuple[int, int] = (1920, 1080)
    max_fps: float = 60.0
    imu: str = "BMI270"
    exposure_s: float = 0.008
    frames_before_error: int | None = None
    imu_batches_before_error: int | None = None
    frames_before_stop: int | None = None
    packets_per_batch: int = 4
    empty_batches: int = 0
    clock0_s: float = 1234.5
    seq0: int = 1000
    vanishes: bool = False  # listed as available, gone when booted (taken meanwhile)
    # what the backend did, for assertions
    booted: bool = False
    closed: int = 0
    max_reconnection_attempts: int | None = None
    requests: list = field(default_factory=list)
    imu_config: dict = field(default_factory=dict)


class VirtualClock:
    """Seconds that pass only when a fake queue waits (``get``) or a test calls ``advance``."""

    def __init__(self, start_s: float = 100.0) -> None:
        self.now_s = start_s

    def __call__(self) -> float:
        return self.now_s

    def advance(self, seconds: float) -> None:
        self.now_s += max(0.0, seconds)

    def advance_to(self, t_s: float) -> None:
        self.now_s = max(self.now_s, t_s)


#: rates (Hz) each IMU chip runs a sensor at, and how it rounds a request (Luxonis IMU docs)
BMI270_RATES = (25, 50, 100, 200, 250)
BNO_ACCEL_RATES = (15, 31, 62, 125, 250, 500)
BNO_GYRO_RATES = (25, 33, 50, 100, 200, 400)
BNO_CALIBRATED_GYRO_MAX = 100


def chip_rate(imu: str, sensor: str, asked: int) -> int:
    """The rate ``imu`` runs ``sensor`` (an IMUSensor name) at when ``asked`` Hz is requested."""
    if imu.upper().startswith("BMI270"):
        return max([r for r in BMI270_RATES if r <= asked] or [BMI270_RATES[0]])
    rates = BNO_ACCEL_RATES if sensor.startswith("ACCELEROMETER") else BNO_GYRO_RATES
    rate = min([r for r in rates if r >= asked] or [rates[-1]])
    if sensor == "GYROSCOPE_CALIBRATED":
        rate = min(rate, BNO_CALIBRATED_GYRO_MAX)
    return rate


def make(boards: list[Board], *, calibrated_imu_streams: bool = True) -> types.ModuleType:
    """A fresh fake ``depthai`` module serving ``boards``.

    Parameters
    ----------
    boards
        The boards plugged in.
    calibrated_imu_streams
        False makes an SDK without ``*_CALIBRATED`` IMU streams (early v3).
    """
    dai = types.ModuleType("depthai")
    dai.__version__ = VERSION
    clock = VirtualClock()
    by_id = {b.device_id: b for b in boards}

    class XLinkError(RuntimeError):
        pass

    class XLinkReadError(XLinkError):
        pass

    class CameraBoardSocket(enum.Enum):
        AUTO = -1
        CAM_A = 0
        CAM_B = 1
        CAM_C = 2
        CAM_D = 3

    names = ["ACCELEROMETER_RAW", "GYROSCOPE_RAW"]
    if calibrated_imu_streams:
        names += ["ACCELEROMETER_CALIBRATED", "GYROSCOPE_CALIBRATED"]
    IMUSensor = enum.Enum("IMUSensor", names)

    class CameraExposureOffset(enum.Enum):
        START = 0
        MIDDLE = 1
        END = 2

    class ImgFrame:
        class Type(enum.Enum):
            GRAY8 = 1
            RAW8 = 2
            NV12 = 3

        def __init__(self, y, img_type, seq, t_device_s, exposure_s=0.0):
            self._y, self._type, self._seq, self._t = y, img_type, seq, t_device_s
            self._exp = exposure_s

        def getType(self):  # noqa: N802 (the SDK's names)
            return self._type

        def getWidth(self):  # noqa: N802
            return self._y.shape[1]

        def getHeight(self):  # noqa: N802
            return self._y.shape[0]

        def _nv12(self):
            h, w = self._y.shape
            return np.vstack([self._y, np.full((h // 2, w), 128, np.uint8)])

        def getFrame(self):  # noqa: N802
            return self._y.copy() if self._type is not ImgFrame.Type.NV12 else self._nv12()

        def getCvFrame(self):  # noqa: N802
            if self._type is ImgFrame.Type.NV12:
                return cv2.cvtColor(self._nv12(), cv2.COLOR_YUV2BGR_NV12)
            return self._y.copy()

        def _at(self, offset):
            back = {
                None: 0.0,
                CameraExposureOffset.END: 0.0,
                CameraExposureOffset.MIDDLE: self._exp / 2,
                CameraExposureOffset.START: self._exp,
            }
            if offset not in back:
                raise TypeError(
                    f"getTimestampDevice(): incompatible function arguments: {offset!r}"
                )
            return back[offset]

        def getTimestampDevice(self, offset=None):  # noqa: N802
            # the SDK: the end of the exposure, or the given offset of it
            return _dt.timedelta(seconds=self._t - self._at(offset))

        def getTimestamp(self, offset=None):  # noqa: N802
            return _dt.timedelta(seconds=self._t + 10.0 - self._at(offset))

        def getExposureTime(self):  # noqa: N802
            return _dt.timedelta(seconds=self._exp)

        def getSequenceNum(self):  # noqa: N802
            return self._seq

    class IMUReport:
        def __init__(self, xyz, t_device_s, seq=0):
            self.x, self.y, self.z = xyz
            self._t = t_device_s
            self.sequence = seq

        def getTimestampDevice(self):  # noqa: N802
            return _dt.timedelta(seconds=self._t)

        def getSequenceNum(self):  # noqa: N802
            return self.sequence

    class IMUPacket:
        acceleroMeter = None  # noqa: N815 (the SDK's names, set per packet)
        gyroscope = None

        def __init__(self, accel, gyro):
            self.acceleroMeter = accel  # noqa: N815 (the SDK's name)
            self.gyroscope = gyro

    class IMUData:
        packets: list = []  # set per message

        def __init__(self, packets):
            self.packets = packets

    class MessageQueue:
        class QueueException(Exception):  # noqa: N818 (the SDK's name)
            pass

        def __init__(self, pipeline, source, max_size, blocking):
            self._pipeline = pipeline
            self._source = source  # iterator of (due host time, message or exception)
            self._max = max_size
            self._blocking = blocking
            self._buf: deque = deque()
            self._next = None
            self._error = None
            self.dropped = 0

        def _pull(self):
            now = clock()
            while self._error is None:
                if self._next is None:
                    self._next = next(self._source, None)
                    if self._next is None:
                        return None
                due, item = self._next
                if due > now:
                    return due
                self._next = None
                if isinstance(item, BaseException):
                    # the SDK's XLink thread fails: the pipeline stops and closes its queues
                    self._error = item
                    self._pipeline._failed = True
                    return None
                self._buf.append(item)
                if len(self._buf) > self._max:  # non-blocking queue: the oldest goes
                    self._buf.popleft()
                    self.dropped += 1
            return None

        def _raise_if_done(self):
            # closed (by stop() or by a link failure): raises even with messages buffered
            if self._error is not None or self._pipeline._closed:
                raise MessageQueue.QueueException("MessageQueue was closed")

        def tryGet(self):  # noqa: N802
            self._pull()
            self._raise_if_done()
            return self._buf.popleft() if self._buf else None

        def has(self):
            self._pull()
            self._raise_if_done()
            return bool(self._buf)

        def get(self, timeout=None):
            # waits on the virtual clock: to the next message, or to the timeout
            until = None if timeout is None else clock() + timeout.total_seconds()
            while True:
                due = self._pull()
                self._raise_if_done()
                if self._buf:
                    return self._buf.popleft()
                if until is None and due is None:
                    raise RuntimeError("fake depthai: get() without timeout would never return")
                if until is not None and (due is None or due > until):
                    clock.advance_to(until)
                    return None
                clock.advance_to(due)

    class Output:
        def __init__(self, node):
            self._node = node
            self.queue = None

        def createOutputQueue(self, maxSize=16, blocking=False):  # noqa: N802
            if self.queue is not None:
                raise RuntimeError("fake depthai: one queue per output in these tests")
            self.queue = MessageQueue(self._node._pipeline, iter(()), maxSize, blocking)
            return self.queue

    class Camera:
        def __init__(self, pipeline):
            self._pipeline = pipeline
            self.socket = None
            self.outputs = []

        def build(self, boardSocket=CameraBoardSocket.AUTO, sensorResolution=None, sensorFps=None):
            if not isinstance(boardSocket, CameraBoardSocket):
                raise TypeError(f"build(): incompatible function arguments: {boardSocket!r}")
            self.socket = boardSocket
            return self

        def requestOutput(self, size, type=None, resizeMode=None, fps=None):  # noqa: N802
            out = Output(self)
            out.size, out.type, out.fps = tuple(size), type, fps
            self.outputs.append(out)
            return out

        def _start(self, board, t0):
            for out in self.outputs:
                w, h = out.size
                fps = 30.0 if out.fps is None else float(out.fps)
                board.requests.append((self.socket.name, (w, h), out.type.name, fps))
                if w > board.sensor_size[0] or h > board.sensor_size[1] or fps > board.max_fps:
                    raise RuntimeError(
                        f"Camera {self.socket.name}: no sensor config can satisfy output "
                        f"{w}x{h} at {fps} fps"
                    )
                if out.queue is not None:
                    out.queue._source = self._frames(board, out, t0, w, h, fps)

        def _frames(self, board, out, t0, w, h, fps):
            base = cv2.resize(board.scene, (w, h), interpolation=cv2.INTER_AREA)
            i = 0
            while True:
                due = t0 + i / fps
                if board.frames_before_stop is not None and i >= board.frames_before_stop:
                    self._pipeline._running = False
                    return
                if board.frames_before_error is not None and i >= board.frames_before_error:
                    yield (
                        due,
                        XLinkReadError(
                            "Couldn't read data from stream: '__x_0_video' (X_LINK_ERROR)"
                        ),
                    )
                    return
                image = np.ascontiguousarray(np.roll(base, i, axis=1))
                t_end = board.clock0_s + i / fps  # the device stamps the end of the exposure
                yield due, ImgFrame(image, out.type, board.seq0 + i, t_end, board.exposure_s)
                i += 1

    class IMU:
        def __init__(self, pipeline):
            self._pipeline = pipeline
            self.out = Output(self)
            self.sensors = []
            self.rate = None
            self.threshold = None
            self.max_batch = None

        def enableIMUSensor(self, sensors, reportRate):  # noqa: N802
            if not all(isinstance(s, IMUSensor) for s in sensors) or not isinstance(
                reportRate, int
            ):
                raise TypeError("enableIMUSensor(): incompatible function arguments")
            self.sensors = list(sensors)
            self.rate = reportRate

        def setBatchReportThreshold(self, n):  # noqa: N802
            self.threshold = int(n)

        def setMaxBatchReports(self, n):  # noqa: N802
            self.max_batch = int(n)

        def _start(self, board, t0):
            names = [s.name for s in self.sensors]
            board.imu_config.update(
                sensors=names, rate=self.rate, threshold=self.threshold, max_batch=self.max_batch
            )
            if board.imu.upper() == "NONE":
                raise RuntimeError("IMU node: the device has no IMU")
            # the chip rounds the rate (never refuses it), per sensor
            board.imu_config["rates"] = {n: chip_rate(board.imu, n, self.rate) for n in names}
            if self.out.queue is not None:
                self.out.queue._source = self._batches(board, t0)

        def _batches(self, board, t0):
            rates = board.imu_config["rates"]
            accel_rate = next(r for n, r in rates.items() if n.startswith("ACCEL"))
            gyro_rate = next(r for n, r in rates.items() if n.startswith("GYRO"))

            def accel_report(k):
                return IMUReport((0.01 * k, -0.02, 9.81), board.clock0_s + k / accel_rate, k)

            def gyro_report(k):
                return IMUReport((0.001 * k, 0.002, -0.003), board.clock0_s + k / gyro_rate, k)

            # one packet per report of the slower sensor, with the newest of the faster one
            slow = min(accel_rate, gyro_rate)

            def newest(k, rate):  # the last report of a sensor at ``rate`` by packet k's time
                return (k * rate) // slow

            n = board.packets_per_batch
            p = 0  # packets sent
            k = 0
            while True:
                packets = []
                for _ in range(n if k >= board.empty_batches else 0):
                    packets.append(
                        IMUPacket(
                            accel_report(newest(p, accel_rate)), gyro_report(newest(p, gyro_rate))
                        )
                    )
                    p += 1
                t_batch = (max(p, 1) - 1) / slow if packets else k * n / slow
                due = t0 + t_batch + 1.0 / slow
                if (
                    board.imu_batches_before_error is not None
                    and k >= board.imu_batches_before_error
                ):
                    yield (
                        due,
                        XLinkReadError(
                            "Couldn't read data from stream: '__x_0_imu' (X_LINK_ERROR)"
                        ),
                    )
                    return
                yield due, IMUData(packets)
                k += 1

    class Pipeline:
        def __init__(self, defaultDevice=None):
            if not isinstance(defaultDevice, Device):
                raise RuntimeError("fake depthai: Pipeline() needs the Device in these tests")
            self._device = defaultDevice
            self._nodes = []
            self._running = False
            self._failed = False
            self._closed = False

        def create(self, cls):
            node = cls(self)
            self._nodes.append(node)
            return node

        def start(self):
            if self._running:
                raise RuntimeError("Pipeline is already running")
            t0 = clock()
            for node in self._nodes:
                node._start(self._device._board, t0)
            self._running = True

        def isRunning(self):  # noqa: N802
            return self._running and not self._failed and not self._closed

        def stop(self):
            self._running = False
            self._closed = True

    class DeviceInfo:
        def __init__(self, deviceIdOrName=""):
            self._id = deviceIdOrName

        def getDeviceId(self):  # noqa: N802
            return self._id

    class Device:
        _lock = threading.Lock()

        def __init__(self, info=None):
            if isinstance(info, str):
                info = DeviceInfo(info)
            with Device._lock:
                candidates = [b for b in boards if not b.booted and not b.vanishes]
                if info is not None and info.getDeviceId():
                    candidates = [b for b in candidates if b.device_id == info.getDeviceId()]
                if not candidates:
                    # the SDK searches for DEFAULT_SEARCH_TIME first; the fake only counts it
                    dai.searched_s += SEARCH_TIME_S
                    raise RuntimeError("No available devices")
                self._board = candidates[0]
                self._board.booted = True
            self._closed = False

        @staticmethod
        def getAllAvailableDevices():  # noqa: N802
            return [DeviceInfo(b.device_id) for b in boards if not b.booted]

        def getDeviceId(self):  # noqa: N802
            return self._board.device_id

        def setMaxReconnectionAttempts(self, maxAttempts, callback=None):  # noqa: N802
            self._board.max_reconnection_attempts = maxAttempts

        def getConnectedIMU(self):  # noqa: N802
            return self._board.imu

        def close(self):
            if not self._closed:
                self._closed = True
                self._board.booted = False
                self._board.closed += 1

        def isClosed(self):  # noqa: N802
            return self._closed

    dai.searched_s = 0.0  # for the tests, not part of depthai
    dai.clock = clock  # for the tests, not part of depthai
    dai.CameraExposureOffset = CameraExposureOffset
    dai.IMUReport = IMUReport
    dai.XLinkError = XLinkError
    dai.XLinkReadError = XLinkReadError
    dai.CameraBoardSocket = CameraBoardSocket
    dai.IMUSensor = IMUSensor
    dai.ImgFrame = ImgFrame
    dai.IMUData = IMUData
    dai.IMUPacket = IMUPacket
    dai.MessageQueue = MessageQueue
    dai.Pipeline = Pipeline
    dai.Device = Device
    dai.DeviceInfo = DeviceInfo
    dai.node = types.SimpleNamespace(Camera=Camera, IMU=IMU)
    dai.boards = by_id  # for the tests, not part of depthai
    return dai

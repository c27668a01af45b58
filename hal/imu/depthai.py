"""The IMU of a Luxonis OAK board (BMI270 or BNO08x) through the DepthAI v3 SDK.

URI format::

    depthai-imu:[//DEVICE_ID]?rate=200

- ``DEVICE_ID``: the board's id as for ``depthai:`` (first available board without it).
- ``rate``: report rate asked of the accelerometer and the gyroscope, Hz (an integer, as
  ``enableIMUSensor(sensors, reportRate: int)`` takes; default 200). The chip rounds it, never
  refuses it (Luxonis IMU docs): the BMI270 rounds down to 25/50/100/200/250 Hz (above 250 it
  runs at about 250; below 25 is not documented, and the BMI270's gyroscope has no slower output
  rate than 25 Hz); the BNO08x rounds up, accelerometer to 15/31/62/125/250/500 Hz, gyroscope to
  25/33/50/100/200/400 Hz, and its calibrated gyroscope is capped at 100 Hz. The SDK does not
  say what it chose: ``rate_hz`` and ``accel_rate_hz`` are measured from the reports' device
  timestamps over the first second (``omnihelm probe --json`` reports them).

Units and frame: DepthAI already reports SI units, accelerometer in m/s^2 with gravity included
and gyroscope in rad/s, so values pass through unscaled. The streams used are
``ACCELEROMETER_CALIBRATED`` and ``GYROSCOPE_CALIBRATED`` (aligned to DepthAI's IMU frame of the
board, with the board's stored calibration); an SDK without them falls back to the ``*_RAW``
streams (the sensor chip's own axes). Samples are in that board IMU frame, not yet the helmet's
FLU frame: the board-in-helmet rotation belongs to the calibration, like ``R_bc``.

Pairing: each ``IMUPacket`` carries one report of each sensor, each with its own sequence number
and timestamp. When the two rates differ (the BNO08x: 250 Hz accelerometer, 100 Hz calibrated
gyroscope for ``rate=200``) the board sends one packet per report of the slower sensor with the
newest report of the faster one, whose other reports are lost on the board (depthai-core issue
#585); a packet may also repeat a report. Samples are therefore made by time, not by packet: one
per new gyroscope report (sequence numbers drop repeats), with the accelerometer linearly
interpolated at its timestamp between the reports before and after it (a gyroscope report
waits for the next accelerometer report, at most one packet). ``dropped`` counts gyroscope
reports missing from the sequence numbers (a full host queue drops whole messages silently),
``accel_dropped`` the same for the accelerometer, including the reports the board itself left
out at a faster accelerometer rate. ``rate_hz`` and ``accel_rate_hz`` are each sensor's own
rate (sequence numbers over device time), not how many of its reports reach the host.

Timestamps: ``t_device_ns`` is the gyroscope report's ``getTimestampDevice()`` (board clock, the
same clock as ``depthai:`` frames). The board sends packets in batches; every packet of a batch
reaches the host at once, so ``t_host_ns`` of each sample is the batch's reception time minus
how much earlier (device clock) it was taken than the batch's last gyroscope report. This keeps
host times ordered and spaced like the samples instead of bunched.

The board is shared with a ``depthai:`` camera of the same process through
:class:`hal.depthai_board.DepthAISession` (open the camera first). Errors as for ``depthai:``:
a missing SDK is :class:`DriverNotAvailableError`, an XLink error :class:`DeviceIOError`.
"""

from __future__ import annotations

import logging
import time
from collections import deque
from types import ModuleType
from typing import Any

from hal.depthai_board import (
    DepthAISession,
    StreamSpec,
    import_depthai,
    imu_stream,
    sdk_errors,
    timedelta_ns,
)
from hal.device import deadline, remaining
from hal.errors import DeviceIOError
from hal.imu.base import Imu
from hal.rate import RateMeter
from hal.types import ImuSample
from hal.uri import DeviceUri

log = logging.getLogger(__name__)


class DepthAIImu(Imu):
    """The accelerometer and gyroscope of an OAK board as :class:`hal.types.ImuSample`.

    Parameters
    ----------
    uri
        The parsed ``depthai-imu:`` URI.
    dai_module
        The depthai module to use (tests pass a fake); default: import ``depthai`` at ``open``.

    Attributes
    ----------
    rate_hz, accel_rate_hz
        Gyroscope / accelerometer reports per second, measured (None before two reports).
    dropped, accel_dropped
        Gyroscope / accelerometer reports missing from the sequence numbers.

    Raises
    ------
    ValueError
        Unknown or invalid URI option.
    """

    OPTIONS = {"rate": int}

    def __init__(self, uri: DeviceUri, *, dai_module: ModuleType | None = None) -> None:
        super().__init__()
        self.uri = uri.text
        opts = uri.take_options(self.OPTIONS)
        if uri.path.strip("/"):
            raise ValueError(f"device URI {uri.text!r}: expected depthai-imu:[//DEVICE_ID]")
        self.rate = opts.get("rate", 200)
        if self.rate <= 0:
            raise ValueError(f"device URI {uri.text!r}: rate must be positive")
        self.device_id = uri.authority
        self._dai_module = dai_module
        self._session: DepthAISession | None = None
        self._queue: Any = None
        self._pending: deque[ImuSample] = deque()
        self._reset_pairing()

    def _reset_pairing(self) -> None:
        self._gyro_meter, self._accel_meter = RateMeter(1.0), RateMeter(1.0)
        self._last_seq: dict[str, int] = {}
        self._accel: deque[tuple[int, tuple[float, float, float]]] = deque(maxlen=8)
        self._gyro_wait: deque[tuple[int, tuple[float, float, float]]] = deque()
        self.dropped = 0
        self.accel_dropped = 0

    @property
    def rate_hz(self) -> float | None:
        return self._gyro_meter.rate

    @property
    def accel_rate_hz(self) -> float | None:
        return self._accel_meter.rate

    @property
    def rate_measured(self) -> bool:
        """True once both rates cover their whole first second."""
        return self._gyro_meter.complete and self._accel_meter.complete

    def _open(self) -> None:
        dai = import_depthai(self._dai_module)
        rate = self.rate

        def streams(device: Any) -> list[StreamSpec]:
            return [imu_stream(dai, rate)]

        self._session, self._queue = DepthAISession.acquire(
            dai, self.device_id, "imu", streams, self.uri
        )
        self._pending.clear()
        self._reset_pairing()

    def _close(self) -> None:
        session, self._session, self._queue = self._session, None, None
        if session is not None:
            session.release()

    def _read(self, timeout: float | None) -> ImuSample | None:
        until = deadline(timeout)
        while not self._pending:
            msg = self._session.get(self._queue, remaining(until), self.uri)
            if msg is None:
                return None
            self._pending.extend(self._samples(msg, time.monotonic_ns()))
            # a batch without packets is no sample: wait on for the next one, to the deadline
            if not self._pending and until is not None and remaining(until) <= 0.0:
                return None
        return self._pending.popleft()

    def _new(self, kind: str, report: Any) -> bool:
        """True for a report not seen before (its sequence number moved); counts gaps."""
        seq = int(report.getSequenceNum())
        last = self._last_seq.get(kind)
        if last is not None and seq <= last:
            return False  # the packet repeats this sensor's last report
        if last is not None and seq > last + 1:
            if kind == "gyro":
                self.dropped += seq - last - 1
            else:
                self.accel_dropped += seq - last - 1
        self._last_seq[kind] = seq
        return True

    def _accel_at(self, t: int) -> tuple[float, float, float] | None:
        """The accelerometer linearly interpolated at ``t``; None until a report at/after it."""
        later = [(ta, a) for ta, a in self._accel if ta >= t]
        if not later:
            return None
        t1, a1 = later[0]
        earlier = [(ta, a) for ta, a in self._accel if ta < t]
        if not earlier or t1 == t:
            return a1
        t0, a0 = earlier[-1]
        w = (t - t0) / (t1 - t0)
        return tuple(x0 + w * (x1 - x0) for x0, x1 in zip(a0, a1, strict=True))

    def _samples(self, msg: Any, t_recv_ns: int) -> list[ImuSample]:
        """The samples one ``IMUData`` batch completes, oldest first (see the module doc)."""
        paired: list[tuple[tuple, tuple, int]] = []
        try:
            for packet in msg.packets:
                a, g = packet.acceleroMeter, packet.gyroscope
                if self._new("accel", a):
                    t_a = timedelta_ns(a.getTimestampDevice())
                    self._accel.append((t_a, (float(a.x), float(a.y), float(a.z))))
                    self._accel_meter.add(t_a, int(a.getSequenceNum()))
                if self._new("gyro", g):
                    t_g = timedelta_ns(g.getTimestampDevice())
                    self._gyro_wait.append((t_g, (float(g.x), float(g.y), float(g.z))))
                    self._gyro_meter.add(t_g, int(g.getSequenceNum()))
                while self._gyro_wait:  # pair what the accelerometer now brackets
                    t_g, gyro = self._gyro_wait[0]
                    accel = self._accel_at(t_g)
                    if accel is None:
                        break
                    self._gyro_wait.popleft()
                    paired.append((gyro, accel, t_g))
        except sdk_errors(self._session.dai) as exc:
            raise DeviceIOError(f"{self.uri}: bad IMU message: {exc}") from exc
        if not paired:
            return []
        t_last = max(t for _, _, t in paired)
        return [
            ImuSample(gyro, accel, t_recv_ns - (t_last - t_dev), t_dev)
            for gyro, accel, t_dev in paired
        ]

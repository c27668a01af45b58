"""Sample types every backend yields: frozen dataclasses in SI units.

Each sample carries ``t_host_ns`` (``time.monotonic_ns()`` when the host received it) and,
beside it, ``t_device_ns`` (the device's own clock in ns, or None when the device has no clock).
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class Frame:
    """One camera image.

    Attributes
    ----------
    image
        ``uint8`` array of shape (height, width), C-contiguous, grayscale.
    seq
        Frame counter of the source, from 0.
    t_host_ns
        Host monotonic time of reception, ns.
    t_device_ns
        Device time of the frame, ns, or None: the middle of the exposure on DepthAI boards
        (``CameraExposureOffset.MIDDLE``), the driver's buffer timestamp on V4L2 (start or end of
        the frame, by driver), the recorded time for files and the simulator.
    exposure_s
        How long the frame was exposed, s, or None when the source does not say: DepthAI's
        ``getExposureTime()``, the simulator's option, what a session recorded; V4L2 reports
        none (UVC cameras do not stamp a frame's exposure).
    """

    image: np.ndarray
    seq: int
    t_host_ns: int
    t_device_ns: int | None = None
    exposure_s: float | None = None

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) in pixels."""
        return int(self.image.shape[1]), int(self.image.shape[0])


@dataclass(frozen=True, slots=True)
class ImuSample:
    """One inertial measurement, in the IMU's body frame.

    Attributes
    ----------
    gyro
        Angular rate (x, y, z), rad/s.
    accel
        Specific force (x, y, z), m/s^2, gravity included (about +9.81 on the up axis at rest).
    t_host_ns
        Host monotonic time, ns.
    t_device_ns
        Device time, ns, or None.
    temperature
        Die temperature, degrees Celsius, or None.
    """

    gyro: tuple[float, float, float]
    accel: tuple[float, float, float]
    t_host_ns: int
    t_device_ns: int | None = None
    temperature: float | None = None


@dataclass(frozen=True, slots=True)
class GpsFix:
    """One GNSS epoch decoded from NMEA sentences. A field the receiver did not give is None.

    Attributes
    ----------
    t_host_ns
        Host monotonic time of the sentence that completed the epoch, ns.
    utc
        UTC time of the fix (timezone-aware), or None.
    lat, lon
        Latitude and longitude in degrees (WGS 84; north and east positive), or None.
    alt
        Altitude above mean sea level, m, or None.
    mode
        Fix mode as gpsd counts it: 0 unknown/none, 1 no fix, 2 = 2D, 3 = 3D.
    sats
        Satellites used in the fix, or None.
    hdop
        Horizontal dilution of precision, or None.
    speed
        Speed over ground, m/s, or None.
    course
        Course over ground, degrees from true north, or None.
    t_device_ns
        The receiver's UTC time as ns since the Unix epoch, or None.
    sentences
        The raw NMEA sentences of this epoch, in arrival order.
    """

    t_host_ns: int
    utc: _dt.datetime | None = None
    lat: float | None = None
    lon: float | None = None
    alt: float | None = None
    mode: int = 0
    sats: int | None = None
    hdop: float | None = None
    speed: float | None = None
    course: float | None = None
    t_device_ns: int | None = None
    sentences: tuple[str, ...] = ()


def seconds_text(t_ns: int) -> str:
    """ns -> seconds as text, exact (9 decimals, as TUM files and ``timestamps.txt`` hold them)."""
    t = int(t_ns)
    sign, t = ("-", -t) if t < 0 else ("", t)
    return f"{sign}{t // 1_000_000_000}.{t % 1_000_000_000:09d}"

"""IMU samples from files: CSV tables and recorded sessions.

URI format::

    file:///path/imu.csv?rate=1.0          (CSV, one of the two layouts below)
    file:///path/session.mcap?rate=0       (hal.recording.replay.SessionImu)

``rate`` is the replay speed: 1.0 at the recorded pace, 2.0 twice as fast, 0 as fast as possible.
Samples keep their recorded times (``t_host_ns`` = ``t_device_ns`` = the file's time), so a
replay gives the same samples as the recording. A CSV has no host clock (``clocked`` False): once
anchored (:meth:`hal.device.Device.anchor`, as :mod:`hal.stream` does) ``t_host_ns`` is the
anchor plus the time since the table's first row. The layout is told from the header:

- ours (``imu.csv`` of the simulator's data set): ``t_ns,gyro_x,gyro_y,gyro_z,accel_x,accel_y,
  accel_z[,temperature]`` in ns, rad/s, m/s^2, degC (``gx``/``ax`` style names are accepted too);
- x-io Technologies' (``shared/data/imu/sensor_data.csv``): ``Time (s),Gyroscope X (deg/s),...,
  Accelerometer X (g),...[,Magnetometer ...]``, converted to ns, rad/s and m/s^2 (g = 9.80665).

Axis frame: the table's own, as recorded (nothing is rotated); a session's, as recorded.

The whole table is read and checked at ``open``: a malformed file is refused with one line that
names the file, the line and what was expected; nothing is half-loaded.
"""

from __future__ import annotations

import csv
import logging
import math
import re
from pathlib import Path

import numpy as np

from hal.device import pace_now, wait_until
from hal.errors import SourceError
from hal.imu.base import Imu
from hal.types import ImuSample
from hal.uri import DeviceUri, parse_rate

log = logging.getLogger(__name__)

G = 9.80665
DEG = math.pi / 180.0
SESSION_SUFFIXES = (".mcap",)

# ours: t_ns + gyro/accel x y z (+ temperature); the first matching column wins
_OURS = {
    "t": re.compile(r"^t(ime)?_ns$"),
    "gx": re.compile(r"^(gyro|g|w|omega)_?x(_rad_?s)?$"),
    "gy": re.compile(r"^(gyro|g|w|omega)_?y(_rad_?s)?$"),
    "gz": re.compile(r"^(gyro|g|w|omega)_?z(_rad_?s)?$"),
    "ax": re.compile(r"^(accel|acc|a)_?x(_m_?s2)?$"),
    "ay": re.compile(r"^(accel|acc|a)_?y(_m_?s2)?$"),
    "az": re.compile(r"^(accel|acc|a)_?z(_m_?s2)?$"),
    "temp": re.compile(r"^(temperature|temp)(_c)?$"),
}
# x-io: "Time (s)", "Gyroscope X (deg/s)", "Accelerometer X (g)"
_XIO = {
    "t": "time (s)",
    "gx": "gyroscope x (deg/s)",
    "gy": "gyroscope y (deg/s)",
    "gz": "gyroscope z (deg/s)",
    "ax": "accelerometer x (g)",
    "ay": "accelerometer y (g)",
    "az": "accelerometer z (g)",
}
_NEEDED = ("t", "gx", "gy", "gz", "ax", "ay", "az")


def _columns(header: list[str]) -> tuple[str, dict[str, int]] | None:
    """('ours' | 'x-io', name -> column index) for a header, or None if it is neither."""
    low = [h.strip().lower() for h in header]
    xio = {k: low.index(v) for k, v in _XIO.items() if v in low}
    if all(k in xio for k in _NEEDED):
        return "x-io", xio
    ours: dict[str, int] = {}
    for key, pattern in _OURS.items():
        for i, name in enumerate(low):
            if pattern.match(name):
                ours[key] = i
                break
    if all(k in ours for k in _NEEDED):
        return "ours", ours
    return None


def load_imu_csv(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """Read an IMU CSV table in SI units.

    Returns
    -------
    t_ns : (N,) int64
        Sample times, ns.
    gyro : (N, 3) float64
        rad/s.
    accel : (N, 3) float64
        m/s^2.
    temperature : (N,) float64 or None
        degC, when the table has it.

    Raises
    ------
    ValueError
        Unknown header, a row that does not convert, or times that go backwards.
    """
    path = Path(path)
    try:
        return _load_imu_csv(path)
    except UnicodeDecodeError as exc:
        raise ValueError(
            f"IMU file {path}: not a text CSV (byte {exc.start} is not UTF-8); expected an IMU "
            "table (or a session .mcap)"
        ) from None
    except OSError as exc:
        raise SourceError(f"IMU file {path}: {exc.strerror or exc}", errno=exc.errno) from None


def _load_imu_csv(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    with open(path, newline="", encoding="utf-8") as f:
        reader = csv.reader(f)
        try:
            header = next(reader)
        except StopIteration:
            raise ValueError(f"IMU file {path}: empty; expected a CSV header") from None
        found = _columns(header)
        if found is None:
            raise ValueError(
                f"IMU file {path}: header {','.join(header)[:120]!r} is not an IMU table; "
                "expected t_ns,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z[,temperature] "
                "(ns, rad/s, m/s^2) or x-io's 'Time (s),Gyroscope X (deg/s),...,"
                "Accelerometer X (g),...'"
            )
        layout, col = found
        keys = list(_NEEDED) + (["temp"] if "temp" in col else [])
        rows: list[list[float]] = []
        for lineno, row in enumerate(reader, start=2):
            if not row or not "".join(row).strip():
                continue
            try:
                rows.append([float(row[col[k]]) for k in keys])
            except (ValueError, IndexError):
                raise ValueError(
                    f"IMU file {path} line {lineno}: expected {len(header)} numbers, "
                    f"got {','.join(row)[:80]!r}"
                ) from None
    data = np.array(rows, dtype=np.float64).reshape(-1, len(keys))
    if layout == "x-io":
        t_ns = np.round(data[:, 0] * 1e9).astype(np.int64)
        gyro = data[:, 1:4] * DEG
        accel = data[:, 4:7] * G
    else:
        t_ns = np.round(data[:, 0]).astype(np.int64)
        gyro = data[:, 1:4].copy()
        accel = data[:, 4:7].copy()
    if not np.all(np.isfinite(data)):
        raise ValueError(f"IMU file {path}: NaN or infinite values")
    if len(t_ns) > 1 and np.any(np.diff(t_ns) < 0):
        k = int(np.argmax(np.diff(t_ns) < 0)) + 3  # +2 header/1-based, +1 the later row
        raise ValueError(f"IMU file {path} line {k}: time goes backwards")
    temperature = data[:, 7].copy() if "temp" in col else None
    return t_ns, gyro, accel, temperature


class FileImu(Imu):
    """An IMU CSV table or a recorded session played back as an IMU.

    Parameters
    ----------
    uri
        A parsed ``file:`` URI (see the module docstring).
    """

    def __init__(self, uri: DeviceUri) -> None:
        super().__init__()
        self.uri = uri.text
        if uri.authority not in ("", "localhost"):  # file://dir/x.csv would open /x.csv
            raise ValueError(
                f"device URI {uri.text!r}: expected file:///absolute/path (three slashes)"
            )
        self.path = Path(uri.path)
        self._session: Imu | None = None
        if self.path.suffix.lower() in SESSION_SUFFIXES:
            from hal.recording.replay import SessionImu  # only sessions need mcap

            self._session = SessionImu(uri)
            self.realtime = self._session.realtime
            return
        self.clocked = False  # a table's own time axis (hal.stream anchors it)
        self.rate = uri.take_options({"rate": parse_rate}).get("rate", 1.0)
        self.realtime = self.rate > 0.0  # rate 0: samples come as fast as they are read
        self._data = None
        self._index = 0
        self._t0_wall = 0.0

    def _open(self) -> None:
        if self._session is not None:
            self._session.open()
            return
        if self.path.is_dir():
            raise SourceError(
                f"IMU file {self.path}: is a directory; expected an IMU CSV or a session .mcap",
                errno=21,
            )
        if not self.path.is_file():
            raise SourceError(f"IMU file {self.path}: no such file", errno=2)
        self._data = load_imu_csv(self.path)
        self._index = 0
        self._t0_wall = pace_now()
        log.info("IMU file %s: %d samples", self.path, len(self._data[0]))

    def _close(self) -> None:
        if self._session is not None:
            self._session.close()
        self._data = None

    def _read(self, timeout: float | None) -> ImuSample | None:
        if self._session is not None:
            return self._session.read(timeout)
        t_ns, gyro, accel, temperature = self._data
        k = self._index
        if k >= len(t_ns):
            raise EOFError
        if self.rate > 0.0:
            due = self._t0_wall + (t_ns[k] - t_ns[0]) / 1e9 / self.rate
            if not wait_until(due, timeout):
                return None
        self._index = k + 1
        t = int(t_ns[k])
        host = t if self._anchor_ns is None else self._anchor_ns + t - int(t_ns[0])
        return ImuSample(
            gyro=(float(gyro[k, 0]), float(gyro[k, 1]), float(gyro[k, 2])),
            accel=(float(accel[k, 0]), float(accel[k, 1]), float(accel[k, 2])),
            t_host_ns=host,
            t_device_ns=t,
            temperature=None if temperature is None else float(temperature[k]),
        )

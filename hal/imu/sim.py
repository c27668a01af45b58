"""``sim:`` IMU: the MPU-6050-class IMU of the simulated helmet (:mod:`sim.imu`).

URI format (the same options as the ``sim:`` camera and GPS, so one URI opens all three)::

    sim:?building=SEED&walk=route|rotation|pairs&frames=N&fps=F&seed=S&imu=MODEL&rate=1.0
        [&camera=omni&size=640x480&noise=0&visit=0]   (camera options, accepted and unused here)

200 Hz samples in the helmet frame (x forward, y left, z up): angular rate (rad/s) and specific
force (m/s^2, +9.81 on z at rest), exact values of the walk plus the documented noise and biases.
Timestamps: ``t_host_ns`` = the sessions' shared host origin plus the walk time; ``t_device_ns`` =
the walk time. ``rate`` is the real-time factor (0: as fast as possible).
"""

from __future__ import annotations

from hal.device import deadline, remaining
from hal.imu.base import Imu
from hal.types import ImuSample
from sim.session import SimSource


class SimImu(SimSource, Imu):
    """The simulated helmet's IMU.

    Parameters
    ----------
    uri
        A parsed ``sim:`` URI.

    Raises
    ------
    ValueError
        Unknown or invalid URI option.
    """

    def _open(self) -> None:
        series = self._attach().imu
        self._t = series.t_ns.tolist()
        self._gyro = series.gyro.tolist()
        self._accel = series.accel.tolist()

    def _read(self, timeout: float | None) -> ImuSample | None:
        i = self._next
        if i >= len(self._t):
            raise EOFError("end of the simulated walk")
        if not self._pacer.wait(self._t[i], remaining(deadline(timeout))):
            return None
        self._next += 1
        t = self._t[i]
        return ImuSample(tuple(self._gyro[i]), tuple(self._accel[i]), self._pacer.origin_ns + t, t)

"""``sim:`` GPS: the NMEA receiver of the simulated helmet (:mod:`sim.gps`).

URI format (the same options as the ``sim:`` camera and IMU, so one URI opens all three)::

    sim:?building=SEED&walk=route|rotation|pairs&frames=N&fps=F&seed=S&imu=MODEL&rate=1.0
        [&camera=omni&size=640x480&noise=0&visit=0]   (camera options, accepted and unused here)

One :class:`hal.types.GpsFix` per 1 Hz epoch of the walk, decoded from the simulated RMC, GGA and
GSA sentences by the same decoder as the serial backend (:class:`hal.gps.nmea.NmeaDecoder`), so a
fix carries its raw sentences. Timestamps: ``t_host_ns`` = the sessions' shared host origin plus
the walk time (the simulated clock; ``rate`` changes the pace of delivery, never the stamps);
``t_device_ns`` = the receiver's UTC time in ns since the Unix epoch.
"""

from __future__ import annotations

from hal.device import deadline, remaining
from hal.gps.base import Gps
from hal.gps.nmea import NmeaDecoder
from hal.types import GpsFix
from sim.gps import GpsEpoch
from sim.session import SimSource


def epoch_fix(epoch: GpsEpoch, t_host_ns: int) -> GpsFix:
    """Decode one simulated epoch's sentences into a :class:`GpsFix` stamped ``t_host_ns``."""
    decoder = NmeaDecoder(errors="raise", clock=lambda: t_host_ns)
    fixes = []
    for sentence in epoch.sentences:
        fixes += decoder.feed_line(sentence.encode("ascii"), t_host_ns)
    fixes += decoder.flush(t_host_ns)
    if len(fixes) != 1:
        raise AssertionError(f"simulated epoch at {epoch.t_ns} ns decoded into {len(fixes)} fixes")
    return fixes[0]


class SimGps(SimSource, Gps):
    """The simulated helmet's GPS receiver.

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
        self._epochs = self._attach().gps

    def _read(self, timeout: float | None) -> GpsFix | None:
        if self._next >= len(self._epochs):
            raise EOFError("end of the simulated walk")
        until = deadline(timeout)
        epoch = self._epochs[self._next]
        if not self._pacer.wait(epoch.t_ns, remaining(until)):
            return None
        self._next += 1
        return epoch_fix(epoch, self._pacer.origin_ns + epoch.t_ns)

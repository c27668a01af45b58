"""``sim:`` camera: the simulated helmet camera (a rendered building, :mod:`sim`).

URI format (shared with the ``sim:`` IMU and GPS, so one URI opens all three on one walk)::

    sim:?building=SEED&walk=route|rotation|pairs&frames=N&fps=F&seed=S
         &camera=omni|pinhole&size=WxH&noise=SIGMA&exposure=S&visit=K&imu=MODEL&rate=1.0

``building`` (0) seeds the building; ``walk`` (route), ``frames`` (route 300, rotation 36,
pairs 100), ``fps`` (none: the frames
are spread over the route), ``seed`` (the building seed) and ``imu`` (mpu6050,
mpu6050-calibrated or perfect) define the walk and its sensors; ``camera`` (omni),
``size`` (640x480), ``noise`` (0, gray levels), ``exposure`` (0 s: sharp; else each frame
blurred by the head's motion over it, :mod:`sim.motion_blur`) and ``visit`` (0: textures and
lighting) the camera;
``rate`` the real-time factor (1; 0 = as fast as possible). Unknown options are errors.

Frames are ``uint8`` grayscale; ``seq`` is the frame index; ``t_host_ns`` = the sessions' shared
host origin plus the walk time (the simulated clock), ``t_device_ns`` = the walk time (the middle
of the exposure), ``exposure_s`` the ``exposure`` option. ``read``
raises ``EOFError`` after the last frame (``Device.__iter__`` then stops).
"""

from __future__ import annotations

import numpy as np

from hal.camera.base import Camera
from hal.device import deadline, remaining
from hal.types import Frame
from hal.uri import DeviceUri
from sim.session import SimSource


class SimCamera(SimSource, Camera):
    """The simulated helmet camera.

    Parameters
    ----------
    uri
        A parsed ``sim:`` URI.

    Attributes
    ----------
    calibration
        The simulator's calibration of this camera (known once opened).

    Raises
    ------
    ValueError
        Unknown or invalid URI option.
    """

    def __init__(self, uri: DeviceUri) -> None:
        super().__init__(uri)
        self._view = None

    def _open(self) -> None:
        session = self._attach()
        o = self._sim.options  # the session may have been built from another URI's camera options
        self._view = session.view(o.camera, o.size, o.visit)
        self.calibration = self._view.calibration

    def _read(self, timeout: float | None) -> Frame | None:
        k = self._next
        walk = self._session.walk
        if k >= walk.n_frames:
            raise EOFError("end of the simulated walk")
        t = int(walk.frame_t_ns[k])
        if not self._pacer.wait(t, remaining(deadline(timeout))):
            return None
        o = self._sim.options
        result = self._view.render(k, o.noise, lines=False, exposure_s=o.exposure)
        image = np.ascontiguousarray(result.image)
        self._next += 1
        return Frame(image, k, self._pacer.origin_ns + t, t, o.exposure)

    def truth(self, seq: int) -> dict:
        """Ground truth of frame ``seq`` (see :meth:`sim.session.SimView.truth`)."""
        if self._view is None:
            raise ValueError(f"{self!r}: open the camera before asking for its ground truth")
        return self._view.truth(seq)

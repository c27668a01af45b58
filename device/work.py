"""The work item of one frame: what the daemon's loop hands to each stage, and each stage fills.

Its own module so that the stages (:mod:`device.stages`) and the recorder
(:mod:`device.recorder`) take it without importing the daemon that drives them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from hal.types import Frame, GpsFix, ImuSample


@dataclass
class FrameWork:
    """What one frame carries through the stages; each stage reads and fills its part.

    Attributes
    ----------
    frame
        The camera frame (``image`` uint8 (H, W)).
    imu
        IMU samples since the previous processed frame, time order.
    gps
        GPS fixes since the previous processed frame.
    input
        The frame as the front end's stages take it (:class:`pipeline.frontend.FrameInput`:
        its gravity and gyro rows), prepared once by the first stage that takes the frame.
    t_ns
        The frame's host monotonic time, ns (the ``t_ns`` of its events).
    results
        Stage name -> its result object (the pipeline's own types).
    place_changed
        Set by the place stage when the filtered place changed on this frame.
    events
        Events the stages made for this frame (dicts without ``t_ns``: the daemon adds it).
    timings_ms
        Stage name -> wall time of its ``process``, ms.
    started
        ``time.perf_counter()`` when the loop took the frame (its latency's start), s.
    """

    frame: Frame
    imu: tuple[ImuSample, ...] = ()
    gps: tuple[GpsFix, ...] = ()
    input: Any = None
    results: dict[str, Any] = field(default_factory=dict)
    place_changed: bool = False
    events: list[dict[str, Any]] = field(default_factory=list)
    timings_ms: dict[str, float] = field(default_factory=dict)
    started: float = 0.0

    @property
    def t_ns(self) -> int:
        return int(self.frame.t_host_ns)

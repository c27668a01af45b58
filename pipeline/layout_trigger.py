"""The layout stage of the stream: layout recovery only when the recognised place changes.

Layout is the pipeline's most expensive stage, and the room does not change between two frames
of one place, so it runs on the place stage's change events only (``PlaceResult.changed``: the
temporal filter's category changed), on that frame's own lines, labels and vanishing points: no
image work is repeated. It counts its runs and keeps their durations for the daemon's health and
for ``omnihelm eval layout``.
"""

from __future__ import annotations

import time

import numpy as np

from pipeline.layout import Layout, LayoutConfig, recover_layout


class LayoutTrigger:
    """Frame by frame: ``update(place_result, camera_height)`` -> a :class:`Layout` on a place
    change, else None.

    Parameters
    ----------
    model
        The calibration's model name (``omni``, ``ocam``, ``pinhole``), for the nominal down.
    config
        Layout tunables (default :class:`LayoutConfig`).
    clock
        Seconds counter for the timings (injectable).
    """

    def __init__(
        self,
        model: str = "omni",
        config: LayoutConfig | None = None,
        *,
        clock=time.perf_counter,
    ) -> None:
        self.model = model
        self.config = config or LayoutConfig()
        self.clock = clock
        self.frames = 0
        self.runs = 0
        self.durations_ms: list[float] = []
        self.last: Layout | None = None

    def update(self, place, camera_height: float, down_cam=None) -> Layout | None:
        """Run the layout when ``place.changed`` (a :class:`pipeline.place.PlaceResult`).

        Parameters
        ----------
        place
            The place stage's result of this frame.
        camera_height
            The camera's height above the floor, m.
        down_cam : (3,) float, optional
            Gravity in the camera frame (the IMU's), else the camera's nominal down.
        """
        self.frames += 1
        if not place.changed:
            return None
        t0 = self.clock()
        layout = recover_layout(
            place.lines,
            place.labels,
            place.vps,
            camera_height,
            down_cam=down_cam,
            model=self.model,
            config=self.config,
            clock=self.clock,
        )
        self.durations_ms.append(1e3 * (self.clock() - t0))
        self.runs += 1
        self.last = layout
        return layout

    def stats(self) -> dict:
        """``{"frames", "runs", "median_ms", "max_ms"}`` so far."""
        d = np.asarray(self.durations_ms)
        return {
            "frames": self.frames,
            "runs": self.runs,
            "median_ms": float(np.median(d)) if d.size else None,
            "max_ms": float(d.max()) if d.size else None,
        }

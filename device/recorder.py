"""``--record``: the sensors and the pipeline's results in one MCAP session.

Besides the sensor topics of :class:`hal.recording.SessionWriter` (frames, IMU, GPS):

- ``/pipeline/pose``: ``geometry_msgs/msg/PoseStamped`` (camera in world, frame ``world``);
- ``/pipeline/place``, ``/pipeline/layout``: JSON, the ``place`` and ``layout`` events;
- ``/pipeline/speech``: JSON, the ``speech`` events (what the wearer heard, when, and whether
  it was finished or cut);
- ``/pipeline/lines``: ``foxglove.ImageAnnotations`` (JSON): the place stage's lines, which
  Foxglove draws over ``/camera/image/compressed`` (same stamp).

Only the frames the pipeline processed are recorded (with a live camera that fell behind, the
dropped ones are not); every IMU sample and fix is. The live view without ``--record`` (a writer
with no file) passes ``wants``: a frame or lines it would not send are not even encoded.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

import numpy as np

from device.daemon import FrameWork
from hal.recording import SessionWriter
from hal.recording.schemas import TOPIC_IMAGE
from hal.recording.writer import IMAGE_ANNOTATIONS

log = logging.getLogger(__name__)

TOPIC_POSE = "/pipeline/pose"
TOPIC_PLACE = "/pipeline/place"
TOPIC_LAYOUT = "/pipeline/layout"
TOPIC_LINES = "/pipeline/lines"
TOPIC_SPEECH = "/pipeline/speech"
#: colour of the drawn lines per line label of pipeline.vanishing (0 none: grey, 1 vertical: red,
#: 2 and 3 the two horizontal directions: green and blue)
LINE_COLOURS = [
    {"r": 0.6, "g": 0.6, "b": 0.6, "a": 1.0},
    {"r": 1.0, "g": 0.2, "b": 0.2, "a": 1.0},
    {"r": 0.2, "g": 1.0, "b": 0.2, "a": 1.0},
    {"r": 0.3, "g": 0.5, "b": 1.0, "a": 1.0},
]


class ResultsRecorder:
    """Write each processed frame, its IMU samples and fixes, and the stages' results.

    Parameters
    ----------
    writer
        An open session writer (called from the processing loop only; closed by the caller).
    wants
        Called as ``wants(topic)`` before a frame or the drawn lines (the costly messages) are
        made: False skips them (:meth:`device.live.LiveView.wants` when there is no file: the
        image rate, what no client subscribes to); None: everything is written.
    """

    def __init__(self, writer: SessionWriter, wants: Callable[[str], bool] | None = None) -> None:
        self.writer = writer
        self.wants = wants or (lambda topic: True)

    def write_event(self, event: dict[str, Any]) -> None:
        """Record one ``speech`` event (stamped with its own ``t_ns``)."""
        if event.get("type") == "speech":
            self.writer.write_json(TOPIC_SPEECH, int(event["t_ns"]), event)

    def __call__(self, work: FrameWork) -> None:
        w = self.writer
        for sample in work.imu:
            w.write_imu(sample)
        for fix in work.gps:
            w.write_gps(fix)
        if self.wants(TOPIC_IMAGE):
            w.write_frame(work.frame)
        for event in work.events:
            kind = event["type"]
            if kind == "pose":
                w.write_pose(TOPIC_POSE, work.t_ns, event["position"], event["orientation"])
            elif kind == "place":
                w.write_json(TOPIC_PLACE, work.t_ns, event)
            elif kind == "layout":
                w.write_json(TOPIC_LAYOUT, work.t_ns, event)
        place = work.results.get("place")
        if place is not None and self.wants(TOPIC_LINES):
            lines = place.lines
            polylines = [(lines.line_pixels(i), int(place.labels[i])) for i in range(len(lines))]
            w.write_json(
                TOPIC_LINES,
                _stamp_ns(work),
                annotations(polylines, _stamp_ns(work)),
                schema=IMAGE_ANNOTATIONS,
            )


def _stamp_ns(work: FrameWork) -> int:
    # the image's header.stamp: the device time when the camera has a clock (writer's rule)
    f = work.frame
    return int(f.t_device_ns if f.t_device_ns is not None else f.t_host_ns)


def annotations(polylines: list[tuple[np.ndarray, int]], stamp_ns: int) -> dict[str, Any]:
    """A ``foxglove.ImageAnnotations`` of line segments.

    Parameters
    ----------
    polylines
        ``(pixels (n, 2) float [u, v], label)`` per image line (a catadioptric line is a conic
        arc: its edge pixels, in order along it); label as :data:`LINE_COLOURS`.
    stamp_ns
        The image's stamp, ns.
    """
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    points = []
    for pixels, cls in polylines:
        pts = np.asarray(pixels, dtype=float)
        if len(pts) < 2:
            continue
        colour = LINE_COLOURS[cls] if 0 <= cls < len(LINE_COLOURS) else LINE_COLOURS[0]
        points.append(
            {
                "timestamp": {"sec": sec, "nsec": nsec},
                "type": 3,  # LINE_STRIP
                "points": [{"x": float(u), "y": float(v)} for u, v in pts],
                "outline_color": colour,
                "outline_colors": [],
                "fill_color": {"r": 0.0, "g": 0.0, "b": 0.0, "a": 0.0},
                "thickness": 2.0,
            }
        )
    return {"circles": [], "points": points, "texts": []}

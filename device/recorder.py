"""``--record``: the sensors and the pipeline's results in one MCAP session, drawn by Foxglove.

Besides the sensor topics of :class:`hal.recording.SessionWriter` (frames, IMU, GPS), per
processed frame, every message with its frame's log time and stamp (``header.stamp`` = the
image's, so Foxglove draws each result with its image):

- ``/tf``: ``tf2_msgs/msg/TFMessage``: ``camera -> imu`` (the calibration's ``[imu]``) and, with a
  pose, ``world -> camera``;
- ``/pipeline/pose``: ``geometry_msgs/msg/PoseStamped`` (camera in world, frame ``world``);
- ``/pipeline/lines``: ``foxglove.ImageAnnotations``: the place stage's lines (one LINE_LIST per
  direction class), drawn over ``/camera/image/compressed``;
- ``/pipeline/place``: ``omnihelm/Place`` (JSON with numeric ``confidence``, ``distance``,
  ``category_index`` for the plot panel), the ``place`` events;
- ``/pipeline/layout``: JSON, the ``layout`` events; its floor polygon also as
  ``/pipeline/floor`` (``foxglove.SceneUpdate``, a line loop on the floor, in ``world`` when
  the frame has a pose, else in ``camera``) and ``/pipeline/floor_image``
  (``foxglove.ImageAnnotations``: the polygon's edges projected into its image, LINE_LIST);
- ``/pipeline/speech``: JSON, the ``speech`` events (what the wearer heard, when, finished or cut);
- ``/log``: ``foxglove.Log``: place changes, layouts and speech as text lines;
- ``/diagnostics``: ``diagnostic_msgs/msg/DiagnosticArray``: the ``health`` events.

With ``[record] images = false`` no frame is written (the rest is). Only the frames the pipeline
processed are recorded (with a live camera that fell behind, the dropped ones are not); every IMU
sample and fix is. The live view without ``--record`` (a writer with no file) passes ``wants``: a
frame or lines it would not send are not even encoded. ``omnihelm run`` drives the recorder
through :class:`RecorderThread`: the daemon's thread only queues each frame.
"""

from __future__ import annotations

import json
import logging
import queue
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from device.retention import Retention
from device.work import FrameWork
from hal.recording import SessionWriter
from hal.recording import schemas as sch
from hal.recording.schemas import TOPIC_IMAGE
from pipeline.geometry import quat_from_matrix

if TYPE_CHECKING:
    from hal.calibration import Calibration

log = logging.getLogger(__name__)

TOPIC_TF = "/tf"
TOPIC_POSE = "/pipeline/pose"
TOPIC_PLACE = "/pipeline/place"
TOPIC_LAYOUT = "/pipeline/layout"
TOPIC_FLOOR = "/pipeline/floor"
TOPIC_FLOOR_IMAGE = "/pipeline/floor_image"
TOPIC_LINES = "/pipeline/lines"
TOPIC_SPEECH = "/pipeline/speech"
TOPIC_LOG = "/log"
TOPIC_DIAGNOSTICS = "/diagnostics"
#: colour of the drawn lines per line label of pipeline.vanishing (0 none: grey, 1 vertical: red,
#: 2 and 3 the two horizontal directions: green and blue)
LINE_COLOURS = [
    {"r": 0.6, "g": 0.6, "b": 0.6, "a": 1.0},
    {"r": 1.0, "g": 0.2, "b": 0.2, "a": 1.0},
    {"r": 0.2, "g": 1.0, "b": 0.2, "a": 1.0},
    {"r": 0.3, "g": 0.5, "b": 1.0, "a": 1.0},
]
#: place categories, their ``category_index`` on ``/pipeline/place``
PLACE_CATEGORIES = ("corridor", "room", "door", "stairs", "elevator", "outdoor")
#: pixels of path along a drawn line between the points of /pipeline/lines (subsample_path)
LINE_STEP_PX = 4.0
FLOOR_COLOUR = {"r": 1.0, "g": 0.8, "b": 0.0, "a": 1.0}
_NO_FILL = {"r": 0.0, "g": 0.0, "b": 0.0, "a": 0.0}


class ResultsRecorder:
    """Write each processed frame, its IMU samples and fixes, and the stages' results.

    Parameters
    ----------
    writer
        An open session writer (called from the processing loop only; closed by the caller).
    calibration
        The camera's calibration: its ``[imu]`` gives the static ``camera -> imu`` transform of
        ``/tf`` (None, or no ``[imu]``: no such transform).
    camera_height
        The camera above the floor, m: where the floor polygon is drawn in 3-D.
    images
        Write the camera's frames (``[record] images``); False: only the results, IMU and GPS.
    retention
        The ``[record]`` limits over the recordings' folder, applied again from here at most
        every ``prune_interval_min`` (:meth:`device.retention.Retention.due`).
    wants
        Called as ``wants(topic)`` before a frame or the drawn lines (the costly messages) are
        made: False skips them (:meth:`device.live.LiveView.wants` when there is no file: the
        image rate, what no client subscribes to); None: everything is written.
    clock, perf
        The daemon's host clock (``time.monotonic_ns``, the ``t_ns`` of its own events) and
        ``time.perf_counter`` (``FrameWork.started``); tests inject both.

    Attributes
    ----------
    stream_offset_ns
        Stream time minus host time when the latest frame came into the loop, ns: the daemon's
        own events (speech, health: host clock) are logged at ``t_ns + stream_offset_ns``, on
        the stream's timebase (near 0 for live sensors; a replay or an unpaced simulator runs on
        its own recorded or simulated time).
    """

    def __init__(
        self,
        writer: SessionWriter,
        calibration: Calibration | None = None,
        camera_height: float = 1.75,
        *,
        images: bool = True,
        retention: Retention | None = None,
        wants: Callable[[str], bool] | None = None,
        clock: Callable[[], int] = time.monotonic_ns,
        perf: Callable[[], float] = time.perf_counter,
    ) -> None:
        self.writer = writer
        self.images = images
        self.retention = retention
        self.wants = wants or (lambda topic: True)
        self.stream_offset_ns = 0
        self._clock, self._perf = clock, perf
        self.camera_height = float(camera_height)
        self._camera_imu = None
        self._model = None if calibration is None else calibration.camera_model()
        extr = getattr(calibration, "imu", None)
        if extr is not None:
            self._camera_imu = _transform(
                sch.FRAME_CAMERA, sch.FRAME_IMU, extr.rotation, extr.translation
            )

    def write_event(self, event: dict[str, Any]) -> None:
        """Record one event of the daemon's own clock: ``speech`` (JSON and a log line) and
        ``health`` (``/diagnostics``), at its ``t_ns`` moved onto the stream's timebase
        (:attr:`stream_offset_ns`; the JSON keeps the event as it is); others are ignored."""
        kind = event.get("type")
        t_ns = max(0, int(event.get("t_ns", 0)) + self.stream_offset_ns)
        if kind == "speech":
            self.writer.write_json(TOPIC_SPEECH, t_ns, event)
            state = event.get("state")
            text = f"speech {state}: {event.get('text')!r}"
            level = sch.LOG_WARNING if state == "failed" else sch.LOG_INFO  # no audio played
            self.writer.write_json(TOPIC_LOG, t_ns, log_line(t_ns, "speech", text, level), sch.LOG)
        elif kind == "health":
            self.writer.write_ros(
                TOPIC_DIAGNOSTICS, sch.DIAGNOSTIC_ARRAY, t_ns, diagnostics(event, t_ns)
            )

    def __call__(self, work: FrameWork) -> None:
        """Record ``work`` (the loop's call, right after the frame's stages)."""
        self.stream_offset_ns = self.stream_offset(work)
        self.write(work)

    def stream_offset(self, work: FrameWork) -> int:
        """Stream time minus host time when ``work``'s frame came into the loop, ns (called
        when its stages are done: the time since is measured back from now)."""
        waited = self._perf() - work.started if work.started else 0.0
        return work.t_ns - (self._clock() - int(waited * 1e9))

    def write(self, work: FrameWork) -> None:
        """Write the frame, its IMU samples and fixes, and its results (the offset for the
        daemon's events is the caller's: :meth:`__call__`, :class:`RecorderThread`)."""
        w, frame, t = self.writer, work.frame, work.t_ns
        for sample in work.imu:
            w.write_imu(sample)
        for fix in work.gps:
            w.write_gps(fix)
        if self.images and self.wants(TOPIC_IMAGE):
            w.write_frame(frame)
        if self.retention is not None:
            self.retention.due()
        stamp = w.frame_stamp(frame)
        pose = next((e for e in work.events if e["type"] == "pose"), None)
        transforms = [] if self._camera_imu is None else [dict(self._camera_imu)]
        T_wc = None
        if pose is not None:
            T_wc = _pose_matrix(pose["position"], pose["orientation"])
            R, p = T_wc[:3, :3], T_wc[:3, 3]
            transforms.append(_transform(sch.FRAME_WORLD, sch.FRAME_CAMERA, R, p))
        if transforms:
            for tf in transforms:
                tf["header"] = sch.ros_header(stamp, tf["header"]["frame_id"])
            w.write_ros(TOPIC_TF, sch.TF_MESSAGE, t, {"transforms": transforms}, frame=frame)
        for event in work.events:
            kind = event["type"]
            if kind == "pose":
                w.write_pose(TOPIC_POSE, t, event["position"], event["orientation"], frame=frame)
            elif kind == "place":
                w.write_json(TOPIC_PLACE, t, place_record(event), sch.PLACE, frame=frame)
                text = f"place: {event['category']} ({event['confidence']:.2f})"
                w.write_json(TOPIC_LOG, t, log_line(stamp, "place", text), sch.LOG, frame=frame)
            elif kind == "layout":
                w.write_json(TOPIC_LAYOUT, t, event, frame=frame)
                text = f"layout: {event.get('summary')}"
                w.write_json(TOPIC_LOG, t, log_line(stamp, "layout", text), sch.LOG, frame=frame)
        place = work.results.get("place")
        if place is not None and self.wants(TOPIC_LINES):
            msg = lines_annotations(place.lines, place.labels, stamp)
            w.write_json(TOPIC_LINES, t, msg, sch.IMAGE_ANNOTATIONS, frame=frame)
        layout = work.results.get("layout")
        if layout is not None and layout.floor_polygon is not None and layout.axes is not None:
            points = floor_points(layout.floor_polygon, layout.axes, self.camera_height)
            frame_id = sch.FRAME_CAMERA
            if T_wc is not None:
                points = points @ T_wc[:3, :3].T + T_wc[:3, 3]
                frame_id = sch.FRAME_WORLD
            w.write_json(
                TOPIC_FLOOR, t, floor_scene(points, frame_id, stamp), sch.SCENE_UPDATE, frame=frame
            )
            if self._model is not None:
                cam = points if T_wc is None else (points - T_wc[:3, 3]) @ T_wc[:3, :3]
                w.write_json(
                    TOPIC_FLOOR_IMAGE,
                    t,
                    annotations(
                        floor_pixels(self._model, cam), stamp, colour=FLOOR_COLOUR, thickness=3.0
                    ),
                    sch.IMAGE_ANNOTATIONS,
                    frame=frame,
                )


class RecorderThread:
    """A :class:`ResultsRecorder` on a thread of its own: the daemon's thread only queues.

    Frames and the daemon's events (:meth:`write_event`) are written in the order they are
    queued. The queue holds at most ``queue_size`` items; when the writer falls that far behind
    the caller waits for room (backpressure: nothing is dropped). A write error ends the
    recording: it is raised by the next call (the daemon then goes on without recording) or
    by :meth:`close`, and what is queued after it is discarded.

    Parameters
    ----------
    recorder
        The recorder it drives (its writer is used from this thread only, until closed).
    queue_size
        Items queued at most (>= 1). A SIGKILL loses these on top of the writer's
        ``flush_interval``: 4 frames is 0.4 s at 10 frames/s.

    Attributes
    ----------
    cpu_s
        CPU seconds of the writer thread, once closed.
    """

    def __init__(self, recorder: ResultsRecorder, queue_size: int = 4) -> None:
        if queue_size < 1:
            raise ValueError(f"recorder queue_size: expected >= 1, got {queue_size}")
        self.recorder = recorder
        self.error: Exception | None = None
        self.cpu_s = 0.0
        self.stream_offset_ns = 0
        self._queue: queue.Queue = queue.Queue(maxsize=queue_size)
        self._closed = self._raised = False
        self._thread = threading.Thread(target=self._run, name="recorder", daemon=True)
        self._thread.start()

    def __call__(self, work: FrameWork) -> None:
        """Queue ``work`` (its stages done); raises the writer's error if it has failed."""
        self._check()
        self.stream_offset_ns = self.recorder.stream_offset(work)  # now, not when written
        self._queue.put((work, self.stream_offset_ns))

    def write_event(self, event: dict[str, Any]) -> None:
        """Queue a daemon event (:meth:`ResultsRecorder.write_event`), on the latest frame's
        offset."""
        self._check()
        self._queue.put((event, self.stream_offset_ns))

    def close(self) -> None:
        """Write what is queued, stop the thread; safe to call twice (the writer stays open:
        its owner closes it).

        Raises
        ------
        Exception
            The writer's error, if one ended the recording and was not raised before.
        """
        self._stop()
        if self.error is not None and not self._raised:
            self._raised = True
            raise self.error

    def _check(self) -> None:
        if self.error is not None:
            self._stop()  # the thread ends after discarding what is queued
            self._raised = True
            raise self.error
        if self._closed:
            raise RuntimeError("recorder thread: already closed")

    def _stop(self) -> None:
        if not self._closed:
            self._closed = True
            self._queue.put(None)
            self._thread.join()

    def _run(self) -> None:
        failed = False
        try:
            while True:
                item = self._queue.get()
                if item is None:
                    return
                if failed:
                    continue
                obj, offset = item
                try:
                    self.recorder.stream_offset_ns = offset
                    if isinstance(obj, FrameWork):
                        self.recorder.write(obj)
                    else:
                        self.recorder.write_event(obj)
                except Exception as exc:  # disk full, card removed: raised to the caller
                    self.error, failed = exc, True
        finally:
            self.cpu_s = time.thread_time()


def place_record(event: dict[str, Any]) -> dict[str, Any]:
    """``/pipeline/place``: the ``place`` event with ``category_index`` (the place's index in
    :data:`PLACE_CATEGORIES`, -1 if another) for the plot panel."""
    out = dict(event)
    category = event.get("category")
    out["category_index"] = PLACE_CATEGORIES.index(category) if category in PLACE_CATEGORIES else -1
    return out


def floor_pixels(model, points_cam: np.ndarray, per_edge: int = 24) -> list[tuple[np.ndarray, int]]:
    """The floor polygon's edges in the image: (pixels (n, 2), -1) per run of visible points.

    Parameters
    ----------
    model
        The camera model (:meth:`hal.calibration.Calibration.camera_model`).
    points_cam
        (K, 3) float64 polygon corners in the camera frame, m.
    per_edge
        Points sampled along each edge (a straight edge is a curve in a catadioptric image).
    """
    P = np.asarray(points_cam, dtype=np.float64)
    s = np.linspace(0.0, 1.0, per_edge, endpoint=False)[:, None]
    dense = np.concatenate([P[i] + s * (P[(i + 1) % len(P)] - P[i]) for i in range(len(P))])
    dense = np.vstack([dense, dense[:1]])  # closed
    pixels, valid = model.project(dense, backend="numpy")  # a few points: no kernel to warm
    runs, start = [], None
    for i, ok in enumerate([*valid.tolist(), False]):
        if ok and start is None:
            start = i
        elif not ok and start is not None:
            if i - start >= 2:
                runs.append((pixels[start:i], -1))
            start = None
    return runs


def log_line(t_ns: int, name: str, text: str, level: int = sch.LOG_INFO) -> dict[str, Any]:
    """A ``foxglove.Log`` message."""
    return {
        "timestamp": sch.foxglove_time(t_ns),
        "level": int(level),
        "message": text,
        "name": name,
        "file": "",
        "line": 0,
    }


def diagnostics(event: dict[str, Any], t_ns: int) -> dict[str, Any]:
    """A ``diagnostic_msgs/msg/DiagnosticArray`` of one ``health`` event: one status for the
    loop (fps, frames, dropped, latency), one per sensor and per stage, and the voice's."""

    def values(d: dict[str, Any]) -> list[dict[str, str]]:
        return [
            {"key": str(k), "value": v if isinstance(v, str) else json.dumps(v, default=str)}
            for k, v in d.items()
        ]

    def level(state: Any) -> int:
        s = str(state).lower()
        if s in ("ok", "running", "on", "none"):
            return sch.DIAG_OK
        if s in ("failed", "error", "down"):
            return sch.DIAG_ERROR
        return sch.DIAG_WARN

    loop = {k: event.get(k) for k in ("fps", "frames", "dropped", "latency_ms", "sinks")}
    status = [
        {
            "level": sch.DIAG_OK,
            "name": "omnihelm: loop",
            "message": f"{event.get('fps')} frames/s, {event.get('dropped')} dropped",
            "hardware_id": "",
            "values": values(loop),
        }
    ]
    for kind, state in (event.get("sensors") or {}).items():
        s = state.get("state", "ok") if isinstance(state, dict) else state
        status.append(
            {
                "level": level(s),
                "name": f"omnihelm: sensor {kind}",
                "message": str(s),
                "hardware_id": kind,
                "values": values(state if isinstance(state, dict) else {"state": state}),
            }
        )
    for name, state in (event.get("stages") or {}).items():
        d = state if isinstance(state, dict) else {"state": state}
        status.append(
            {
                # "missing" (a slot without its stage) or failed frames: a warning
                "level": max(level(d.get("state")), sch.DIAG_WARN if d.get("failures") else 0),
                "name": f"omnihelm: stage {name}",
                "message": str(d.get("reason") or d.get("state", "")),
                "hardware_id": "",
                "values": values(d),
            }
        )
    speech = event.get("speech")
    if isinstance(speech, dict):
        s = speech.get("state", "ok")
        status.append(
            {
                "level": level(s),
                "name": "omnihelm: speech",
                "message": str(speech.get("reason", s)),
                "hardware_id": "",
                "values": values(speech),
            }
        )
    return {"header": sch.ros_header(t_ns, ""), "status": status}


def floor_points(polygon: np.ndarray, axes: np.ndarray, camera_height: float) -> np.ndarray:
    """(K, 3) float64: the floor polygon of a layout (m, its floor frame) in the camera frame.

    The floor frame (:mod:`pipeline.layout`): x = the camera's x projected on the floor, y =
    up x x, origin under the camera; the floor is ``camera_height`` below the camera along up.
    """
    up = np.asarray(axes, dtype=np.float64)[2]
    up = up / np.linalg.norm(up)
    x = np.array([1.0, 0.0, 0.0]) - up[0] * up
    if np.linalg.norm(x) < 1e-6:  # as pipeline.layout._plan_rotation
        x = np.array([0.0, 0.0, 1.0]) - up[2] * up
    x /= np.linalg.norm(x)
    y = np.cross(up, x)
    p = np.asarray(polygon, dtype=np.float64)
    return p[:, :1] * x + p[:, 1:2] * y - camera_height * up


def floor_scene(points: np.ndarray, frame_id: str, stamp_ns: int) -> dict[str, Any]:
    """A ``foxglove.SceneUpdate`` with the floor polygon ``points`` (K, 3) as a line loop."""
    t = sch.foxglove_time(stamp_ns)
    line = {
        "type": sch.LINE_LOOP,
        "pose": {
            "position": {"x": 0.0, "y": 0.0, "z": 0.0},
            "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
        },
        "thickness": 0.05,
        "scale_invariant": False,
        "points": [{"x": float(a), "y": float(b), "z": float(c)} for a, b, c in points],
        "color": FLOOR_COLOUR,
        "colors": [],
        "indices": [],
    }
    entity = {
        "timestamp": t,
        "frame_id": frame_id,
        "id": "floor",  # one entity: each layout replaces the previous one
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": False,
        "metadata": [],
        "lines": [line],
    }
    for key in sch.SCENE_UNUSED:
        entity[key] = []
    return {"deletions": [], "entities": [entity]}


def annotations(
    polylines: list[tuple[np.ndarray, int]],
    stamp_ns: int,
    *,
    colour: dict[str, float] | None = None,
    thickness: float = 2.0,
) -> dict[str, Any]:
    """A ``foxglove.ImageAnnotations`` of polylines, as LINE_LIST annotations (one per colour).

    Parameters
    ----------
    polylines
        ``(pixels (n, 2) float [u, v], label)`` per image line (a catadioptric line is a conic
        arc: its pixels, in order along it); each becomes its n - 1 segments (none when n < 2);
        label as :data:`LINE_COLOURS`.
    stamp_ns
        The image's stamp, ns.
    colour
        One colour for all (default: per label).
    """
    pts = [np.asarray(p, dtype=np.float64).reshape(-1, 2) for p, _ in polylines]
    counts = np.array([len(p) for p in pts], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(counts)])
    pixels = np.concatenate(pts) if pts else np.zeros((0, 2))
    labels = np.array([cls for _, cls in polylines], dtype=np.int64)
    return _line_lists(pixels, offsets, labels, stamp_ns, colour=colour, thickness=thickness)


def lines_annotations(
    lines, labels: np.ndarray, stamp_ns: int, step_px: float = LINE_STEP_PX
) -> dict[str, Any]:
    """``/pipeline/lines``: the ``foxglove.ImageAnnotations`` of a frame's lines.

    Parameters
    ----------
    lines
        The frame's :class:`pipeline.lines.LineSet` (its ``pixels`` (P, 2) and ``offsets``).
    labels
        (L,) int: each line's direction class, as :data:`LINE_COLOURS`.
    stamp_ns
        The image's stamp, ns.
    step_px
        A line's edge pixels are drawn through one point per ``step_px`` pixels of path along
        it (:func:`subsample_path`), its two ends always.
    """
    pixels = np.asarray(lines.pixels, dtype=np.float64).reshape(-1, 2)
    offsets = np.asarray(lines.offsets, dtype=np.int64)
    keep = subsample_path(pixels, offsets, step_px)
    kept = np.concatenate([[0], np.cumsum(keep)])[offsets]  # offsets into the kept points
    return _line_lists(pixels[keep], kept, np.asarray(labels, dtype=np.int64), stamp_ns)


def subsample_path(pixels: np.ndarray, offsets: np.ndarray, step_px: float) -> np.ndarray:
    """(P,) bool: the points of each polyline kept to draw it through one point per ``step_px``.

    A point is kept when the path length from its polyline's first point (pixels, summed over
    its segments) enters a new multiple of ``step_px``; the first and last points always are.
    A chord of ``step_px`` on an arc of curvature radius R pixels is off the arc by at most
    ``step_px**2 / (8 R)``: for 4 px and the tightest line arcs of the helmet's images (R of
    some 20 px and more), 0.1 px, below a drawn line's 2 px width.

    Parameters
    ----------
    pixels
        (P, 2) float64 points ``[u, v]`` of all polylines, each in order along it.
    offsets
        (L + 1,) int64: polyline ``i`` is ``pixels[offsets[i]:offsets[i + 1]]``.
    step_px
        Pixels of path between kept points (> 0); 0 or less keeps every point.
    """
    n = len(pixels)
    keep = np.ones(n, dtype=bool)
    if n == 0 or step_px <= 0:
        return keep
    counts = np.diff(offsets)
    d = np.zeros(n)
    d[1:] = np.hypot(*(pixels[1:] - pixels[:-1]).T)
    starts = offsets[:-1][counts > 0]
    d[starts] = 0.0  # no segment from the previous polyline's last point
    cum = np.cumsum(d)
    cum -= np.repeat(cum[offsets[:-1]], counts)  # from each polyline's first point
    bins = np.floor(cum / step_px)
    keep[1:] = bins[1:] != bins[:-1]
    keep[starts] = True
    keep[offsets[1:][counts > 0] - 1] = True
    return keep


def _line_lists(
    pixels: np.ndarray,
    offsets: np.ndarray,
    labels: np.ndarray,
    stamp_ns: int,
    *,
    colour: dict[str, float] | None = None,
    thickness: float = 2.0,
) -> dict[str, Any]:
    """The ``foxglove.ImageAnnotations`` of polylines ``pixels`` (P, 2) split by ``offsets``
    (L + 1,), one LINE_LIST per colour (``labels`` (L,), as :data:`LINE_COLOURS`; label order,
    then polyline order); a polyline of fewer than 2 points draws nothing. Coordinates rounded
    to 0.01 px (short JSON)."""
    t = sch.foxglove_time(stamp_ns)
    counts = np.diff(offsets)
    keys = np.where((labels >= 0) & (labels < len(LINE_COLOURS)), labels, -1)
    # LINE_LIST: point pairs, each one segment: inner points twice, the ends once
    rep = np.full(len(pixels), 2, dtype=np.int64)
    drawn = counts >= 2
    rep[offsets[:-1][drawn]] = 1
    rep[offsets[1:][drawn] - 1] = 1
    rep[offsets[:-1][counts == 1]] = 0
    point_key = np.repeat(keys, counts)
    rounded = np.round(pixels, 2)
    points = []
    for key in np.unique(keys[drawn]).tolist():
        sel = point_key == key
        ends = np.repeat(rounded[sel], rep[sel], axis=0).tolist()
        points.append(
            {
                "timestamp": t,
                "type": sch.POINTS_LINE_LIST,
                "points": [{"x": u, "y": v} for u, v in ends],
                "outline_color": colour or LINE_COLOURS[max(key, 0)],
                "outline_colors": [],
                "fill_color": _NO_FILL,
                "thickness": float(thickness),
            }
        )
    return {"circles": [], "points": points, "texts": []}


def _pose_matrix(position, orientation_wxyz) -> np.ndarray:
    from pipeline.geometry import make_pose, matrix_from_quat

    return make_pose(matrix_from_quat(np.asarray(orientation_wxyz, float)), np.asarray(position))


def _transform(parent: str, child: str, R: np.ndarray, t: np.ndarray) -> dict[str, Any]:
    """A ``geometry_msgs/TransformStamped``: ``child``'s pose in ``parent`` (p_parent = R p_child
    + t); its header stamp is set by the caller."""
    w, x, y, z = quat_from_matrix(np.asarray(R, dtype=np.float64))
    tx, ty, tz = (float(v) for v in t)
    return {
        "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": parent},
        "child_frame_id": child,
        "transform": {
            "translation": {"x": tx, "y": ty, "z": tz},
            "rotation": {"x": float(x), "y": float(y), "z": float(z), "w": float(w)},
        },
    }

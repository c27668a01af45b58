"""A recorded session read back topic by topic: one clock, each result on its frame's time.

The pipeline's results (poses, places, layouts, lines) go through the daemon's
:class:`device.recorder.ResultsRecorder` into a real :class:`hal.recording.SessionWriter`; the
file is read with the plain ``mcap`` library, as Foxglove reads it.
"""

from __future__ import annotations

import json
from collections import defaultdict

import numpy as np
import pytest
from mcap.decoder import DecoderFactory as McapDecoderFactory
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from device import recorder as rec
from device.work import FrameWork
from hal.calibration import Calibration
from hal.calibration.types import ImuExtrinsics
from hal.recording import SessionReader, SessionWriter
from hal.recording import schemas as sch
from hal.recording.clock import ClockMap
from hal.types import Frame, GpsFix, ImuSample
from pipeline.layout import Layout

T0 = 5_000_000_000_000  # host ns of the first frame
CAMERA_CLOCK = 123_000_000  # the camera's own clock at the first frame, ns
N = 6
PERIOD = 100_000_000


class _Lines:
    """The part of pipeline.lines.LineSet the recorder reads."""

    def __init__(self, pixels: list[np.ndarray]) -> None:
        self.pixels = np.concatenate(pixels)
        self.offsets = np.concatenate([[0], np.cumsum([len(p) for p in pixels])])

    def __len__(self) -> int:
        return len(self.offsets) - 1


class _Place:
    def __init__(self, k: int) -> None:
        arc = np.c_[np.linspace(100, 200, 5), np.linspace(50, 60 + k, 5)]
        self.lines = _Lines([arc, arc[:3] + 10.0, arc[:1]])  # the one-pixel line is left out
        self.labels = np.array([1, 2, 3])


def _calibration() -> Calibration:
    R = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # det +1
    return Calibration(
        model="omni", size=(640, 480), center=(320.0, 240.0), focal=(250.0, 250.0), xi=0.9,
        distortion=(0.0, 0.0, 0.0, 0.0), imu=ImuExtrinsics(R, [0.01, -0.02, 0.03]),
    )  # fmt: skip


def _work(k: int) -> FrameWork:
    t = T0 + k * PERIOD
    frame = Frame(np.full((480, 640), k, np.uint8), k, t, CAMERA_CLOCK + k * PERIOD + 7 * k)
    imu = (ImuSample((0.0, 0.0, 0.1), (0.0, 0.0, 9.81), t - 1000, 50 + k * PERIOD),)
    gps = ()
    if k == 2:
        gps = (GpsFix(t_host_ns=t - 500, mode=1, sentences=("$GPGGA,,,,,,0,,,,,,,,*66",)),)
    work = FrameWork(frame, imu, gps, started=10.0)
    q = np.array([np.cos(0.1 * k), 0.0, 0.0, np.sin(0.1 * k)])
    work.events.append({"type": "pose", "position": [0.5 * k, 0.0, 0.0], "orientation": q})
    work.results["place"] = _Place(k)
    if k in (1, 4):
        work.events.append(
            {"type": "place", "category": "corridor", "confidence": 0.9, "previous": None,
             "label": "corridor", "distance": 0.2}
        )  # fmt: skip
        polygon = np.array([[-1.0, -1.0], [2.0, -1.0], [2.0, 1.5], [-1.0, 1.5]])
        axes = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])  # up = -z_cam
        work.results["layout"] = Layout(floor_polygon=polygon, axes=axes)
        work.events.append({"type": "layout", "summary": "3.0 x 2.5 m", "floor_polygon": polygon})
    return work


def _stamp_of(msg) -> int:
    """A message's own time field, ns: ROS header.stamp, or Foxglove ``timestamp``s."""
    return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec


def _fox(t: dict) -> int:
    return t["sec"] * 10**9 + t["nsec"]


@pytest.fixture(scope="module", params=["loop", "thread"])
def recorded(tmp_path_factory, request):
    """The session, recorded from the loop's thread or through rec.RecorderThread (the daemon's
    way: the same file)."""
    path = tmp_path_factory.mktemp("clock") / "s.mcap"
    host = [T0 + 40_000_000]  # the daemon's host clock: 40 ms behind the stream... then on
    perf = [10.0]
    with SessionWriter(path, calibration=_calibration()) as writer:
        r = rec.ResultsRecorder(
            writer, _calibration(), 1.6, clock=lambda: host[0], perf=lambda: perf[0]
        )
        if request.param == "thread":
            r = rec.RecorderThread(r, queue_size=2)
        for k in range(N):
            host[0] = T0 + k * PERIOD + 40_000_000 + 3_000_000  # 3 ms in the loop
            perf[0] = 10.003
            r(_work(k))
        r.write_event({"type": "speech", "t_ns": host[0] + 5, "state": "started", "text": "x"})
        r.write_event(
            {"type": "health", "t_ns": host[0] + 9, "fps": 10.0, "frames": N, "dropped": 0,
             "latency_ms": None,
             "sensors": {"camera": {"state": "ok", "fps": 10.0}, "imu": {"state": "failed"}},
             "stages": {"odometry": {"state": "running", "runs": N, "failures": 0},
                        "place": {"state": "missing", "reason": "no place model"}},
             "sinks": []}
        )  # fmt: skip
        if request.param == "thread":
            r.close()
    return path


class _JsonDecoders(McapDecoderFactory):
    def decoder_for(self, message_encoding, schema):
        return json.loads if message_encoding == "json" else None


def _by_topic(path):
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory(), _JsonDecoders()])
        summary = reader.get_summary()
        out = defaultdict(list)
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            out[channel.topic].append((schema, channel, message, decoded))
    return summary, out


def test_every_result_carries_its_frame_s_log_time_and_stamp(recorded):
    summary, topics = _by_topic(recorded)
    images = topics[sch.TOPIC_IMAGE]
    assert len(images) == N
    frame_time = {}  # log time -> stamp of the frame
    for _, channel, m, img in images:
        clock = ClockMap.from_metadata(channel.metadata)
        k = m.sequence
        assert m.log_time == T0 + k * PERIOD
        assert m.publish_time == _stamp_of(img) == T0 + k * PERIOD + 7 * k  # camera clock mapped
        assert clock.to_device(m.publish_time) == CAMERA_CLOCK + k * PERIOD + 7 * k
        frame_time[m.log_time] = m.publish_time
    results = {
        rec.TOPIC_TF: N,
        rec.TOPIC_POSE: N,
        rec.TOPIC_LINES: N,
        rec.TOPIC_PLACE: 2,
        rec.TOPIC_LAYOUT: 2,
        rec.TOPIC_FLOOR: 2,
        rec.TOPIC_FLOOR_IMAGE: 2,
    }
    for topic, count in results.items():
        assert len(topics[topic]) == count, topic
        for schema, channel, m, msg in topics[topic]:
            assert m.log_time in frame_time, topic  # a frame's time, not another clock's
            stamp = frame_time[m.log_time]
            assert m.publish_time == stamp, topic
            assert channel.metadata["omnihelm.clock.device"] == "camera"
            if schema.encoding == "ros2msg":
                if topic == rec.TOPIC_TF:
                    assert {_stamp_of(tf) for tf in msg.transforms} == {stamp}
                else:
                    assert _stamp_of(msg) == stamp
            elif schema.name == sch.IMAGE_ANNOTATIONS:
                assert {_fox(p["timestamp"]) for p in msg["points"]} == {stamp}
            elif schema.name == sch.SCENE_UPDATE:
                assert _fox(msg["entities"][0]["timestamp"]) == stamp
    logs = [(m.log_time, m.publish_time, _fox(msg["timestamp"])) for *_, m, msg in topics["/log"]]
    for log_time, publish, stamp in logs[:4]:  # place and layout lines of frames 1 and 4
        assert publish == stamp == frame_time[log_time]


def test_each_topic_once_and_the_file_says_its_format(recorded):
    summary, topics = _by_topic(recorded)
    names = [c.topic for c in summary.channels.values()]
    assert len(names) == len(set(names))
    with SessionReader(recorded) as reader:
        assert reader.format_version == "2"


def test_foxglove_types_draw_without_a_custom_panel(recorded):
    summary, topics = _by_topic(recorded)
    schema_of = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()}
    assert schema_of[rec.TOPIC_TF].name == "tf2_msgs/msg/TFMessage"
    assert schema_of[rec.TOPIC_DIAGNOSTICS].name == "diagnostic_msgs/msg/DiagnosticArray"
    assert schema_of[rec.TOPIC_FLOOR].name == "foxglove.SceneUpdate"
    assert schema_of["/log"].name == "foxglove.Log"
    lines_schema = json.loads(schema_of[rec.TOPIC_LINES].data)
    assert "4 = LINE_LIST" in lines_schema["properties"]["points"]["description"]
    for topic in (rec.TOPIC_LINES, rec.TOPIC_FLOOR_IMAGE):
        for *_, msg in topics[topic]:
            for p in msg["points"]:
                assert p["type"] == sch.POINTS_LINE_LIST and len(p["points"]) % 2 == 0
    first = topics[rec.TOPIC_LINES][0][3]["points"]
    assert [len(p["points"]) for p in first] == [8, 4]  # 4 + 2 segments; 1 pixel: none
    # /tf: camera <- imu from the calibration's [imu], world <- camera from the pose
    tf = {(t.header.frame_id, t.child_frame_id): t for t in topics[rec.TOPIC_TF][3][3].transforms}
    cam_imu = tf[("camera", "imu")].transform
    assert (cam_imu.translation.x, cam_imu.translation.y) == pytest.approx((0.01, -0.02))
    world_cam = tf[("world", "camera")].transform
    assert world_cam.translation.x == pytest.approx(1.5)
    assert (world_cam.rotation.w, world_cam.rotation.z) == pytest.approx((np.cos(0.3), np.sin(0.3)))
    # the floor: 4 corners in the world frame, 1.6 m under the camera (camera z is down)
    entity = topics[rec.TOPIC_FLOOR][0][3]["entities"][0]
    assert entity["frame_id"] == "world"
    pts = np.array([[p["x"], p["y"], p["z"]] for p in entity["lines"][0]["points"]])
    assert pts.shape == (4, 3) and entity["lines"][0]["type"] == sch.LINE_LOOP
    assert np.allclose(pts[:, 2], 1.6)  # pose 1 turns about world z only: z_cam = z_world
    assert topics[rec.TOPIC_FLOOR_IMAGE][0][3]["points"]  # projected into the image
    place = topics[rec.TOPIC_PLACE][0][3]
    assert place["category_index"] == 0 and isinstance(place["confidence"], float)


def test_the_daemon_s_own_events_are_logged_on_the_stream_s_timebase(recorded):
    _, topics = _by_topic(recorded)
    # the last frame came into the loop 40 ms after its stream time (the loop's clock)
    last = T0 + (N - 1) * PERIOD
    offset = last - (last + 40_000_000)
    (*_, speech, _), = topics[rec.TOPIC_SPEECH]  # fmt: skip
    assert speech.log_time == last + 43_000_000 + 5 + offset
    (*_, health, diag), = topics[rec.TOPIC_DIAGNOSTICS]  # fmt: skip
    assert health.log_time == _stamp_of(diag) == last + 43_000_000 + 9 + offset
    status = {s.name: (s.level, s.message) for s in diag.status}
    assert status == {
        "omnihelm: loop": (sch.DIAG_OK, "10.0 frames/s, 0 dropped"),
        "omnihelm: sensor camera": (sch.DIAG_OK, "ok"),
        "omnihelm: sensor imu": (sch.DIAG_ERROR, "failed"),
        "omnihelm: stage odometry": (sch.DIAG_OK, "running"),
        "omnihelm: stage place": (sch.DIAG_WARN, "no place model"),
    }


def _sdk_signatures():
    """Class -> {keyword: annotation} and enum -> {value: name} of foxglove-sdk's message stubs."""
    import ast
    from pathlib import Path

    import foxglove

    stub = Path(foxglove.__file__).parent / "_foxglove_py" / "messages.pyi"
    classes, enums = {}, {}
    for node in ast.parse(stub.read_text()).body:
        if not isinstance(node, ast.ClassDef):
            continue
        if any(ast.unparse(b) == "Enum" for b in node.bases):
            enums[node.name] = {
                ast.literal_eval(a.value): a.targets[0].id
                for a in node.body
                if isinstance(a, ast.Assign)
            }
        for fn in node.body:
            if isinstance(fn, ast.FunctionDef) and fn.name == "__new__":
                classes[node.name] = {a.arg: ast.unparse(a.annotation) for a in fn.args.kwonlyargs}
    return classes, enums


def _sdk_object(name: str, obj: dict, classes: dict, enums: dict):
    """``obj`` built as foxglove-sdk's message ``name``: a wrong field name, type or enum value
    fails here as it would fail to draw in Foxglove."""
    import foxglove.messages as fm

    params = classes[name]
    assert set(obj) <= set(params), (name, sorted(set(obj) - set(params)))

    def value(annotation: str, v):
        annotation = annotation.replace(" | None", "")
        if annotation.startswith("list["):
            return [value(annotation[5:-1], x) for x in v]
        if annotation in ("float", "int", "str", "bool"):
            assert isinstance(v, float | int | str | bool), (name, annotation, v)
            return float(v) if annotation == "float" else v
        if annotation in ("Timestamp", "Duration"):
            assert set(v) == {"sec", "nsec"}, (name, v)
            return getattr(fm, annotation)(sec=v["sec"], nsec=v["nsec"])
        if annotation in enums:
            return getattr(getattr(fm, annotation), enums[annotation][v])
        return _sdk_object(annotation, v, classes, enums)

    return getattr(fm, name)(**{k: value(params[k], v) for k, v in obj.items()})


def test_foxglove_channels_are_the_sdk_s_message_types(recorded):
    pytest.importorskip("foxglove.messages")
    classes, enums = _sdk_signatures()
    _, topics = _by_topic(recorded)
    seen = set()
    for messages in topics.values():
        for schema, _, _, msg in messages:
            if schema.name.startswith("foxglove."):
                sdk = _sdk_object(schema.name.removeprefix("foxglove."), msg, classes, enums)
                assert sdk.encode()
                seen.add(schema.name)
    assert seen == {sch.IMAGE_ANNOTATIONS, sch.SCENE_UPDATE, sch.LOG}

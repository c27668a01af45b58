"""The live view: the session writer's listener, the queues, the server as a Foxglove client
sees it (websockets, ``foxglove.websocket.v1``), against the recording of the same run."""

from __future__ import annotations

import json
import sys
from collections import defaultdict
from itertools import count

import cv2
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2._dynamic import generate_dynamic

from device.cli import main
from device.config import ConfigError, load_config
from device.listen_address import is_loopback, parse_listen
from device.live import ChannelQueues, LiveClient, LiveView
from hal.recording import SessionWriter
from hal.recording import schemas as sch
from tests.unit.test_recording import make_fixes, make_frames, make_imu

WAIT_S = 60.0  # every wait is on an event; this only bounds a broken run
SIM = "sim:?building=1&walk=route&frames=24&fps=10&size=160x120&rate=0"


# ------------------------------------------------------------------ settings
@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("8765", "127.0.0.1:8765"),
        ("0.0.0.0:9000", "0.0.0.0:9000"),
        ("localhost:1", "localhost:1"),
        ("[::1]:8765", "[::1]:8765"),
    ],
)
def test_listen_is_host_and_port_localhost_by_default(text, expected):
    assert parse_listen(text) == expected


@pytest.mark.parametrize("text", ["", "nope", "host:", ":80x", "70000", "::1:80"])
def test_a_bad_listen_says_what_is_expected(text):
    with pytest.raises(ValueError, match=r"\[HOST:\]PORT"):
        parse_listen(text)


def test_loopback_hosts():
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.5")


def test_live_is_off_by_default_and_set_by_the_option_file_or_environment(tmp_path):
    assert load_config(env={}).live.listen is None
    assert load_config({("live", "listen"): "8765"}, env={}).live.listen == "127.0.0.1:8765"
    env = {"OMNIHELM_LIVE_LISTEN": "localhost:8765"}
    assert load_config(env=env).live.listen == "localhost:8765"
    with pytest.raises(ConfigError, match=r"^--live: \[live\] listen = 'x'"):
        load_config({("live", "listen"): "x"}, env={})
    with pytest.raises(ConfigError, match="max_image_hz"):
        load_config({("live", "max_image_hz"): "0"}, env={})


def test_without_foxglove_sdk_run_live_says_the_install_line(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "foxglove", None)  # import foxglove raises ImportError
    monkeypatch.setenv("OMNIHELM_SPEECH_ENABLED", "0")
    code = main(["run", "--live", "8765", "--camera", SIM, "--imu", "", "--gps", ""])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and "pip install 'omnihelm[live]'" in err[0], err


def test_a_non_local_host_warns_that_there_is_no_authentication(caplog):
    with LiveView("0.0.0.0:0") as live:
        assert live.port > 0
    assert any("no authentication" in r.message for r in caplog.records)
    caplog.clear()
    with LiveView("127.0.0.1:0"):
        pass
    assert not any("no authentication" in r.message for r in caplog.records)


def test_a_port_in_use_is_one_line():
    with LiveView("127.0.0.1:0") as live:
        with pytest.raises(ValueError, match=f"cannot listen on 127.0.0.1:{live.port}"):
            LiveView(f"127.0.0.1:{live.port}").close()


# ------------------------------------------------------------------ the writer's listener
class Collect:
    """A RecordingListener keeping what it is shown."""

    def __init__(self):
        self.channels = {}
        self.messages = []

    def on_channel(
        self, channel_id, topic, message_encoding, schema_name, schema_encoding, data, md
    ):
        self.channels[channel_id] = (
            topic,
            message_encoding,
            schema_name,
            schema_encoding,
            data,
            md,
        )

    def on_message(self, channel_id, log_time, publish_time, data):
        self.messages.append((self.channels[channel_id][0], log_time, publish_time, bytes(data)))


def _write_session(writer):
    frames, imu, fixes = make_frames(3), make_imu(20), make_fixes(3)
    for f in frames:
        writer.write_frame(f)
    for s in imu:
        writer.write_imu(s)
    for fix in fixes:
        writer.write_gps(fix)
    writer.write_json("/pipeline/place", frames[0].t_host_ns, {"category": "corridor"})


def test_the_listener_sees_what_the_file_holds_and_a_writer_without_file_the_same(tmp_path):
    path = tmp_path / "s.mcap"
    seen = Collect()
    with SessionWriter(path, listener=seen) as writer:
        _write_session(writer)
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        file_channels = {
            cid: (
                c.topic,
                c.message_encoding,
                summary.schemas[c.schema_id].name,
                summary.schemas[c.schema_id].encoding,
                summary.schemas[c.schema_id].data,
                dict(c.metadata),
            )
            for cid, c in summary.channels.items()
        }
        file_messages = [
            (c.topic, m.log_time, m.publish_time, bytes(m.data))
            for _, c, m in reader.iter_messages(log_time_order=False)
        ]
    assert seen.channels == file_channels
    assert sorted(seen.messages) == sorted(file_messages)
    assert {t for t, *_ in file_messages} >= {sch.TOPIC_IMAGE, sch.TOPIC_IMU, "/pipeline/place"}
    no_file = Collect()
    with SessionWriter(None, listener=no_file) as writer:
        _write_session(writer)
        assert writer.bytes_written == 0
    assert no_file.channels == seen.channels and no_file.messages == seen.messages
    assert not (tmp_path / "None").exists()


# ------------------------------------------------------------------ the queues and the rate
def test_queues_drop_the_oldest_counted_and_give_the_oldest_first():
    q = ChannelQueues()
    q.add(1, "/camera/image/compressed", True, 2)
    q.add(2, "/imu/data_raw", False, 100)
    for t in range(5):
        q.put(1, t, b"img%d" % t)
        q.put(2, t, b"imu%d" % t)
    assert q.dropped == {"/camera/image/compressed": 3}
    out = []
    while q:
        channel, t, data = q.pop()
        out.append(data)
    # the images left are the newest two; everything in the order it came
    assert out == [b"imu0", b"imu1", b"imu2", b"img3", b"imu3", b"img4", b"imu4"]
    assert q.pop() is None


def test_images_are_limited_to_max_image_hz_and_counted():
    now = [100.0]
    with LiveView("127.0.0.1:0", max_image_hz=4.0, image_queue=100, clock=lambda: now[0]) as live:
        live.on_channel(1, sch.TOPIC_IMAGE, "cdr", sch.COMPRESSED_IMAGE, "ros2msg", b"", {})
        live.on_channel(2, sch.TOPIC_IMU, "cdr", sch.IMU, "ros2msg", b"", {})
        with LiveClient(f"ws://127.0.0.1:{live.port}") as client:
            assert live.wait_subscribed(WAIT_S)
            due = []
            for k in range(8):  # 8 images and IMU samples over 1 s: 4 images go
                due.append(live.image_due(sch.TOPIC_IMAGE))
                live.on_message(1, k, k, b"x")
                live.on_message(2, k, k, b"y")
                now[0] += 0.125
            assert client.wait(lambda c: c.count == 12, WAIT_S), (client.count, client.status)
        assert due == [True, False] * 4
        assert live.skipped == {sch.TOPIC_IMAGE: 4} and live.sent == {
            sch.TOPIC_IMAGE: 4,
            sch.TOPIC_IMU: 8,
        }
    images = [
        t for cid, t, _ in client.messages if client.channels[cid]["topic"] == sch.TOPIC_IMAGE
    ]
    assert images == [0, 2, 4, 6]


def test_a_late_client_gets_the_last_place_and_layout_at_once_and_no_stream_again():
    from device.recorder import TOPIC_LAYOUT, TOPIC_PLACE

    with LiveView("127.0.0.1:0") as live:
        live.on_channel(1, TOPIC_PLACE, "json", "", "", b"", {})
        live.on_channel(2, TOPIC_LAYOUT, "json", "", "", b"", {})
        live.on_channel(3, sch.TOPIC_IMU, "cdr", sch.IMU, "ros2msg", b"", {})
        for k, (place, layout, imu) in enumerate(
            [(b'{"category": "room"}', b'{"summary": "3 x 4 m"}', b"imu0"),
             (b'{"category": "corridor"}', b'{"summary": "2 x 9 m"}', b"imu1")]
        ):  # fmt: skip
            live.on_message(1, 10 + k, 10 + k, place)
            live.on_message(2, 10 + k, 10 + k, layout)
            live.on_message(3, 10 + k, 10 + k, imu)
        assert live.wait_drained(WAIT_S)  # sent to nobody: no client yet
        assert sum(live.unwatched.values()) == 6 and not live.sent
        with LiveClient(f"ws://127.0.0.1:{live.port}") as client:
            assert live.wait_subscribed(WAIT_S)
            assert client.wait(lambda c: c.count >= 2, WAIT_S), (client.count, client.status)
            assert live.wait_drained(WAIT_S)
    got = {client.channels[cid]["topic"]: (t, data) for cid, t, data in client.messages}
    # the last state of each latched topic, with its own log time; the IMU stream is not resent
    assert got == {
        TOPIC_PLACE: (11, b'{"category": "corridor"}'),
        TOPIC_LAYOUT: (11, b'{"summary": "2 x 9 m"}'),
    }
    assert len(client.messages) == 2


# ------------------------------------------------------------------ a client, end to end
def test_a_foxglove_client_sees_the_recordings_channels_and_messages(tmp_path):
    from device.runtime import run as run_daemon

    record = tmp_path / "run.mcap"
    config = load_config(
        {
            ("devices", "camera"): SIM,
            ("devices", "imu"): SIM,
            ("devices", "gps"): SIM,
            ("record", "path"): str(record),
            ("pipeline", "stages"): "odometry",
            ("sinks", "stdout"): False,
            ("speech", "enabled"): False,
            ("daemon", "overlap_stages"): False,
        },
        env={},
    )
    ticks = count()  # every image is due: the rate limit is tested above
    live = LiveView(
        "127.0.0.1:0",
        image_queue=1000,
        queue=10000,
        client_backlog=100000,
        clock=lambda: float(next(ticks)),
    )
    client = LiveClient(f"ws://127.0.0.1:{live.port}")
    gate = {}

    def on_progress(frames):
        if frames == 1:  # the first frame made the channels: the client subscribes to them
            gate["ok"] = live.wait_subscribed(WAIT_S)

    try:
        session = run_daemon(config, health_events=False, on_progress=on_progress, live=live)
        assert live.wait_drained(WAIT_S)
        sent = sum(live.sent.values())
        state = (client.count, sent, client.error, client.status, live.unwatched, live.errors)
        assert gate["ok"], f"the client did not subscribe: {state}"
        assert client.wait(lambda c: c.count >= sent, WAIT_S), state
    finally:
        client.close()
        live.close()
    assert session.stats.frames == 24 and "live" in session.notes
    assert not live.dropped and client.error is None

    with open(record, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        recorded = defaultdict(list)
        for _, channel, message in reader.iter_messages(log_time_order=False):
            recorded[channel.topic].append((message.log_time, bytes(message.data)))
    schemas = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()}
    # the same channels: topic, encodings, schema, metadata
    advertised = {c["topic"]: c for c in client.channels.values()}
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        ad = advertised[channel.topic]
        assert (ad["encoding"], ad["schemaName"], ad["schemaEncoding"]) == (
            channel.message_encoding,
            schema.name,
            schema.encoding,
        )
        assert ad["schema"] == schema.data.decode()
        assert ad["metadata"] == dict(channel.metadata)
    # every message the client got is the recording's, and past the gate none is missing
    got = defaultdict(list)
    for channel_id, log_time, data in client.messages:
        got[client.channels[channel_id]["topic"]].append((log_time, data))
    for topic in (sch.TOPIC_IMAGE, sch.TOPIC_IMU, "/pipeline/pose", sch.TOPIC_FIX_DETAIL):
        received, held = got[topic], recorded[topic]
        assert received, topic
        assert received == held[len(held) - len(received) :], topic

    # decoded as Foxglove does, from the advertised schema: the image's PNG, a CDR pose, a JSON
    # fix; each equal to the recording's message decoded by the mcap library
    def decode(topic):
        ad = advertised[topic]
        log_time, data = got[topic][-1]
        ros = generate_dynamic(ad["schemaName"], ad["schema"])[ad["schemaName"]](data)
        schema = schemas[topic]
        held = dict(recorded[topic])[log_time]
        return ros, generate_dynamic(schema.name, schema.data.decode())[schema.name](held)

    image_msg, held = decode(sch.TOPIC_IMAGE)
    image = cv2.imdecode(np.frombuffer(bytes(image_msg.data), np.uint8), cv2.IMREAD_UNCHANGED)
    assert image.shape == (120, 160) and image.dtype == np.uint8 and image_msg.format == "png"
    assert bytes(image_msg.data) == bytes(held.data)
    pose, held = decode("/pipeline/pose")
    assert pose.header.frame_id == "world" and np.isfinite(pose.pose.position.x)
    assert pose.pose.position.x == held.pose.position.x
    fix = json.loads(got[sch.TOPIC_FIX_DETAIL][-1][1])
    assert fix["t_host_ns"] == got[sch.TOPIC_FIX_DETAIL][-1][0] and "sentences" in fix


def test_run_live_without_record_serves_and_says_so(monkeypatch, capsys, tmp_path):
    monkeypatch.setenv("OMNIHELM_SPEECH_ENABLED", "0")
    monkeypatch.setenv("OMNIHELM_CONFIG", str(tmp_path / "none.toml"))
    code = main(
        ["run", "--live", "127.0.0.1:0", "--camera", SIM, "--imu", SIM, "--gps", SIM]
        + ["--max-frames", "3", "--json"]
    )
    err = capsys.readouterr().err
    assert code == 0, err
    assert "live: served on ws://127.0.0.1:" in err and "messages sent" in err
    assert not list(tmp_path.iterdir())  # no file without --record


def test_wants_skips_what_no_client_watches_and_the_recorder_skips_it_unmade():
    from device.recorder import TOPIC_LINES, ResultsRecorder
    from device.work import FrameWork

    with LiveView("127.0.0.1:0") as live:
        assert live.wants(TOPIC_LINES)  # not advertised yet: its first message advertises it
        live.on_channel(1, TOPIC_LINES, "json", "foxglove.ImageAnnotations", "jsonschema", b"", {})
        assert live.wait_drained(WAIT_S)  # advertised, nobody subscribed
        assert not live.wants(TOPIC_LINES) and live.skipped[TOPIC_LINES] == 1
        with LiveClient(f"ws://127.0.0.1:{live.port}"):
            assert live.wait_subscribed(WAIT_S)
            assert live.wants(TOPIC_LINES)
    seen = Collect()
    frame = make_frames(1)[0]
    with SessionWriter(None, listener=seen) as writer:
        ResultsRecorder(writer, wants=lambda topic: topic != sch.TOPIC_IMAGE)(FrameWork(frame))
        ResultsRecorder(writer)(FrameWork(frame))
    # the second recorder's only: the frame, after its exposure
    assert [m[0] for m in seen.messages] == [sch.TOPIC_EXPOSURE, sch.TOPIC_IMAGE]

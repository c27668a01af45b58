"""Sessions: SessionWriter -> MCAP -> SessionReader / replay devices, damage, full disk, record."""

from __future__ import annotations

import datetime as dt
import errno
import io
import json
import math
import shutil
import threading
import time
from collections import Counter
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2._dynamic import serialize_dynamic
from mcap_ros2.decoder import DecoderFactory

import hal.camera
import hal.gps
import hal.imu
from device.cli import main
from device.commands.record import RecordConfig, record_session
from hal.errors import DeviceIOError, RecordingError
from hal.recording import SessionCamera, SessionGps, SessionImu, SessionReader, SessionWriter
from hal.recording import schemas as sch
from hal.stream import _Queues as _Buffers
from hal.types import Frame, GpsFix, ImuSample
from tests.fakes import fake_clock

T0 = 1_000_000_000_000  # host monotonic ns of the first sample


# ------------------------------------------------------------------------ synthetic session
def make_frames(n: int, seed: int = 0, size=(64, 48), t_device=True) -> list[Frame]:
    rng = np.random.default_rng(seed)
    frames = []
    for i in range(n):
        image = rng.integers(0, 256, (size[1], size[0]), dtype=np.uint8)
        image[0, :] = [0, 255][i % 2]  # extremes survive too
        t_host = T0 + i * 33_333_333
        t_dev = t_host - 5_000_000 + i if t_device else None
        exposure = None if i % 4 == 2 else 0.004 + i * 1.25e-4  # some cameras do not say
        frames.append(Frame(image, i, t_host, t_dev, exposure))
    return frames


def make_imu(n: int, seed: int = 1) -> list[ImuSample]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        g, a = rng.normal(size=3), rng.normal(size=3) + (0.0, 0.0, 9.81)
        out.append(
            ImuSample(
                gyro=tuple(float(v) for v in g),
                accel=tuple(float(v) for v in a),
                t_host_ns=T0 + i * 5_000_000 + 17,
                t_device_ns=None if i % 7 == 3 else 123_456 + i * 5_000_000,  # clock gaps
                temperature=None if i % 5 == 0 else 30.0 + i / 3.0,
            )
        )
    return out


def make_fixes(n: int) -> list[GpsFix]:
    out = []
    for i in range(n):
        utc = dt.datetime(2024, 5, 6, 7, 8, 9, 250000, tzinfo=dt.UTC) + dt.timedelta(seconds=i)
        no_fix = i == 0
        out.append(
            GpsFix(
                t_host_ns=T0 + i * 1_000_000_000 + 3,
                utc=None if no_fix else utc,
                lat=None if no_fix else 48.1173 + i * 1e-7,
                lon=None if no_fix else -11.516666666666667,
                alt=None if i % 2 else 545.4,
                mode=1 if no_fix else 3,
                sats=None if no_fix else 8,
                hdop=None if no_fix else 0.9,
                speed=None if no_fix else 0.1 * i,
                course=None,
                t_device_ns=None if no_fix else int(utc.timestamp() * 1e9),
                sentences=(
                    f"$GPGGA,{i:06d},4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47",
                    "$GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W*6A",
                ),
            )
        )
    return out


def write_session(path: Path, frames=(), imu=(), fixes=(), **kw) -> SessionWriter:
    """Write samples interleaved in host-time order, as the record loop does."""
    items = [(f.t_host_ns, 0, f) for f in frames]
    items += [(s.t_host_ns, 1, s) for s in imu]
    items += [(g.t_host_ns, 2, g) for g in fixes]
    items += [(T0 + 1, 3, {"t_wb": np.arange(3.0), "room": "corridor"})]  # ground truth
    with SessionWriter(path, device={"camera": "synthetic"}, **kw) as writer:
        write = [writer.write_frame, writer.write_imu, writer.write_gps]
        write.append(lambda obj: writer.write_json("/truth/pose", T0 + 1, obj))
        for _, kind, item in sorted(items, key=lambda x: (x[0], x[1])):
            write[kind](item)
    return writer


def replay_all(device) -> list:
    with device:
        return list(device)


def assert_frames_equal(got: list[Frame], want: list[Frame]) -> None:
    assert len(got) == len(want)
    for g, w in zip(got, want, strict=True):
        assert g.image.dtype == np.uint8 and g.image.flags.c_contiguous
        assert np.array_equal(g.image, w.image)
        assert (g.seq, g.t_host_ns, g.t_device_ns) == (w.seq, w.t_host_ns, w.t_device_ns)
        assert g.exposure_s == w.exposure_s


@pytest.fixture(scope="module")
def session(tmp_path_factory) -> tuple[Path, list, list, list]:
    path = tmp_path_factory.mktemp("rec") / "s.mcap"
    frames, imu, fixes = make_frames(12), make_imu(90), make_fixes(3)
    write_session(path, frames, imu, fixes, flush_interval=0.0)  # one chunk per flush
    return path, frames, imu, fixes


# ------------------------------------------------------------------------ round trip
def test_replay_gives_identical_samples(session):
    path, frames, imu, fixes = session
    assert_frames_equal(replay_all(SessionCamera(path, rate=0)), frames)
    assert replay_all(SessionImu(path, rate=0)) == imu
    assert replay_all(SessionGps(path, rate=0)) == fixes


def test_device_clock_switch_on_one_topic_stays_exact(tmp_path):
    frames = make_frames(3, t_device=True) + [
        Frame(f.image, f.seq + 3, f.t_host_ns + 10**8, None) for f in make_frames(3)
    ]
    write_session(tmp_path / "s.mcap", frames)
    assert_frames_equal(replay_all(SessionCamera(tmp_path / "s.mcap", rate=0)), frames)


def test_messages_come_in_log_time_order_across_chunks(tmp_path):
    # written out of order: all IMU first, then frames (each flush closes a chunk)
    path = tmp_path / "s.mcap"
    frames, imu = make_frames(6), make_imu(40)
    with SessionWriter(path, flush_interval=0.0) as writer:
        for s in imu:
            writer.write_imu(s)
        for f in frames:
            writer.write_frame(f)
    with SessionReader(path) as reader:
        times = [m.log_time for m in reader.messages()]
    temperatures = sum(s.temperature is not None for s in imu)
    clock_gaps = sum(s.t_device_ns is None for s in imu)  # on /omnihelm/clock_exceptions
    exposures = sum(f.exposure_s is not None for f in frames)  # on /camera/exposure
    assert times == sorted(times)
    assert len(times) == 6 + 40 + temperatures + clock_gaps + exposures


def test_standard_mcap_reader_decodes_ros2_messages(session):
    path, frames, imu, fixes = session
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        schemas = {s.name: s.data.decode() for s in summary.schemas.values()}
        got: dict[str, list] = {}
        factory = DecoderFactory()
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            decoder = factory.decoder_for(channel.message_encoding, schema)
            decoded = decoder(message.data) if decoder else None  # None: a JSON channel
            got.setdefault(channel.topic, []).append((message, decoded))
    assert summary.statistics.message_count == sum(len(v) for v in got.values())
    for name in (sch.COMPRESSED_IMAGE, sch.IMU, sch.NAVSATFIX, sch.SENTENCE):
        assert "MSG: std_msgs/Header" in schemas[name]
        assert "MSG: builtin_interfaces/Time" in schemas[name]
    _, img = got[sch.TOPIC_IMAGE][0]
    assert img.format == "png"
    decoded = cv2.imdecode(np.frombuffer(img.data, np.uint8), cv2.IMREAD_UNCHANGED)
    assert np.array_equal(decoded, frames[0].image)
    # one base: the camera's clock mapped so that its first frame is at its host time
    offset = frames[0].t_host_ns - frames[0].t_device_ns
    assert sch.split_stamp(frames[0].t_host_ns) == (img.header.stamp.sec, img.header.stamp.nanosec)
    msg1, img1 = got[sch.TOPIC_IMAGE][1]
    assert msg1.publish_time == frames[1].t_device_ns + offset
    assert img1.header.stamp.sec * 10**9 + img1.header.stamp.nanosec == msg1.publish_time
    msg, m = got[sch.TOPIC_IMU][1]
    assert msg.log_time == imu[1].t_host_ns
    assert (m.angular_velocity.x, m.linear_acceleration.z) == (imu[1].gyro[0], imu[1].accel[2])
    assert m.orientation_covariance[0] == -1.0
    _, nofix = got[sch.TOPIC_FIX][0]
    assert nofix.status.status == sch.STATUS_NO_FIX and math.isnan(nofix.latitude)
    assert nofix.position_covariance_type == sch.COVARIANCE_TYPE_UNKNOWN
    _, fix = got[sch.TOPIC_FIX][1]
    assert fix.status.status == sch.STATUS_FIX and fix.latitude == fixes[1].lat
    assert math.isnan(fix.altitude)  # fix 1 has no altitude
    assert fix.position_covariance_type == sch.COVARIANCE_TYPE_APPROXIMATED
    assert fix.position_covariance[0] == pytest.approx((0.9 * sch.UERE_M) ** 2)
    assert [s.sentence for _, s in got[sch.TOPIC_NMEA][:2]] == list(fixes[0].sentences)
    assert json.loads(got["/truth/pose"][0][0].data) == {"t_wb": [0, 1, 2], "room": "corridor"}


def test_hand_encoded_image_matches_generic_ros2_encoder():
    encode = serialize_dynamic(sch.COMPRESSED_IMAGE, sch.MSGDEFS[sch.COMPRESSED_IMAGE])
    for frame_id, fmt, data in [
        ("camera", "png", b"\x01\x02\x03"),
        ("ab", "", b""),
        ("", "x", b"1"),
    ]:
        msg = {"header": {"stamp": {"sec": 5, "nanosec": 7}, "frame_id": frame_id}}
        msg |= {"format": fmt, "data": data}
        generic = encode[sch.COMPRESSED_IMAGE](msg)
        assert sch.encode_compressed_image(5, 7, frame_id, fmt, data) == generic


def test_device_description_and_calibration_are_attached(tmp_path):
    calibration = pytest.importorskip("hal.calibration")
    calib = calibration.Calibration(
        model="omni", size=(64, 48), center=(32.0, 24.0), focal=(40.0, 40.0), xi=0.9,
        distortion=(0.01, 0.0, 0.0, 0.0),
    )  # fmt: skip
    path = tmp_path / "s.mcap"
    with SessionWriter(path, calibration=calib, device={"camera": {"uri": "v4l2:///dev/video0"}}):
        pass
    with SessionReader(path) as reader:
        assert reader.device == {"camera": {"uri": "v4l2:///dev/video0"}}
        assert json.loads(reader.metadata["device"]["camera"]) == {"uri": "v4l2:///dev/video0"}
        assert reader.metadata["omnihelm.session"]["format_version"] == "2"
        assert reader.format_version == "2"
    assert SessionCamera(path).calibration == calib


def test_writer_refuses_bad_input(tmp_path):
    with SessionWriter(tmp_path / "s.mcap") as writer:
        with pytest.raises(ValueError, match="2-D uint8"):
            writer.write_frame(Frame(np.zeros((4, 4, 3), np.uint8), 0, T0))
        with pytest.raises(ValueError, match=r"frame 3: expected an exposure >= 0 s, got nan"):
            writer.write_frame(Frame(np.zeros((4, 4), np.uint8), 3, T0, None, float("nan")))
        with pytest.raises(ValueError, match="reserved"):
            writer.write_json(sch.TOPIC_IMU, T0, {})
        with pytest.raises(ValueError, match="not valid JSON"):
            writer.write_json("/truth/x", T0, {"v": float("nan")})
    with pytest.raises(RecordingError, match="already closed"):
        writer.write_imu(make_imu(1)[0])
    with pytest.raises(RecordingError, match="cannot create") as info:
        SessionWriter(tmp_path / "missing" / "s.mcap")
    assert info.value.errno == errno.ENOENT and "missing" in str(info.value)


def test_a_garbled_exposure_replays_its_frame_without_one(tmp_path, caplog):
    frames = make_frames(3)
    path = tmp_path / "s.mcap"
    with SessionWriter(path) as writer:
        writer.write_frame(frames[0])
        clock = writer._clock_metadata("camera")
        # what a damaged or foreign file may hold: no number where the exposure goes
        bad = {"exposure_s": "fast"}
        writer._add_json(sch.TOPIC_EXPOSURE, bad, frames[1].t_host_ns, 0, clock, sch.EXPOSURE)
        writer.write_frame(replace(frames[1], exposure_s=None))
        writer.write_frame(frames[2])
    with caplog.at_level("WARNING"):
        got = replay_all(SessionCamera(path, rate=0))
    assert [f.exposure_s for f in got] == [frames[0].exposure_s, None, None]  # frame 2 has none
    assert "expected seconds >= 0, got 'fast'; its frame replays without one" in caplog.text
    assert [f.seq for f in got] == [0, 1, 2]


# ------------------------------------------------------------------------ damage
def _all_messages(path: Path) -> list[tuple[str, int]]:
    with SessionReader(path) as reader:
        return [(m.topic, m.log_time) for m in reader.messages(decode=False)]


def test_truncated_file_yields_every_message_before_the_cut(session, tmp_path):
    path = session[0]
    full = _all_messages(path)
    data = path.read_bytes()
    previous = -1
    counts = {}
    for fraction in (0.0, 0.05, 0.2, 0.37, 0.5, 0.71, 0.9, 0.99):
        cut = tmp_path / "cut.mcap"
        cut.write_bytes(data[: max(8, int(len(data) * fraction))])
        got = []
        with SessionReader(cut) as reader:
            assert not reader.complete and reader.damage is not None
            with pytest.raises(RecordingError) as info:
                for m in reader.messages(decode=False):
                    got.append((m.topic, m.log_time))
        assert str(cut) in str(info.value) and "byte" in str(info.value)
        assert got == full[: len(got)]  # a prefix, in order, nothing invented
        assert len(got) >= previous
        previous = counts[fraction] = len(got)
    assert counts[0.0] == 0 and 0 < counts[0.5] < len(full)


def test_truncated_file_within_one_flush_keeps_the_rest(session, tmp_path):
    # the summary (footer) is small: cutting it off loses no message
    path = session[0]
    with SessionReader(path) as reader:
        last_chunk = reader._chunks[-1]
    cut = tmp_path / "cut.mcap"
    end = last_chunk.offset + 9 + last_chunk.length
    cut.write_bytes(path.read_bytes()[:end])
    with SessionReader(cut) as reader:
        got = list(reader.messages(decode=False, errors="ignore"))
        assert "without the MCAP summary and footer" in str(reader.damage)
    assert len(got) == len(_all_messages(path))


def test_flipped_bytes_stop_at_the_damaged_chunk(session, tmp_path):
    path = session[0]
    full = _all_messages(path)
    with SessionReader(path) as reader:
        victim = reader._chunks[len(reader._chunks) // 2]
    data = bytearray(path.read_bytes())
    for k in range(8):  # inside the compressed payload
        data[victim.offset + victim.length - 20 + k] ^= 0xFF
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with SessionReader(bad) as reader:
        got = [(m.topic, m.log_time) for m in reader.messages(decode=False, errors="ignore")]
        assert "corrupted chunk" in str(reader.damage) and str(bad) in str(reader.damage)
        assert f"at byte {victim.offset}" in str(reader.damage)
    assert 0 < len(got) < len(full) and got == full[: len(got)]
    # replay ends there (non-strict) or raises a device error (strict)
    with SessionImu(bad, rate=0) as imu:
        n = sum(1 for _ in imu)
    assert 0 < n < len(session[2])
    with SessionImu(bad, rate=0, strict=True) as imu, pytest.raises(DeviceIOError, match="bad"):
        list(imu)


def test_garbage_length_field_is_reported(session, tmp_path):
    path = session[0]
    with SessionReader(path) as reader:
        victim = reader._chunks[2]
    data = bytearray(path.read_bytes())
    data[victim.offset + 1 : victim.offset + 9] = (2**40).to_bytes(8, "little")
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with SessionReader(bad) as reader:
        assert "runs past the end of the file" in str(reader.damage)
        assert len(list(reader.messages(errors="ignore"))) > 0


def test_not_a_session_is_one_clear_error(tmp_path):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"PK\x03\x04 not an mcap file")
    with pytest.raises(RecordingError, match="junk.mcap: not an MCAP file"):
        SessionReader(junk)
    with pytest.raises(RecordingError, match="cannot open") as info:
        SessionReader(tmp_path / "nope.mcap")
    assert info.value.errno == errno.ENOENT
    assert main(["record", "--imu", "x", "--out", str(junk)]) == 2  # exists, no --force


# ------------------------------------------------------------------------ disk full, card removed
class FailingFile(io.FileIO):
    """A real file whose writes fail after ``budget`` bytes, as a full disk or pulled card does."""

    def __init__(self, path, budget: int, err: int) -> None:
        super().__init__(path, "wb")
        self.budget, self.err = budget, err

    def write(self, data) -> int:
        room = self.budget
        if room <= 0:
            raise OSError(self.err, f"injected {errno.errorcode[self.err]}")
        n = super().write(memoryview(data)[:room])  # a partial write first, like the kernel's
        self.budget -= n
        return n


@pytest.mark.parametrize("err", [errno.ENOSPC, errno.EIO, errno.ENODEV])
def test_write_failure_ends_recording_with_a_readable_file(tmp_path, err):
    path = tmp_path / "s.mcap"
    writer = SessionWriter(path, flush_interval=0.0, opener=lambda p: FailingFile(p, 30_000, err))
    frames = make_frames(200, size=(64, 48))
    written = 0
    with pytest.raises(RecordingError) as info:
        for f in frames:
            writer.write_frame(f)
            written += 1
    assert info.value.errno == err and str(path) in str(info.value)
    with pytest.raises(RecordingError):  # stays failed, fast
        writer.write_frame(frames[0])
    writer.close()  # does not raise again
    assert 0 < written < 200
    with SessionReader(path) as reader:
        got = [m.sequence for m in reader.messages([sch.TOPIC_IMAGE], errors="ignore")]
        assert "without the MCAP summary" in str(reader.damage)  # cut cleanly at a chunk
    assert got == list(range(written))  # every frame that returned before the failure
    assert writer.counts[sch.TOPIC_IMAGE] == len(got)  # counted = in the file
    exposures = sum(f.exposure_s is not None for f in frames[: len(got)])
    assert writer.counts[sch.TOPIC_EXPOSURE] in (exposures, exposures + 1)  # its frame's cut


def test_messages_cut_off_with_the_failed_chunk_are_not_counted(tmp_path):
    # nothing is flushed before close (long interval, big chunks): the failing final write
    # loses every message, and the writer must not claim them as written
    path = tmp_path / "s.mcap"
    writer = SessionWriter(
        path, flush_interval=3600.0, opener=lambda p: FailingFile(p, 3000, errno.ENOSPC)
    )
    for f in make_frames(20):
        writer.write_frame(f)
    assert writer.counts[sch.TOPIC_IMAGE] == 20  # accepted, still in the chunk in memory
    with pytest.raises(RecordingError, match="cannot write the summary") as info:
        writer.close()
    assert info.value.errno == errno.ENOSPC
    with SessionReader(path) as reader:
        got = list(reader.messages(errors="ignore"))
    assert got == [] and sum(writer.counts.values()) == 0


def test_header_write_failure_closes_the_file(tmp_path):
    opened = []

    def opener(p):
        opened.append(FailingFile(p, 10, errno.ENOSPC))
        return opened[0]

    with pytest.raises(RecordingError, match="cannot write the recording header") as info:
        SessionWriter(tmp_path / "s.mcap", opener=opener)
    assert info.value.errno == errno.ENOSPC and opened[0].closed


# ------------------------------------------------------------------------ pacing, options
def test_replay_pace_and_timeout(tmp_path, monkeypatch):
    clock = fake_clock.install(monkeypatch)  # the pace clock: the schedule is checked exactly
    path = tmp_path / "s.mcap"
    write_session(path, make_frames(10))  # 0.3 s of frames
    cam = SessionCamera(path, rate=1.0)
    with cam:
        t = clock()
        first = cam.read(1.0)
        assert first.seq == 0
        rest = list(cam)
        elapsed = clock() - t
    assert len(rest) == 9 and elapsed == pytest.approx(0.3, abs=1e-6)  # 9 gaps of 33.3 ms
    # at a tenth of the pace the next frame is 333 ms away: a poll and a short read time out
    with SessionCamera(path, rate=0.1) as slow:
        assert slow.read(1.0).seq == 0
        t = clock()
        assert slow.read(0.0) is None and slow.read(0.05) is None
        assert clock() - t == pytest.approx(0.05)  # each on its own timeout
        assert slow.read(1.0).seq == 1 and clock() - t == pytest.approx(1 / 3, abs=1e-6)
    slept = len(clock.slept)
    with SessionCamera(path, rate=0) as cam:
        assert len(list(cam)) == 10
    assert len(clock.slept) == slept  # not paced: no wait at all


def test_uri_options(tmp_path, session):
    from hal.uri import DeviceUri

    path = session[0]
    cam = SessionCamera(DeviceUri.parse(f"file://{path}?rate=0&strict=1"))
    assert (cam.rate, cam.strict) == (0.0, True)
    with pytest.raises(ValueError, match="unknown option"):
        SessionImu(DeviceUri.parse(f"file://{path}?speed=2"))
    with pytest.raises(ValueError, match="rate"):
        SessionGps(path, rate=-1)


# ------------------------------------------------------------------------ omnihelm record
@pytest.fixture
def session_backends(monkeypatch):
    """``session:`` URIs open the replay classes directly (no file: backend needed)."""
    for table, cls in (
        (hal.camera, "SessionCamera"),
        (hal.imu, "SessionImu"),
        (hal.gps, "SessionGps"),
    ):
        monkeypatch.setitem(table.BACKENDS, "session", ("hal.recording.replay", cls))


def test_record_command_records_what_the_devices_give(tmp_path, session, session_backends, capsys):
    src, frames, imu, fixes = session
    out = tmp_path / "out.mcap"
    status = main(
        ["record", "--camera", f"session://{src}?rate=0", "--imu", f"session://{src}?rate=0",
         "--gps", f"session://{src}?rate=0", "--out", str(out), "--json"]
    )  # fmt: skip
    summary = json.loads(capsys.readouterr().out)
    assert status == 0, summary
    assert summary["read"] == {"camera": 12, "imu": 90, "gps": 3}
    assert summary["messages"][sch.TOPIC_IMAGE] == 12 and summary["dropped"] == {}
    assert summary["bytes"] == out.stat().st_size
    assert_frames_equal(replay_all(SessionCamera(out, rate=0)), frames)
    assert replay_all(SessionImu(out, rate=0)) == imu
    assert replay_all(SessionGps(out, rate=0)) == fixes
    with SessionReader(out) as reader:
        assert reader.complete and reader.device["imu"]["uri"].startswith("session://")
    assert main(["record", "--out", str(tmp_path / "x.mcap")]) == 2  # no device


def test_record_keeps_going_after_a_device_fault(tmp_path, session, session_backends, capsys):
    src = session[0]
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(src.read_bytes()[: src.stat().st_size // 2])
    out = tmp_path / "out.mcap"
    status = main(
        ["record", "--imu", f"session://{cut}?rate=0&strict=1", "--camera",
         f"session://{src}?rate=0", "--out", str(out), "--json"]
    )  # fmt: skip
    summary = json.loads(capsys.readouterr().out)
    assert status == 1
    assert "cut.mcap" in summary["faults"]["imu"] and summary["read"]["camera"] == 12
    assert 0 < summary["read"]["imu"] < 90
    assert len(replay_all(SessionCamera(out, rate=0))) == 12


def test_record_survives_a_full_disk_and_keeps_reading(tmp_path, session):
    src, frames, imu, _ = session
    out = tmp_path / "out.mcap"
    writer = SessionWriter(
        out, flush_interval=0.0, opener=lambda p: FailingFile(p, 6000, errno.ENOSPC)
    )
    devices = {"camera": SessionCamera(src, rate=0), "imu": SessionImu(src, rate=0)}
    for d in devices.values():
        d.open()
    summary = record_session(devices, writer)
    writer.close()
    assert "ENOSPC" in summary.error and str(out) in summary.error
    assert summary.read == {"camera": 12, "imu": 90}  # the sensors were read to the end
    assert sum(summary.unrecorded.values()) > 0
    with SessionReader(out) as reader:
        got = list(reader.messages(errors="ignore"))  # readable
        assert "without the MCAP summary" in str(reader.damage)
    # what the summary says was written is what the file holds
    assert Counter(m.topic for m in got) == summary.messages and len(got) > 0


def test_record_stops_on_request_and_buffers_drop_the_oldest(tmp_path, session):
    src = session[0]
    writer = SessionWriter(tmp_path / "out.mcap")
    stop = threading.Event()
    cam = SessionCamera(src, rate=0.05)  # 20x slower than recorded: runs ~8 s
    cam.open()
    asked: list[float] = []
    read = cam.read

    def read_then_ask_stop(timeout=None):
        # the stop is asked from the stream's reader thread once the first frame is read (not
        # after a wall-clock delay, which a loaded machine stretches)
        frame = read(timeout)
        if frame is not None and not asked:
            asked.append(time.monotonic())
            stop.set()
        return frame

    cam.read = read_then_ask_stop
    summary = record_session({"camera": cam}, writer, stop=stop, config=RecordConfig())
    writer.close()
    # the stop ended it, not the source's end (12 frames, ~7 s at this pace): fewer read; no
    # wall-clock bound (a loaded machine stretches it), pytest's timeout is the hang guard
    assert asked
    assert 1 <= summary.read["camera"] < 12
    # what was read before the stop was written, none lost in the buffer
    assert summary.messages[sch.TOPIC_IMAGE] == summary.read["camera"]
    buffers = _Buffers({"imu": 3})
    for s in make_imu(5):
        buffers.put("imu", s)
    assert buffers.dropped["imu"] == 2
    assert [buffers.take(0)[1].t_host_ns for _ in range(3)] == [
        s.t_host_ns for s in make_imu(5)[2:]
    ]


def test_copy_of_session_is_independent(tmp_path, session):
    # two readers on one file (camera + imu replay together) do not disturb each other
    path = tmp_path / "s.mcap"
    shutil.copy(session[0], path)
    with SessionCamera(path, rate=0) as cam, SessionImu(path, rate=0) as imu:
        pairs = [(cam.read(), imu.read()) for _ in range(5)]
    assert [p[0].seq for p in pairs] == list(range(5))
    assert [p[1] for p in pairs] == session[2][:5]


def test_record_duration_ends_the_recording(tmp_path, session, session_backends, capsys):
    out = tmp_path / "out.mcap"
    t = time.monotonic()
    status = main(
        ["record", "--camera", f"session://{session[0]}?rate=0.05", "--out", str(out),
         "--duration", "0.4"]
    )  # fmt: skip
    text = capsys.readouterr().out
    # at least the duration; that it ended there, not at the source's end (12 frames, ~7 s at
    # this pace), is the message count below (a wall-clock bound is stretched by a loaded
    # machine; pytest's timeout is the hang guard)
    assert status == 0 and time.monotonic() - t >= 0.4
    assert f"{out}:" in text and "/camera/image/compressed" in text
    with SessionReader(out) as reader:
        assert reader.complete and 0 < len(list(reader.messages())) < 12
    assert main(["record", "--camera", "x", "--out", str(tmp_path / "y"), "--duration", "0"]) == 2


def test_real_data_round_trips_exactly(tmp_path, shared_data):
    """A real catadioptric image, 3 s of a real IMU and the fixes of real NMEA logs."""
    image = cv2.imread(
        str(shared_data / "catadioptric/indoor_lab_catadioptric_1920x1080.jpg"),
        cv2.IMREAD_GRAYSCALE,
    )
    crop = np.ascontiguousarray(image[:, 300 : 1920 - 320])  # the calibrated 1080x1300 crop
    frames = [Frame(np.roll(crop, i, axis=1).copy(), i, T0 + i * 10**8, None) for i in range(2)]
    rows = np.loadtxt(shared_data / "imu/sensor_data.csv", delimiter=",", skiprows=1, max_rows=300)
    imu = [
        ImuSample(
            gyro=tuple(float(v) for v in np.deg2rad(r[1:4])),
            accel=tuple(float(v) for v in r[4:7] * 9.80665),
            t_host_ns=T0 + round(r[0] * 1e9),
            t_device_ns=round(r[0] * 1e9),
        )
        for r in rows
    ]
    fixes: list[GpsFix] = []
    try:
        from hal.gps.nmea import NmeaDecoder
    except ImportError:
        pass
    else:
        for name in ("ait250.log", "beidou-bd.log"):
            decoder = NmeaDecoder(clock=iter(range(T0, T0 + 10**12, 10**6)).__next__)
            lines = (shared_data / "nmea" / name).read_bytes().splitlines(keepends=True)
            fixes += [f for f in decoder.decode_lines(lines) if isinstance(f, GpsFix)]
        fixes.sort(key=lambda f: f.t_host_ns)
        assert any(f.lat is not None for f in fixes)
    path = tmp_path / "real.mcap"
    write_session(path, frames, imu, fixes)
    assert_frames_equal(replay_all(SessionCamera(path, rate=0)), frames)
    assert replay_all(SessionImu(path, rate=0)) == imu
    assert replay_all(SessionGps(path, rate=0)) == fixes


def test_fix_detail_carries_every_gpsfix_field():
    # a field added to GpsFix must reach /gps/fix_detail, or replay would lose it silently
    import dataclasses

    from hal.recording.writer import fix_to_json

    fields = {f.name for f in dataclasses.fields(GpsFix)}
    assert set(fix_to_json(make_fixes(2)[1])) == fields


# ------------------------------------------------------------------------ format 1 files
FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "recording"


def test_a_format_1_recording_still_replays_exactly():
    # written by the format 1 writer (commit f83d5ac) from this module's generators: two frames
    # on the camera's clock and one without, IMU with clock gaps, a fix before and after UTC
    path = FIXTURES / "v1-session.mcap"
    frames = make_frames(2, size=(16, 12)) + [
        Frame(f.image, f.seq + 2, f.t_host_ns + 10**8, None) for f in make_frames(1, size=(16, 12))
    ]
    frames = [replace(f, exposure_s=None) for f in frames]  # format 1 recorded none
    with SessionReader(path) as reader:
        assert reader.format_version == "1"
        topics = Counter(m.topic for m in reader.messages(decode=False))
    assert topics[sch.TOPIC_IMAGE] == 3 and sch.TOPIC_CLOCK_EXCEPTIONS not in topics
    assert_frames_equal(replay_all(SessionCamera(path, rate=0)), frames)
    assert replay_all(SessionImu(path, rate=0)) == make_imu(10)
    assert replay_all(SessionGps(path, rate=0)) == make_fixes(2)


def test_clock_exceptions_keep_replay_exact_and_each_topic_has_one_channel(tmp_path):
    frames = make_frames(3)
    frames += [Frame(f.image, f.seq + 3, f.t_host_ns + 10**8, None) for f in make_frames(2)]
    path = tmp_path / "s.mcap"
    write_session(path, frames, make_imu(20), make_fixes(3))
    assert_frames_equal(replay_all(SessionCamera(path, rate=0)), frames)
    assert replay_all(SessionImu(path, rate=0)) == make_imu(20)
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    topics = Counter(c.topic for c in summary.channels.values())
    assert set(topics.values()) == {1}, topics  # the GPS topics too, before and after the fix
    meta = {c.topic: c.metadata for c in summary.channels.values()}
    assert meta[sch.TOPIC_IMAGE]["omnihelm.clock"] == "device"
    assert int(meta[sch.TOPIC_IMAGE]["omnihelm.clock.offset_ns"]) == 5_000_000
    assert meta[sch.TOPIC_FIX]["omnihelm.clock"] == "host"
    with SessionReader(path) as reader:
        gaps = [m.message for m in reader.messages([sch.TOPIC_CLOCK_EXCEPTIONS])]
    assert [g["device"] for g in gaps].count("camera") == 2

"""The daemon end to end on the HAL's mocks: stage protocol, degradation, reconnects, replay.

Sensors are the simulator (small frames, unpaced where the test needs determinism), the fake
DepthAI SDK (a cable pulled mid-run), the fake I2C adapter (NACK bursts) and NMEA logs with
garbage; the daemon runs in-process with a list sink instead of stdout.
"""

from __future__ import annotations

import sys
import threading

import pytest

from device.config import SupervisorConfig, load_config
from device.daemon import FRAME, PLACE_CHANGE, StageSlot
from device.runtime import run
from device.supervisor import OK, SupervisedDevice
from tests.fakes import fake_depthai
from tests.fakes.fake_depthai import Board

SIM = "sim:?building=1&walk=route&frames=12&fps=10&size=160x120&rate=0"
NOENV = {"OMNIHELM_CONFIG": "/nonexistent/omnihelm.toml"}


class ListSink:
    name = "list"

    def __init__(self, on_event=None):
        self.events = []
        self.on_event = on_event

    def emit(self, event, line):
        self.events.append(event)
        if self.on_event is not None:
            self.on_event(event)

    def close(self):
        pass

    def of(self, kind):
        return [e for e in self.events if e["type"] == kind]


def _config(**cli):
    base = {("sinks", "stdout"): False, ("speech", "enabled"): False}
    base.update({tuple(k.split("__")): v for k, v in cli.items()})
    return load_config(base, env=NOENV)


class MeanStage:
    """A test stage: the mean grey of the frame as a 'pose' x (it exercises the protocol)."""

    name = "odometry"

    def __init__(self):
        self.warmed = False
        self.imu_counts = []

    def warm_up(self):
        self.warmed = True

    def process(self, work):
        self.imu_counts.append(len(work.imu))
        x = float(work.frame.image.mean())
        work.events.append(
            {
                "type": "pose",
                "seq": work.frame.seq,
                "position": [x, 0.0, 0.0],
                "orientation": [1.0, 0.0, 0.0, 0.0],
                "ok": True,
            }
        )


class EveryFifthChanges:
    name = "place"

    def warm_up(self):
        pass

    def process(self, work):
        if work.frame.seq % 5 == 0:
            work.place_changed = True
            work.events.append(
                {"type": "place", "category": "room", "confidence": 1.0, "previous": None}
            )


class CountLayout:
    name = "layout"

    def __init__(self):
        self.seqs = []

    def warm_up(self):
        pass

    def process(self, work):
        self.seqs.append(work.frame.seq)
        work.events.append({"type": "layout", "summary": f"frame {work.frame.seq}"})


def test_stages_run_in_order_layout_only_on_place_change():
    sink = ListSink()
    odo, layout = MeanStage(), CountLayout()
    slots = [
        StageSlot("odometry", odo, FRAME),
        StageSlot("place", EveryFifthChanges(), FRAME),
        StageSlot("layout", layout, PLACE_CHANGE),
    ]
    session = run(
        _config(devices__camera=SIM, devices__imu=SIM, devices__gps=SIM),
        extra_sinks=[sink],
        slots=slots,
        health_events=False,
    )
    assert session.stats.exit_status == 0 and session.stats.reason == "the sources ended"
    assert odo.warmed
    poses = sink.of("pose")
    assert [e["seq"] for e in poses] == list(range(12))  # unpaced: every frame, in order
    assert layout.seqs == [0, 5, 10]
    assert len(sink.of("layout")) == 3 and len(sink.of("place")) == 3
    # IMU samples between frames reach the stages (200 Hz at 10 fps: about 20 per frame)
    assert sum(odo.imu_counts[1:]) / len(odo.imu_counts[1:]) == pytest.approx(20, abs=2)
    # every stage event carries its frame's time
    assert all(isinstance(e["t_ns"], int) for e in sink.events)


def test_empty_slots_emit_nothing_and_health_says_why():
    sink = ListSink()
    session = run(
        _config(devices__camera=SIM, devices__imu="", devices__gps=""),
        extra_sinks=[sink],
        slots=[StageSlot("odometry", None, FRAME, "not built")],
    )
    assert session.stats.frames == 12
    assert not sink.of("pose")
    health = sink.of("health")[-1]
    assert health["stages"]["odometry"] == {"state": "missing", "reason": "not built"}
    assert set(health["sensors"]) == {"camera"}


def test_replay_free_run_is_deterministic_across_runs():
    outs = []
    for _ in range(2):
        sink = ListSink()
        run(
            _config(devices__camera=SIM, devices__imu=SIM, devices__gps=SIM),
            extra_sinks=[sink],
            slots=[StageSlot("odometry", MeanStage(), FRAME)],
            health_events=False,
        )
        outs.append([(e["type"], e.get("seq"), e.get("position")) for e in sink.events])
    assert outs[0] == outs[1] and len(outs[0]) >= 12


def test_camera_cable_pulled_and_plugged_back(monkeypatch):
    board = Board("14442C10D13EABCE00", frames_before_error=8)
    monkeypatch.setitem(sys.modules, "depthai", fake_depthai.make([board]))

    def replug(event):
        if event["type"] == "error" and event["source"] == "camera":
            board.frames_before_error = None  # the cable is back in

    sink = ListSink(replug)
    config = _config(
        devices__camera="depthai://14442C10D13EABCE00?width=320&height=200&fps=50",
        devices__imu="",
        devices__gps="",
        daemon__max_frames="20",
        supervisor__backoff_initial_s="0.05",
        daemon__health_interval_s="0.2",
    )
    session = run(config, extra_sinks=[sink], slots=[StageSlot("odometry", MeanStage(), FRAME)])
    assert session.stats.exit_status == 0
    assert session.stats.frames == 20  # it went on after the reconnect
    errors = sink.of("error")
    # the SDK reports a lost board at our get() as a closed queue (hal.depthai_board)
    assert errors and "14442C10D13EABCE00" in errors[0]["message"]
    assert "device lost" in errors[0]["message"]
    last = sink.of("health")[-1]["sensors"]["camera"]
    assert last["state"] == OK and last["failures"] == 1 and last["reopens"] == 1
    # the fake board runs on a virtual clock, faster than the pipeline: the daemon keeps the
    # newest frame, so which of the reopened board's frames it sees depends on the load; the
    # first session's frames come first, and poses go on after the reopen
    seqs = [e["seq"] for e in sink.of("pose")]
    assert len(seqs) == 20 and seqs[0] < 8, seqs


def test_camera_that_never_comes_back_exits_1(monkeypatch):
    board = Board("14442C10D13EABCE00", frames_before_error=3)
    monkeypatch.setitem(sys.modules, "depthai", fake_depthai.make([board]))
    sink = ListSink()
    config = _config(
        devices__camera="depthai://14442C10D13EABCE00?width=320&height=200&fps=50",
        devices__imu="",
        devices__gps="",
        supervisor__backoff_initial_s="0.01",
        supervisor__backoff_max_s="0.02",
        supervisor__max_failures="3",
    )
    session = run(config, extra_sinks=[sink], slots=[])
    assert session.stats.exit_status == 1
    assert "camera: failed past the limit" in session.stats.reason
    assert len(sink.of("error")) >= 3


def test_gps_garbage_is_skipped_and_the_rest_goes_on(tmp_path):
    good = (
        "$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47\r\n"
        "$GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W*6A\r\n"
    )
    junk = "\x00\xff$GPGGA,12,,garbage*00\r\nnot nmea at all\r\n$GPRMC,,,,*FF\r\n\x07\x07\r\n"
    log = tmp_path / "garbage.nmea"
    log.write_bytes((junk * 20 + good + junk * 20).encode("latin-1"))
    sink = ListSink()
    config = _config(devices__camera=SIM, devices__imu="", devices__gps=f"file://{log}?rate=0")
    session = run(
        config,
        extra_sinks=[sink],
        slots=[StageSlot("odometry", MeanStage(), FRAME)],
        health_events=False,
    )
    assert session.stats.exit_status == 0 and session.stats.frames == 12
    fixes = sink.of("gps")
    assert len(fixes) == 1  # the one good epoch, nothing made up from the garbage
    assert fixes[0]["lat"] == pytest.approx(48 + 7.038 / 60) and fixes[0]["lon"] == pytest.approx(
        11 + 31 / 60
    )


def test_imu_nack_burst_is_reopened(monkeypatch):
    """The real MPU-6050 driver over the fake I2C adapter: a NACK burst too long for the
    driver's retries is a fault; the supervisor reopens the chip and samples resume."""
    from hal.imu import open_imu
    from tests.fakes.fake_i2c import FakeI2CAdapter, FakeMpu6050

    G = 9.80665
    chip = FakeMpu6050([((0.01, 0.0, 0.0), (0.0, 0.0, G), 25.0)] * 100000)
    adapter = FakeI2CAdapter("/dev/i2c-1", {0x68: chip}).install(monkeypatch)
    errors = []
    dev = SupervisedDevice(
        "imu",
        lambda: open_imu("i2c:///dev/i2c-1?address=0x68&rate=200"),
        SupervisorConfig(backoff_initial_s=0.01, backoff_max_s=0.02),
        on_error=lambda k, m: errors.append(m),
    )
    dev.open()
    got = [dev.read(1.0) for _ in range(5)]
    assert all(s is not None for s in got)
    adapter.nack(50)  # a burst far past the driver's retries
    samples = []
    for _ in range(400):
        s = dev.read(0.05)
        if s is not None and errors:
            samples.append(s)
        if len(samples) >= 5:
            break
    dev.close()
    assert errors, "the burst should have been a fault"
    assert dev.total_failures >= 1 and dev.reopens >= 1
    assert len(samples) == 5 and samples[-1].accel[2] == pytest.approx(G, abs=0.01)


def test_stop_event_ends_a_live_run():
    live = "sim:?building=1&walk=route&frames=300&fps=10&size=160x120&rate=1"
    stop = threading.Event()
    sink = ListSink(lambda e: stop.set() if e["type"] == "pose" and e["seq"] >= 3 else None)
    session = run(
        _config(devices__camera=live, devices__imu=live, devices__gps=live),
        stop=stop,
        extra_sinks=[sink],
        slots=[StageSlot("odometry", MeanStage(), FRAME)],
    )
    assert session.stats.reason == "stopped by a signal"
    assert 4 <= session.stats.frames < 300


class FailsOnFrame3:
    name = "odometry"

    def warm_up(self):
        pass

    def process(self, work):
        if work.frame.seq == 3:
            raise ValueError("frame time is not after the previous one")
        work.events.append(
            {
                "type": "pose",
                "seq": work.frame.seq,
                "position": [0.0, 0.0, 0.0],
                "orientation": [1.0, 0.0, 0.0, 0.0],
                "ok": True,
            }
        )


def test_a_stage_failing_on_one_frame_is_an_error_event_and_the_run_goes_on():
    sink = ListSink()
    session = run(
        _config(devices__camera=SIM, devices__imu="", devices__gps=""),
        extra_sinks=[sink],
        slots=[StageSlot("odometry", FailsOnFrame3(), FRAME)],
        health_events=False,
    )
    assert session.stats.frames == 12
    assert [e["seq"] for e in sink.of("pose")] == [s for s in range(12) if s != 3]
    (error,) = sink.of("error")
    assert error["source"] == "stage odometry" and "not after" in error["message"]


def test_recorded_poses_are_pose_stamped(tmp_path):
    from hal.recording import SessionReader

    rec = tmp_path / "poses.mcap"
    run(
        _config(devices__camera=SIM, devices__imu="", devices__gps="", record__path=str(rec)),
        slots=[StageSlot("odometry", MeanStage(), FRAME)],
        health_events=False,
    )
    with SessionReader(rec) as reader:
        poses = [m for m in reader.messages() if m.topic == "/pipeline/pose"]
    assert len(poses) == 12 and poses[0].schema == "geometry_msgs/msg/PoseStamped"
    p = poses[3].message.pose
    assert p.orientation.w == 1.0 and p.position.x > 0 and p.position.y == 0.0


def test_record_images_false_keeps_results_only_and_old_sessions_go_at_the_start(tmp_path):
    import os

    from mcap.writer import Writer

    from hal.recording import SessionReader

    old = tmp_path / "old.mcap"
    with open(old, "wb") as fh:  # an omnihelm session's start: retention removes only those
        Writer(fh).start(profile="ros2", library="omnihelm-session/2")
    os.utime(old, (0, 0))  # 1970: past any keep_days
    rec = tmp_path / "results.mcap"
    run(
        _config(
            devices__camera=SIM,
            devices__imu="",
            devices__gps="",
            record__path=str(rec),
            record__images="false",
            record__keep_days="1",
        ),
        slots=[StageSlot("odometry", MeanStage(), FRAME)],
        health_events=False,
    )
    assert not old.exists() and rec.exists()
    with SessionReader(rec) as reader:
        topics = {m.topic for m in reader.messages()}
    assert "/pipeline/pose" in topics and "/camera/image/compressed" not in topics

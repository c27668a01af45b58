"""The record loop with paced (live) and unpaced (file/sim at rate=0) devices.

Synthetic devices (small :class:`hal.device.Device` subclasses) go through the real record loop
(``record_session``) into a real :class:`SessionWriter`; the file is read back in file order.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from device.commands.record import RecordConfig, record_session
from hal.camera import open_camera
from hal.device import Device
from hal.gps import open_gps
from hal.imu import open_imu
from hal.recording import SessionImu, SessionWriter
from hal.recording import schemas as sch
from hal.stream import _Queues as _Buffers
from hal.types import Frame, GpsFix, ImuSample

T0 = 1_000_000_000  # synthetic host ns of the first sample (a replay's recorded clock)
MS = 1_000_000


def frame(i: int, t_ns: int) -> Frame:
    image = np.full((6, 8), i % 256, dtype=np.uint8)
    return Frame(image, i, t_ns, t_ns)


def imu(i: int, t_ns: int) -> ImuSample:
    return ImuSample((i * 1e-3, 0.0, 0.0), (0.0, 0.0, 9.81), t_ns, t_ns)


def fix(i: int, t_ns: int) -> GpsFix:
    return GpsFix(t_ns, lat=48.0 + i * 1e-6, lon=11.0, mode=3, sats=8, sentences=("$GPGGA*00",))


class Synthetic(Device):
    """``n`` samples made by ``make(i, t_host_ns)``, each after ``delay`` s of work.

    ``stamps``: "recorded" stamps sample ``i`` at ``T0 + offset + i * period`` (a replay);
    "now" stamps it at the host clock when it is read (a live sensor), then paces ``period``.
    ``n`` None: endless; ``silent``: never gives a sample (a stalled source).
    """

    def __init__(self, make, n, period_ns, *, realtime, delay=0.0, stamps="recorded", offset=0):
        super().__init__()
        self.make, self.n, self.period_ns, self.delay = make, n, period_ns, delay
        self.realtime, self.stamps, self.offset = realtime, stamps, offset
        self.given: list = []
        self.silent = False

    def _open(self) -> None:
        self.i = 0
        self.next_ns = time.monotonic_ns()

    def _close(self) -> None:
        pass

    def _read(self, timeout):
        if self.n is not None and self.i >= self.n:
            raise EOFError
        if self.silent:
            time.sleep(timeout)
            return None
        if self.stamps == "now":
            wait = (self.next_ns - time.monotonic_ns()) / 1e9
            if wait > 0:
                time.sleep(wait)
            self.next_ns += self.period_ns
            t = time.monotonic_ns()
        else:
            if self.delay:
                time.sleep(self.delay)
            t = T0 + self.offset + self.i * self.period_ns
        sample = self.make(self.i, t)
        self.i += 1
        self.given.append(sample)
        return sample


def record(tmp_path: Path, devices: dict, **kw):
    for device in devices.values():
        device.open()
    out = tmp_path / "out.mcap"
    with SessionWriter(out) as writer:
        summary = record_session(devices, writer, **kw)
    with open(out, "rb") as f:
        in_file_order = [
            (m.log_time, c.topic) for _, c, m in make_reader(f).iter_messages(log_time_order=False)
        ]
    return summary, out, in_file_order


def test_unpaced_devices_lose_nothing_and_are_merged_in_time_order(tmp_path):
    # a slow camera, a fast IMU and a GPS, all unpaced, behind tiny buffers: without waiting the
    # IMU would overrun its 4 samples thousands of times while the camera works
    devices = {
        "camera": Synthetic(frame, 40, 33 * MS, realtime=False, delay=0.005),
        "imu": Synthetic(imu, 300, 5 * MS, realtime=False, offset=1),
        "gps": Synthetic(fix, 3, 500 * MS, realtime=False, offset=2),
    }
    config = RecordConfig(buffer={"camera": 2, "imu": 4, "gps": 1})
    summary, out, in_file_order = record(tmp_path, devices, config=config)
    assert summary.dropped == {} and summary.faults == {} and summary.error is None
    assert summary.read == {"camera": 40, "imu": 300, "gps": 3}
    assert summary.messages[sch.TOPIC_IMAGE] == 40
    times = [t for t, _ in in_file_order]
    assert times == sorted(times), "file order is not host-time order"
    topics = {topic for _, topic in in_file_order}
    assert sch.TOPIC_IMAGE in topics and len(in_file_order) >= 40 + 300 + 3
    with SessionImu(out, rate=0) as replay:
        assert list(replay) == devices["imu"].given  # every sample, unchanged


def test_realtime_devices_still_drop_the_oldest_and_count_it(tmp_path):
    # a live IMU giving samples faster than they can be written: it does not wait, so its
    # 4-sample buffer overflows; what was read is either written or counted as dropped
    devices = {
        "camera": Synthetic(frame, 20, 33 * MS, realtime=True),
        "imu": Synthetic(imu, 20_000, 5 * MS, realtime=True, offset=1),
    }
    config = RecordConfig(buffer={"camera": 30, "imu": 4, "gps": 16})
    summary, _, _ = record(tmp_path, devices, config=config)
    assert summary.read == {"camera": 20, "imu": 20_000}
    assert summary.dropped.get("imu", 0) > 0
    assert summary.messages[sch.TOPIC_IMU] + summary.dropped["imu"] == 20_000


def test_mixed_live_sensor_is_not_held_back_by_an_unpaced_one(tmp_path):
    # an unpaced camera that takes 300 ms per frame and a live 200 Hz IMU (stamped now, newer than
    # every frame): waiting for the camera's next frame before writing the IMU would overrun
    # the IMU's 30 samples (150 ms) by about 30 samples every frame; a full live buffer is
    # written at once instead. A loaded CI machine may stall the writer once in a while, so a
    # few drops are tolerated: far fewer than waiting would cause.
    devices = {
        "camera": Synthetic(frame, 6, 33 * MS, realtime=False, delay=0.3),
        "imu": Synthetic(imu, 360, 5 * MS, realtime=True, stamps="now"),
    }
    config = RecordConfig(buffer={"camera": 2, "imu": 30, "gps": 16})
    summary, _, in_file_order = record(tmp_path, devices, config=config)
    assert set(summary.dropped) <= {"imu"} and summary.dropped.get("imu", 0) <= 10, summary
    assert summary.read == {"camera": 6, "imu": 360}
    assert summary.messages[sch.TOPIC_IMAGE] == 6
    assert summary.messages[sch.TOPIC_IMU] + summary.dropped.get("imu", 0) == 360
    frame_times = [t for t, topic in in_file_order if topic == sch.TOPIC_IMAGE]
    assert frame_times == [T0 + i * 33 * MS for i in range(6)]


def test_stop_ends_a_recording_blocked_on_a_stalled_unpaced_device(tmp_path):
    # the merge waits for the silent camera; the endless IMU waits for room: a stop still ends
    # it promptly, and every sample read is written
    camera = Synthetic(frame, 10, 33 * MS, realtime=False)
    camera.silent = True
    devices = {"camera": camera, "imu": Synthetic(imu, None, 5 * MS, realtime=False)}
    stop = threading.Event()
    threading.Timer(0.3, stop.set).start()
    t = time.monotonic()
    config = RecordConfig(buffer={"camera": 2, "imu": 8, "gps": 16}, read_timeout=0.05)
    summary, _, in_file_order = record(tmp_path, devices, stop=stop, config=config)
    assert time.monotonic() - t < 2.0
    assert summary.dropped == {} and summary.read.get("camera", 0) == 0
    assert 8 <= summary.read["imu"] <= 10  # filled its buffer, then waited (+1 at the stop)
    assert summary.messages[sch.TOPIC_IMU] == summary.read["imu"]
    times = [t for t, _ in in_file_order]
    assert times == sorted(times)


def test_buffers_merge_waits_for_every_running_unpaced_device():
    stop = threading.Event()
    b = _Buffers(
        {"camera": 2, "imu": 2, "gps": 2},
        realtime={"camera": False, "imu": False, "gps": True},
        stop=stop,
        poll=0.01,
    )
    b.end("gps")
    b.put("imu", imu(0, 10))
    b.put("imu", imu(1, 20))
    assert b.take(0.05) is None  # the camera may still give an older sample
    b.put("camera", frame(0, 15))
    assert [b.take(0)[1].t_host_ns for _ in range(2)] == [10, 15]
    assert b.take(0.02) is None  # the camera is empty again, not ended
    b.end("camera")
    assert b.take(0)[1].t_host_ns == 20
    # a full unpaced buffer makes put wait (no drop) until the writer takes one...
    b.put("imu", imu(2, 30))
    b.put("imu", imu(3, 40))
    putter = threading.Thread(target=b.put, args=("imu", imu(4, 50)))
    putter.start()
    putter.join(0.1)
    assert putter.is_alive()
    assert b.take(0)[1].t_host_ns == 30
    putter.join(1.0)
    assert not putter.is_alive()
    # ...or until the stop, when the sample goes in one past the bound
    putter = threading.Thread(target=b.put, args=("imu", imu(5, 60)))
    putter.start()
    putter.join(0.05)
    assert putter.is_alive()
    stop.set()
    putter.join(1.0)
    assert not putter.is_alive()
    assert [b.take(0)[1].t_host_ns for _ in range(3)] == [40, 50, 60]
    assert b.take(0) is None and b.dropped == {}


@pytest.mark.parametrize("rate, realtime", [("0", False), ("1", True), ("0.5", True)])
def test_backends_say_whether_they_are_paced(tmp_path, rate, realtime):
    csv = tmp_path / "imu.csv"
    csv.write_text("t_ns,gx,gy,gz,ax,ay,az\n0,0,0,0,0,0,9.81\n")
    nmea = tmp_path / "log.nmea"
    nmea.write_text("")
    session = tmp_path / "s.mcap"
    SessionWriter(session).close()
    devices = [
        open_camera(f"sim:?rate={rate}"),
        open_imu(f"sim:?rate={rate}"),
        open_gps(f"sim:?rate={rate}"),
        open_camera(f"file://{tmp_path}?rate={rate}"),  # a folder of images
        open_camera(f"file://{session}?rate={rate}"),
        open_imu(f"file://{csv}?rate={rate}"),
        open_imu(f"file://{session}?rate={rate}"),
        open_gps(f"file://{nmea}?rate={rate}"),
        open_gps(f"file://{session}?rate={rate}"),
    ]
    assert [d.realtime for d in devices] == [realtime] * len(devices), devices

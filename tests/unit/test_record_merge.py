"""The record loop with paced (live) and unpaced (file/sim at rate=0) devices.

Synthetic devices (small :class:`hal.device.Device` subclasses) go through the real record loop
(``record_session``) into a real :class:`SessionWriter`; the file is read back in file order.
"""

from __future__ import annotations

import json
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
    """``n`` samples made by ``make(i, T0 + offset + i * period)`` (a replay's recorded clock).

    Nothing here sleeps: ``permits`` (a Semaphore) lets it give one sample per permit, ``gate``
    (an Event) holds sample ``gate_at`` back until it is set (a stalled source), ``silent``
    never gives a sample; ``read`` returns None on its timeout meanwhile. ``n`` None: endless.
    ``ended`` is set at the end; ``given`` holds what it gave.
    """

    def __init__(
        self, make, n, period_ns, *, realtime, offset=0, permits=None, gate=None, gate_at=0
    ):
        super().__init__()
        self.make, self.n, self.period_ns, self.offset = make, n, period_ns, offset
        self.realtime, self.permits, self.gate, self.gate_at = realtime, permits, gate, gate_at
        self.given: list = []
        self.silent = False
        self.ended = threading.Event()
        self.gate_timed_out = False

    def _open(self) -> None:
        self.i = 0

    def _close(self) -> None:
        pass

    def _read(self, timeout):
        wait = 10.0 if timeout is None else timeout
        if self.n is not None and self.i >= self.n:
            self.ended.set()
            raise EOFError
        if self.silent:
            threading.Event().wait(wait)  # a stalled source: nothing before the timeout
            return None
        if self.gate is not None and self.i == self.gate_at and not self.gate.wait(wait):
            return None
        if self.permits is not None and not self.permits.acquire(timeout=wait):
            return None
        sample = self.make(self.i, T0 + self.offset + self.i * self.period_ns)
        self.i += 1
        self.given.append(sample)
        return sample


class Writer(SessionWriter):
    """A SessionWriter that can stall on its first IMU write and report each IMU write."""

    def __init__(self, path, *, stall_until=None, on_imu=None):
        super().__init__(path)
        self.stall_until, self.on_imu = stall_until, on_imu

    def write_imu(self, sample):
        if self.stall_until is not None:
            assert self.stall_until.wait(10.0), "the stall was never released"
            self.stall_until = None
        super().write_imu(sample)
        if self.on_imu is not None:
            self.on_imu()


def record(tmp_path: Path, devices: dict, writer_kw=None, **kw):
    for device in devices.values():
        device.open()
    out = tmp_path / "out.mcap"
    with Writer(out, **(writer_kw or {})) as writer:
        summary = record_session(devices, writer, **kw)
    with open(out, "rb") as f:
        in_file_order = [
            (m.log_time, c.topic) for _, c, m in make_reader(f).iter_messages(log_time_order=False)
        ]
    return summary, out, in_file_order


def test_unpaced_devices_lose_nothing_and_are_merged_in_time_order(tmp_path):
    # a camera, a fast IMU and a GPS, all unpaced, behind tiny buffers: without waiting the
    # IMU would overrun its 4 samples at once
    devices = {
        "camera": Synthetic(frame, 40, 33 * MS, realtime=False),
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
    # a live IMU giving samples faster than they can be written (the writer stalls on its first
    # IMU sample until the IMU has given all 20,000): it does not wait, so its 4-sample buffer
    # overflows; what was read is either written or counted as dropped
    imu_dev = Synthetic(imu, 20_000, 5 * MS, realtime=True, offset=1)
    devices = {"camera": Synthetic(frame, 20, 33 * MS, realtime=True), "imu": imu_dev}
    config = RecordConfig(buffer={"camera": 30, "imu": 4, "gps": 16})
    summary, _, _ = record(
        tmp_path, devices, writer_kw={"stall_until": imu_dev.ended}, config=config
    )
    assert summary.read == {"camera": 20, "imu": 20_000}
    assert summary.dropped.get("imu", 0) > 0
    assert summary.messages[sch.TOPIC_IMU] + summary.dropped["imu"] == 20_000
    # what survives: the sample being written when it stalled, the newest 4 of the buffer and at
    # most the one the merge holds as the IMU's head (whether the head was taken before the
    # stall depends on the scheduler: 4 and 5 have both been seen; never more than 6)
    assert 1 <= summary.messages[sch.TOPIC_IMU] <= 1 + 4 + 1
    assert set(summary.dropped) == {"imu"}
    assert summary.messages[sch.TOPIC_IMAGE] == 20


def test_mixed_live_sensor_is_not_held_back_by_an_unpaced_one(tmp_path):
    # an unpaced camera that stalls after its first frame until the IMU has ended, and a live
    # 200 Hz IMU (newer than every frame) that gives a sample each time one is written (a
    # writer that keeps up): waiting for the camera's next frame before writing the IMU would
    # never let the IMU end; a full live buffer is written at once instead, nothing dropped
    permits = threading.Semaphore(30)
    sensor = Synthetic(imu, 360, 5 * MS, realtime=True, offset=10**10, permits=permits)
    camera = Synthetic(frame, 6, 33 * MS, realtime=False, gate=sensor.ended, gate_at=1)
    devices = {"camera": camera, "imu": sensor}
    config = RecordConfig(buffer={"camera": 2, "imu": 30, "gps": 16})
    summary, _, in_file_order = record(
        tmp_path, devices, writer_kw={"on_imu": permits.release}, config=config
    )
    assert set(summary.dropped) <= {"imu"} and summary.dropped.get("imu", 0) <= 10, summary
    assert summary.dropped == {}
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
    sensor = Synthetic(imu, None, 5 * MS, realtime=False)
    devices = {"camera": camera, "imu": sensor}
    stop = threading.Event()
    stopped_at: list[float] = []

    def stop_when_blocked():
        # the 9th sample was given: its put waits for room behind the 8 buffered ones
        while len(sensor.given) < 9:
            threading.Event().wait(0.005)
        stopped_at.append(time.monotonic())
        stop.set()

    threading.Thread(target=stop_when_blocked, daemon=True).start()
    config = RecordConfig(buffer={"camera": 2, "imu": 8, "gps": 16}, read_timeout=0.05)
    summary, _, in_file_order = record(tmp_path, devices, stop=stop, config=config)
    # without the stop it never ends (the camera is silent): the bound only guards against a
    # hang (generous: it includes closing the file and reading it back on a loaded machine)
    assert time.monotonic() - stopped_at[0] < 10.0
    assert summary.dropped == {} and summary.read.get("camera", 0) == 0
    assert 8 <= summary.read["imu"] <= 10  # filled its buffer, then waited (+1 at the stop)
    assert summary.read["imu"] == 9
    assert summary.messages[sch.TOPIC_IMU] == summary.read["imu"]
    times = [t for t, _ in in_file_order]
    assert times == sorted(times)


def test_folder_imu_csv_and_nmea_log_recorded_together_overlap(tmp_path, capsys):
    # the case: frames (host clock at read), an IMU CSV (its own times, from 0) and an
    # NMEA log (UTC): recorded together their log times used to be 0-2 s vs ~boot time
    import cv2

    from device.cli import main
    from hal.recording import SessionReader

    folder = tmp_path / "frames"
    folder.mkdir()
    for i in range(20):
        cv2.imwrite(str(folder / f"{i:03d}.png"), np.full((12, 16), i, np.uint8))
    rows = [f"{i * 5 * MS},0,0,0,0,0,9.81" for i in range(400)]  # 2 s at 200 Hz
    (tmp_path / "imu.csv").write_text("t_ns,gx,gy,gz,ax,ay,az\n" + "\n".join(rows) + "\n")
    lines = []
    for k in range(3):
        body = f"GPRMC,0045{39 + k:02d}.00,A,4807.0380,N,01131.0000,E,0.5,54.7,191194,,,A"
        checksum = 0
        for ch in body:
            checksum ^= ord(ch)
        lines.append(f"${body}*{checksum:02X}\r\n")
    (tmp_path / "log.nmea").write_text("".join(lines))
    out = tmp_path / "together.mcap"
    argv = ["record", "--camera", f"file://{folder}?rate=0&fps=10"]
    argv += ["--imu", f"file://{tmp_path / 'imu.csv'}?rate=0"]
    argv += ["--gps", f"file://{tmp_path / 'log.nmea'}?rate=0", "--out", str(out), "--json"]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["dropped"] == {} and summary["read"] == {"camera": 20, "imu": 400, "gps": 3}
    spans: dict[str, list[int]] = {}
    with SessionReader(out) as reader:
        for m in reader.messages(decode=False):
            spans.setdefault(m.topic, []).append(m.log_time)
    cam, imu_t, gps = spans[sch.TOPIC_IMAGE], spans[sch.TOPIC_IMU], spans["/gps/fix"]
    start = min(cam[0], imu_t[0], gps[0])
    assert cam[0] == imu_t[0] == gps[0] == start  # one start for the three sources
    assert [t - start for t in cam] == [i * 100 * MS for i in range(20)]
    assert [t - start for t in imu_t] == [i * 5 * MS for i in range(400)]
    assert [t - start for t in gps] == [0, 10**9, 2 * 10**9]
    # they overlap: each source's span lies inside the others'
    assert max(cam[-1], imu_t[-1], gps[-1]) - start <= 2 * 10**9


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

"""hal.stream.SensorStream on scripted fake devices: order, losslessness, drops, timebase, bundles.

No test sleeps to make something happen: fake devices are driven by events, the stream's clock is
injected, and "the consumer is behind" is made by not consuming until a device has ended.
"""

from __future__ import annotations

import threading

import cv2
import numpy as np
import pytest

from hal.camera import open_camera
from hal.device import Device
from hal.errors import DeviceIOError
from hal.gps import open_gps
from hal.imu import open_imu
from hal.stream import FrameBundle, SensorStream, StreamConfig, _Queues, kind_of
from hal.types import Frame, GpsFix, ImuSample

MS = 1_000_000
T0 = 5_000_000_000


def frame(i: int, t: int) -> Frame:
    return Frame(np.full((4, 6), i % 256, np.uint8), i, t, t)


def imu(i: int, t: int) -> ImuSample:
    return ImuSample((i * 1e-3, 0.0, 0.0), (0.0, 0.0, 9.81), t, t)


def fix(i: int, t: int) -> GpsFix:
    return GpsFix(t, lat=48.0 + i * 1e-6, lon=11.0, mode=3, sats=i)


class Scripted(Device):
    """Gives ``samples`` in order, then ends (``EOFError``); ``fail_at`` raises a device fault.

    ``gate``: an Event the device waits on before giving sample ``gate_at`` (a stalled source;
    ``read`` returns None on its timeout meanwhile). ``ended`` is set when it has ended.
    """

    def __init__(self, samples, *, realtime, gate=None, gate_at=0, fail_at=None, permits=None):
        super().__init__()
        self.samples, self.realtime = list(samples), realtime
        self.gate, self.gate_at, self.fail_at = gate, gate_at, fail_at
        self.permits = permits  # a Semaphore: one sample per permit (None: no limit)
        self.ended = threading.Event()
        self.given: list = []
        self._gave = threading.Semaphore(0)

    def allow(self, n: int) -> None:
        for _ in range(n):
            self.permits.release()

    def wait_given(self, n: int) -> bool:
        """Wait until ``n`` more samples have been given."""
        return all(self._gave.acquire(timeout=10.0) for _ in range(n))

    def _open(self):
        self.i = 0

    def _close(self):
        pass

    def _read(self, timeout):
        if self.fail_at is not None and self.i == self.fail_at:
            self.ended.set()
            raise DeviceIOError("fake: cable pulled", errno=5)
        if self.i >= len(self.samples):
            self.ended.set()
            raise EOFError
        if self.gate is not None and self.i == self.gate_at:
            if not self.gate.wait(timeout if timeout is not None else 10.0):
                return None
        if self.permits is not None and not self.permits.acquire(timeout=timeout or 10.0):
            return None
        sample = self.samples[self.i]
        self.i += 1
        self.given.append(sample)
        self._gave.release()
        return sample


def opened(**devices):
    for d in devices.values():
        d.open()
    return devices


def walk(n_frames=6, n_imu=40, n_gps=2, offset=0):
    """Frames every 33 ms, IMU every 5 ms (ties with frames at 0 and 165 ms), GPS every 100 ms."""
    return (
        [frame(i, T0 + i * 33 * MS) for i in range(n_frames)],
        [imu(i, T0 + offset + i * 5 * MS) for i in range(n_imu)],
        [fix(i, T0 + offset + i * 100 * MS) for i in range(n_gps)],
    )


@pytest.mark.parametrize("live", [False, True])
def test_unpaced_sources_are_merged_losslessly_in_time_order(live):
    frames, imus, fixes = walk()
    devices = opened(
        camera=Scripted(frames, realtime=False),
        imu=Scripted(imus, realtime=False),
        gps=Scripted(fixes, realtime=False),
    )
    # tiny queues: without waiting for room the IMU would overrun its 2 samples at once
    with SensorStream(**devices, live=live, queue_size=2) as stream:
        got = list(stream)
        assert stream.drops == {} and stream.faults == {}
        assert stream.counts == {"camera": 6, "imu": 40, "gps": 2}
    assert stream.live is live
    keys = [(s.t_host_ns, {"imu": 0, "gps": 1, "camera": 2}[kind_of(s)]) for s in got]
    assert keys == sorted(keys)
    assert [s for s in got if isinstance(s, ImuSample)] == imus  # every one, unchanged
    assert [s for s in got if isinstance(s, Frame)] == frames
    # on a tie the IMU sample comes first, so it falls in its frame's bundle
    pos = {id(s): i for i, s in enumerate(got)}
    assert pos[id(imus[0])] < pos[id(frames[0])] and pos[id(imus[33])] < pos[id(frames[5])]


def test_live_queue_drops_its_oldest_and_counts_it():
    # nobody reads until the live IMU has given all 50 samples: its 8-sample queue keeps the
    # newest 8 and counts 42 drops; the live GPS beside it has room for its 3 fixes
    _, imus, fixes = walk(n_imu=50, n_gps=3)
    devices = opened(imu=Scripted(imus, realtime=True), gps=Scripted(fixes, realtime=True))
    with SensorStream(**devices, queue_size={"imu": 8, "gps": 3}) as stream:
        assert stream.live  # a live device: reader threads
        stream.start()
        assert devices["imu"].ended.wait(10.0) and devices["gps"].ended.wait(10.0)
        got = list(stream)
    assert stream.drops == {"imu": 42}
    assert stream.counts == {"imu": 50, "gps": 3}
    assert [s for s in got if isinstance(s, ImuSample)] == imus[-8:]
    assert [s for s in got if isinstance(s, GpsFix)] == fixes
    times = [s.t_host_ns for s in got]
    assert times == sorted(times)


def test_live_sensor_is_not_held_back_by_a_stalled_unpaced_one():
    # the unpaced camera stalls after frame 0; the live IMU gives a sample only when the test
    # allows it, so nothing can race: a full live queue is handed out without waiting for the
    # camera, a queue with room waits for it (the camera might still give an older frame)
    gate = threading.Event()
    frames, imus, _ = walk(n_frames=3, n_imu=12)
    camera = Scripted(frames, realtime=False, gate=gate, gate_at=1)
    sensor = Scripted(imus, realtime=True, permits=threading.Semaphore(0))
    devices = opened(camera=camera, imu=sensor)
    with SensorStream(**devices, queue_size={"camera": 2, "imu": 4}) as stream:
        stream.start()
        sensor.allow(4)  # fills the IMU queue
        assert camera.wait_given(1) and sensor.wait_given(4)
        assert [stream.read(10.0) for _ in range(2)] == [imus[0], frames[0]]  # the tie: IMU first
        assert stream.read(0.05) is None  # 3 IMU queued, the camera stalled: wait for it
        for k in range(1, 6):
            sensor.allow(1)  # the queue is full again...
            assert sensor.wait_given(1)
            assert stream.read(10.0) == imus[k]  # ...and handed out at once
        gate.set()
        assert camera.ended.wait(10.0)  # its last 2 frames fit in its queue
        rest = []
        for _ in range(3):  # the last 3 IMU samples, each into a full queue read at once
            sensor.allow(1)
            assert sensor.wait_given(1)
            rest.append(stream.read(10.0))
            if isinstance(rest[-1], Frame):  # frame 1 (33 ms) came before IMU 7 (35 ms)
                rest.append(stream.read(10.0))
        rest += list(stream)
    assert stream.drops == {} and stream.counts == {"camera": 3, "imu": 12}
    assert [s for s in rest if isinstance(s, Frame)] == frames[1:]
    assert [s for s in rest if isinstance(s, ImuSample)] == imus[6:]
    times = [s.t_host_ns for s in rest]
    assert times == sorted(times)


def test_queues_merge_waits_for_every_running_unpaced_device():
    stop = threading.Event()
    b = _Queues(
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
    # a full unpaced queue makes put wait (no drop) until the consumer takes one...
    b.put("imu", imu(2, 30))
    b.put("imu", imu(3, 40))
    putter = threading.Thread(target=b.put, args=("imu", imu(4, 50)))
    putter.start()
    putter.join(0.1)
    assert putter.is_alive()
    assert b.take(0)[1].t_host_ns == 30
    putter.join(10.0)
    assert not putter.is_alive()
    # ...or until the stop, when the sample goes in one past the bound
    putter = threading.Thread(target=b.put, args=("imu", imu(5, 60)))
    putter.start()
    putter.join(0.05)
    assert putter.is_alive()
    stop.set()
    putter.join(10.0)
    assert not putter.is_alive()
    assert [b.take(0)[1].t_host_ns for _ in range(3)] == [40, 50, 60]
    assert b.take(0) is None and b.dropped == {}


@pytest.mark.parametrize("live", [False, True])
def test_a_device_fault_stops_that_device_only(live):
    frames, imus, _ = walk()
    devices = opened(
        camera=Scripted(frames, realtime=False, fail_at=2), imu=Scripted(imus, realtime=False)
    )
    with SensorStream(**devices, live=live) as stream:
        got = list(stream)
    assert stream.faults == {"camera": "fake: cable pulled [EIO]"}
    assert [s for s in got if isinstance(s, Frame)] == frames[:2]
    assert [s for s in got if isinstance(s, ImuSample)] == imus


@pytest.mark.parametrize("live", [False, True])
def test_stop_hands_out_what_was_read_then_ends(live):
    frames, imus, _ = walk()
    devices = opened(camera=Scripted(frames, realtime=False), imu=Scripted(imus, realtime=False))
    with SensorStream(**devices, live=live, queue_size=4) as stream:
        first = [stream.read(10.0) for _ in range(3)]
        stream.stop()
        rest = list(stream)
        with pytest.raises(EOFError):
            stream.read(0.0)
    got = first + rest
    assert all(s is not None for s in first)
    assert len(got) == stream.counts["camera"] + stream.counts["imu"]  # read = handed out
    assert len(got) < len(frames) + len(imus)


def test_frames_bundle_the_imu_and_gps_since_the_previous_frame():
    frames, imus, fixes = walk(n_frames=6, n_imu=40, n_gps=2)
    devices = opened(
        camera=Scripted(frames, realtime=False),
        imu=Scripted(imus, realtime=False),
        gps=Scripted(fixes, realtime=False),
    )
    bundles = list(SensorStream(**devices).frames())
    assert [b.frame for b in bundles] == frames
    previous = None
    for b in bundles:
        assert isinstance(b, FrameBundle)
        t = b.frame.t_host_ns
        after = -1 if previous is None else previous
        assert list(b.imu) == [s for s in imus if after < s.t_host_ns <= t]
        assert list(b.gps) == [g for g in fixes if (previous or 0) < g.t_host_ns <= t]
        previous = t
    assert bundles[5].imu[-1].t_host_ns == frames[5].t_host_ns  # the IMU of its own instant
    assert sum(len(b.imu) for b in bundles) == 34  # IMU after the last frame is not bundled


def test_frames_hold_a_live_frame_for_its_imu_until_the_wait_runs_out():
    # a live IMU lags: the frame at 10 ms comes first; its bundle still gets the IMU sample at
    # 10 ms, read after it. Then the IMU stalls: the next frame is released by the clock.
    gate = threading.Event()
    now = [T0]
    camera = Scripted([frame(0, T0 + 10 * MS), frame(1, T0 + 40 * MS)], realtime=True)
    sensor = Scripted(
        [imu(0, T0 + 5 * MS), imu(1, T0 + 10 * MS), imu(2, T0 + 15 * MS)],
        realtime=True,
        gate=gate,
        gate_at=2,
    )
    devices = opened(camera=camera, imu=sensor)
    config = StreamConfig(imu_wait=0.02, read_timeout=0.01)
    stream = SensorStream(**devices, clock=lambda: now[0], config=config)
    bundles = stream.frames()
    first = next(bundles)
    assert first.frame.seq == 0 and [s.t_host_ns - T0 for s in first.imu] == [5 * MS, 10 * MS]
    now[0] = T0 + 40 * MS + 25 * MS  # past frame 1 + imu_wait, IMU still stalled
    second = next(bundles)
    assert second.frame.seq == 1 and second.imu == ()
    gate.set()
    assert list(bundles) == []
    stream.close()


def nmea_line(body: str) -> str:
    checksum = 0
    for ch in body:
        checksum ^= ord(ch)
    return f"${body}*{checksum:02X}\r\n"


def test_unclocked_files_are_anchored_to_the_stream_start(tmp_path):
    # a folder of frames, an IMU CSV (times from 0) and an NMEA log recorded together: without
    # the stream they sit on unrelated axes; anchored, they all start at the stream's start
    folder = tmp_path / "frames"
    folder.mkdir()
    for i in range(10):
        cv2.imwrite(str(folder / f"{i}.png"), np.full((8, 8), i, np.uint8))
    csv = tmp_path / "imu.csv"
    rows = [f"{i * 5 * MS},0,0,0,0,0,9.81" for i in range(400)]  # 2 s at 200 Hz
    csv.write_text("t_ns,gx,gy,gz,ax,ay,az\n" + "\n".join(rows) + "\n")
    nmea = tmp_path / "log.nmea"  # 3 epochs 1 s apart, at 2739 s after midnight UTC
    nmea.write_text(
        "".join(
            nmea_line(f"GPRMC,0045{39 + k:02d}.00,A,4807.0380,N,01131.0000,E,0.5,54.7,191194,,,A")
            for k in range(3)
        )
    )
    start = 7_000 * 10**9
    devices = opened(
        camera=open_camera(f"file://{folder}?rate=0&fps=5"),
        imu=open_imu(f"file://{csv}?rate=0"),
        gps=open_gps(f"file://{nmea}?rate=0"),
    )
    try:
        with SensorStream(**devices, clock=lambda: start) as stream:
            got = list(stream)
    finally:
        for d in devices.values():
            d.close()
    assert stream.start_ns == start and stream.live is False
    by = {k: [s.t_host_ns - start for s in got if kind_of(s) == k] for k in ("camera", "imu")}
    by["gps"] = [s.t_host_ns - start for s in got if kind_of(s) == "gps"]
    assert by["camera"] == [i * 200 * MS for i in range(10)]  # seq / fps
    assert by["imu"] == [i * 5 * MS for i in range(400)]
    assert by["gps"] == [0, 10**9, 2 * 10**9]  # the log's UTC pace
    # they overlap: each source's span lies within a few seconds of the start
    assert max(by["camera"][-1], by["imu"][-1]) < 3 * 10**9
    times = [s.t_host_ns for s in got]
    assert times == sorted(times)


def test_clocked_sources_are_not_anchored(tmp_path):
    devices = opened(imu=open_imu("sim:?frames=3&rate=0&size=32x32"))
    try:
        with pytest.raises(ValueError, match="host clock"):
            devices["imu"].anchor(0)
        first = devices["imu"].read(1.0)
        with SensorStream(**devices, clock=lambda: 1) as stream:
            second = stream.read()
    finally:
        devices["imu"].close()
    assert second.t_host_ns - first.t_host_ns == 5 * MS  # the sim's host clock, kept


def test_stream_refuses_no_device_and_closed_devices():
    with pytest.raises(ValueError, match="at least one"):
        SensorStream()
    with pytest.raises(ValueError, match="open the imu"):
        SensorStream(imu=Scripted([], realtime=False))

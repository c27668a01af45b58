"""The one frame queue from the camera to the daemon's loop: the stream's camera queue.

No sleeps: the devices are scripted (tests.unit.test_stream), "the pipeline is behind" is made by
letting every device end before the loop starts, and the daemon's clock is injected.
"""

from __future__ import annotations

import threading

from device.config import DaemonConfig
from device.daemon import FRAME, Daemon, StageSlot
from device.events import EventBus
from hal.stream import SensorStream
from tests.unit.test_stream import MS, T0, Endless, Scripted, frame, opened, walk


class Seen:
    """A stage that keeps what each frame brought."""

    name = "odometry"

    def __init__(self):
        self.bundles = []

    def warm_up(self):
        pass

    def process(self, work):
        self.bundles.append((work.frame, work.imu, work.gps))


def test_a_busy_loop_gets_the_newest_frames_and_every_imu_sample_once():
    frames, imus, fixes = walk(n_frames=6, n_imu=34, n_gps=2)  # IMU to 165 ms, frames to 165
    camera = Scripted(frames, realtime=True)
    sensor = Scripted(imus, realtime=True)
    gps = Scripted(fixes, realtime=True)
    devices = opened(camera=camera, imu=sensor, gps=gps)
    stage = Seen()
    ticks = iter(range(10**6))
    with SensorStream(**devices, queue_size={"camera": 2}) as stream:
        stream.start()
        # the loop is "busy" until every device has given everything: the camera's queue of 2
        # keeps the newest 2 frames
        assert camera.ended.wait(10.0) and sensor.ended.wait(10.0) and gps.ended.wait(10.0)
        daemon = Daemon(
            lambda: stream.frames(timeout=0.25),
            [StageSlot("odometry", stage, FRAME)],
            EventBus([]),
            config=DaemonConfig(queue_size=2),
            sensors={"camera": camera, "imu": sensor},
            stream_drops=lambda: stream.drops,
            health_events=False,
            imu_unused="calib.toml: no [imu]",
            clock=lambda: float(next(ticks)),
        )
        stats = daemon.run(threading.Event())
        health = daemon.health()
    assert [f for f, _, _ in stage.bundles] == frames[-2:]
    assert stats.frames == 2 and stats.dropped == 4 and stats.reason == "the sources ended"
    # the IMU samples and fixes of the dropped frames came with the next frame, each once
    delivered = [s for _, samples, _ in stage.bundles for s in samples]
    assert delivered == [s for s in imus if s.t_host_ns <= frames[-1].t_host_ns]
    assert [f for _, _, gs in stage.bundles for f in gs] == fixes
    assert stage.bundles[0][1][0] == imus[0]
    assert health["dropped"] == 4 and health["sensors"]["camera"]["drops"] == 4
    assert health["sensors"]["imu"]["unused"] == "calib.toml: no [imu]"


def test_an_unpaced_replay_loses_nothing_whatever_the_queue():
    frames, imus, _ = walk(n_frames=6, n_imu=34, n_gps=0)
    devices = opened(camera=Scripted(frames, realtime=False), imu=Scripted(imus, realtime=False))
    stage = Seen()
    with SensorStream(**devices, queue_size={"camera": 1}) as stream:
        daemon = Daemon(
            lambda: stream.frames(timeout=0.25),
            [StageSlot("odometry", stage, FRAME)],
            EventBus([]),
            stream_drops=lambda: stream.drops,
            health_events=False,
        )
        stats = daemon.run(threading.Event())
    assert [f for f, _, _ in stage.bundles] == frames and stats.dropped == 0


def test_frames_give_the_loop_a_turn_while_the_camera_is_stalled():
    """A stalled camera beside a live IMU: ``frames(timeout)`` yields None (the loop's health
    and watchdog turn) though IMU samples keep coming."""
    gate = threading.Event()
    camera = Scripted([frame(0, T0), frame(1, T0 + 33 * MS)], realtime=True, gate=gate, gate_at=1)
    devices = opened(camera=camera, imu=Endless())
    with SensorStream(**devices, queue_size={"imu": 8}) as stream:
        it = stream.frames(timeout=0.01)
        first = next(it)
        assert first is not None and first.frame.seq == 0
        assert next(it) is None  # nothing for 10 ms: a turn for the loop
        gate.set()
        later = next(it)
        while later is None:
            later = next(it)
        assert later.frame.seq == 1
        assert all(s.t_host_ns <= later.frame.t_host_ns for s in later.imu)
        it.close()


def test_a_missing_imu_extrinsics_is_said_when_an_imu_is_there():
    from dataclasses import replace

    from device.config import load_config
    from device.runtime import imu_unused_reason
    from sim.session import SimOptions, SimSession

    config = load_config({}, env={"OMNIHELM_CONFIG": "/nonexistent/omnihelm.toml"})
    calib = SimSession(SimOptions(frames=1, size=(64, 48))).view().calibration
    assert calib.imu is not None
    assert imu_unused_reason(config, calib, {"camera": 1, "imu": 2}) is None
    bare = replace(calib, imu=None)
    why = imu_unused_reason(config, bare, {"camera": 1, "imu": 2})
    assert "the calibration has no camera-IMU extrinsics ([imu])" in why
    assert imu_unused_reason(config, bare, {"camera": 1}) is None  # no IMU: nothing to say

"""Real cameras and OAK boards: run on the helmet with ``OMNIHELM_HW=1``.

Which devices: ``OMNIHELM_V4L2_URI`` / ``OMNIHELM_DEPTHAI_URI`` when set, else the first capture
node / board that ``omnihelm probe`` finds (a test is skipped when there is none).
"""

from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest

from hal.camera import open_camera
from hal.imu import open_imu
from hal.probe import list_depthai, list_v4l2

pytestmark = pytest.mark.hardware


def _v4l2_uri() -> str:
    uri = os.environ.get("OMNIHELM_V4L2_URI")
    if uri:
        return uri
    nodes = [n for n in list_v4l2() if n["capture"]]
    if not nodes:
        pytest.skip("no V4L2 capture node found")
    return nodes[0]["uri"]


def _depthai_id() -> str:
    uri = os.environ.get("OMNIHELM_DEPTHAI_URI")
    if uri:
        return uri.split("//", 1)[1].split("?", 1)[0] if "//" in uri else ""
    boards = list_depthai()
    if not boards:
        pytest.skip("no DepthAI board found")
    return boards[0]["device_id"]


def _check_stream(frames, size=None):
    assert len(frames) >= 10
    for f in frames:
        assert f.image.dtype == np.uint8 and f.image.ndim == 2 and f.image.flags.c_contiguous
        if size is not None:
            assert f.size == size
    host = [f.t_host_ns for f in frames]
    assert host == sorted(host)
    dev = [f.t_device_ns for f in frames if f.t_device_ns is not None]
    assert dev == sorted(dev)
    assert float(np.std(frames[-1].image)) > 1.0, "the image is flat: lens cap on?"


def test_v4l2_camera_streams_at_the_asked_rate():
    uri = _v4l2_uri()
    with open_camera(uri) as cam:
        t0 = time.monotonic()
        frames = [cam.read(timeout=5.0) for _ in range(30)]
        elapsed = time.monotonic() - t0
        delivered = cam.delivered_fps
    assert all(f is not None for f in frames)
    _check_stream(frames, (cam.width, cam.height))
    assert cam.fps is None or 30 / elapsed > 0.5 * cam.fps
    # the default two driver buffers keep the mode's rate (one buffer halves it on many drivers)
    assert delivered is not None and cam.fps and delivered > 0.8 * cam.fps, (delivered, cam.fps)


def test_v4l2_one_buffer_shows_in_the_delivered_rate():
    """Informative on a new camera: whether its driver needs a free buffer (buffers=1 halves
    the rate) is what ``buffers=2`` guards against; the figure is printed, not asserted."""
    base = _v4l2_uri().split("?", 1)[0]
    rates = {}
    for buffers in (1, 2):
        with open_camera(f"{base}?buffers={buffers}") as cam:
            for _ in range(45):
                cam.read(timeout=5.0)
            rates[buffers] = (cam.delivered_fps, cam.fps)
    print(f"delivered fps with 1 / 2 buffers: {rates[1]} / {rates[2]}")
    assert rates[2][0] >= rates[1][0] * 0.95


def test_v4l2_width_alone_is_applied():
    """OpenCV applies a size only with both axes set: the backend completes the other one."""
    base = _v4l2_uri().split("?", 1)[0]
    with open_camera(base) as cam:
        width = cam.width
    with open_camera(f"{base}?width={width}") as cam:
        assert cam.width == width


def test_v4l2_refused_mode_is_an_init_error():
    from hal.errors import DeviceInitError

    uri = _v4l2_uri().split("?", 1)[0] + "?width=12345&height=7"
    with pytest.raises(DeviceInitError, match=r"refused"):
        open_camera(uri).open()


def test_depthai_camera_and_imu_on_one_board():
    device_id = _depthai_id()
    cam = open_camera(f"depthai://{device_id}?width=640&height=400&fps=30&imu_rate=200")
    imu = open_imu(f"depthai-imu://{device_id}?rate=200")
    with cam, imu:
        frames = [cam.read(timeout=5.0) for _ in range(30)]
        samples = [imu.read(timeout=2.0) for _ in range(200)]
        gyro_hz, accel_hz, dropped = imu.rate_hz, imu.accel_rate_hz, imu.dropped
        delivered = cam.delivered_fps
    assert all(f is not None for f in frames) and all(s is not None for s in samples)
    _check_stream(frames, (640, 400))
    # at rest on a table the accelerometer measures gravity, the gyroscope almost nothing
    norms = [math.dist((0, 0, 0), s.accel) for s in samples]
    assert 9.0 < float(np.median(norms)) < 10.6
    assert float(np.median([math.dist((0, 0, 0), s.gyro) for s in samples])) < 0.2
    # the chip rounds 200 Hz: BMI270 (down) 200 Hz; BNO08x (up) accel 250 Hz, calibrated gyro
    # capped at 100 Hz; samples come one per gyroscope report
    assert gyro_hz is not None and accel_hz is not None
    t_dev = np.diff([s.t_device_ns for s in samples])
    assert float(np.median(t_dev)) == pytest.approx(1e9 / gyro_hz, rel=0.05)
    assert gyro_hz in (pytest.approx(200, rel=0.05), pytest.approx(100, rel=0.05)), gyro_hz
    # reports the host queue dropped while the frames were read show as counted gaps
    gaps = int(sum(max(0, round(d * gyro_hz / 1e9) - 1) for d in t_dev))
    assert dropped >= gaps
    assert delivered == pytest.approx(30.0, rel=0.05)
    # frame timestamps are mid-exposure: 1/fps apart, on the IMU's clock
    t_frames = np.diff([f.t_device_ns for f in frames])
    assert float(np.median(t_frames)) == pytest.approx(1e9 / 30, rel=0.05)

"""The DepthAI camera and IMU backends' real code against a fake depthai v3 module."""

from __future__ import annotations

import subprocess
import sys
import time

import cv2
import numpy as np
import pytest

import hal.device as hal_device
from hal.camera import open_camera
from hal.depthai_board import DepthAISession
from hal.errors import DeviceInitError, DeviceIOError, DriverNotAvailableError
from hal.imu import open_imu
from tests.fakes import fake_depthai
from tests.fakes.fake_depthai import Board

MXID = "14442C10D13EABCE00"


@pytest.fixture(scope="module")
def scene(shared_data):
    """A real catadioptric image, grayscale, as what the fake board's camera sees."""
    bgr = cv2.imread(str(shared_data / "catadioptric" / "indoor_lab_catadioptric_1920x1080.jpg"))
    return cv2.resize(cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY), (960, 540))


@pytest.fixture(autouse=True)
def no_session_left():
    yield
    assert DepthAISession._registry == {}, "a test left a DepthAI session open"


def _install(monkeypatch, *boards, **kw):
    """The fake SDK, and its virtual clock as the backends' deadline clock."""
    dai = fake_depthai.make(list(boards), **kw)
    monkeypatch.setitem(sys.modules, "depthai", dai)
    monkeypatch.setattr(hal_device, "MONOTONIC", dai.clock)
    return dai


def test_frames_with_mid_exposure_timestamps_then_a_lost_board(monkeypatch, scene):
    """The link fails in the SDK's thread: the reader sees a closed queue (QueueException) and
    a stopped pipeline, never the XLink error; frames still buffered are lost, as with the SDK.
    Timestamps are the middle of the exposure: the board's end-of-exposure stamp minus half of
    the 8 ms exposure, which each frame carries."""
    board = Board(MXID, scene=scene, frames_before_error=5, exposure_s=0.008)
    _install(monkeypatch, board)
    cam = open_camera(f"depthai://{MXID}?width=320&height=180&fps=50")
    frames = []
    with cam:
        assert board.requests == [("CAM_A", (320, 180), "GRAY8", 50.0)]
        assert board.max_reconnection_attempts == 0  # reconnecting is the supervisor's job
        with pytest.raises(DeviceIOError, match=r"MessageQueue was closed.*device lost"):
            for _ in range(10):
                frames.append(cam.read(timeout=1.0))
    assert board.closed == 1 and not board.booted
    assert [f.seq for f in frames] == [0, 1, 2, 3, 4]
    expected0 = cv2.resize(scene, (320, 180), interpolation=cv2.INTER_AREA)
    for i, frame in enumerate(frames):
        assert frame.image.dtype == np.uint8 and frame.image.flags.c_contiguous
        np.testing.assert_array_equal(frame.image, np.roll(expected0, i, axis=1))
        assert frame.t_device_ns == round((1234.5 + i / 50 - 0.004) * 1e6) * 1000
        assert frame.exposure_s == 0.008  # the board's own, for the layout's blur check
    host = [f.t_host_ns for f in frames]
    assert host == sorted(host) and host[-1] <= time.monotonic_ns()


def test_nv12_output_is_converted_to_gray_on_the_host(monkeypatch, scene):
    board = Board(MXID, scene=scene, frames_before_error=1)
    _install(monkeypatch, board)
    with open_camera("depthai:?width=320&height=180&type=nv12&imu=0") as cam:
        frame = cam.read(1.0)
    assert board.requests[0][2] == "NV12"
    y = cv2.resize(scene, (320, 180), interpolation=cv2.INTER_AREA).astype(int)
    # NV12 -> BGR -> gray on the host: BT.601 limited range gives back Y stretched by 255/219
    expected = np.clip((y - 16) * 255 / 219, 0, 255)
    assert np.abs(frame.image.astype(int) - expected).max() <= 2


def test_read_timeout_returns_none_on_time(monkeypatch, scene):
    dai = _install(monkeypatch, Board(MXID, scene=scene))
    # 0.2 fps: the second frame is due 5 s after the first, so both reads below time out
    with open_camera("depthai:?width=64&height=40&fps=0.2&imu=0") as cam:
        assert cam.read(2.0).seq == 0  # the first frame is due at once
        t0 = dai.clock()
        assert cam.read(timeout=0.1) is None
        assert dai.clock() - t0 == pytest.approx(0.1)  # on its timeout, not at the next frame
        assert cam.read(timeout=0) is None
        assert cam.read(timeout=5.0).seq == 1  # the next frame, when it is due
        assert dai.clock() - t0 == pytest.approx(5.0)


def test_slow_reader_sees_drops_as_sequence_gaps(monkeypatch, scene):
    dai = _install(monkeypatch, Board(MXID, scene=scene))
    with open_camera("depthai:?width=64&height=40&fps=60&imu=0") as cam:
        first = cam.read(1.0)
        dai.clock.advance(0.21)  # frames 1-12 arrive; the 4-deep queue keeps the newest 4
        second = cam.read(1.0)
    assert first.seq == 0 and second.seq == 9
    assert cam.dropped == 8


def test_pipeline_that_stops_silently_is_an_io_error(monkeypatch, scene):
    _install(monkeypatch, Board(MXID, scene=scene, frames_before_stop=2))
    with open_camera("depthai:?width=64&height=40&fps=30&imu=0") as cam:
        assert cam.read(1.0) is not None and cam.read(1.0) is not None
        with pytest.raises(DeviceIOError, match=r"pipeline .* stopped"):
            cam.read(timeout=None)  # no deadline given, but a dead board still ends the wait


def test_missing_sdk_is_driver_not_available_and_hal_still_imports(monkeypatch):
    monkeypatch.setitem(sys.modules, "depthai", None)  # import depthai -> ImportError
    cam = open_camera("depthai:")
    with pytest.raises(DriverNotAvailableError, match=r"pip install 'depthai>=3'"):
        cam.open()
    imu = open_imu("depthai-imu:")
    with pytest.raises(DriverNotAvailableError):
        imu.open()
    code = "import sys; sys.modules['depthai'] = None; import hal, hal.camera, hal.imu; print('ok')"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == "ok", out.stderr


def test_v2_sdk_is_refused(monkeypatch):
    dai = _install(monkeypatch, Board(MXID))
    dai.__version__ = "2.28.0.0"
    with pytest.raises(DriverNotAvailableError, match=r"depthai 2.28.0.0 .* needs the v3 API"):
        open_camera("depthai:").open()


def test_no_board_and_wrong_id(monkeypatch):
    _install(monkeypatch)
    with pytest.raises(DeviceInitError, match=r"no DepthAI device found"):
        open_camera("depthai:").open()
    _install(monkeypatch, Board(MXID))
    with pytest.raises(DeviceInitError, match=rf"no available DepthAI device 1844.*{MXID}"):
        open_camera("depthai://1844301011B546F500").open()


def test_refused_output_closes_the_board(monkeypatch, scene):
    board = Board(MXID, scene=scene)
    _install(monkeypatch, board)
    cam = open_camera("depthai:?width=4000&height=3000")
    with pytest.raises(DeviceInitError, match=r"refused the pipeline.*4000x3000"):
        cam.open()
    assert not cam.is_open and board.closed == 1 and not board.booted


@pytest.mark.parametrize(
    "uri, match",
    [
        ("depthai:?widht=1", r"unknown option\(s\) widht"),
        ("depthai:?fps=-1", r"fps must be positive"),
        ("depthai:?type=bgr", r"type must be one of"),
        ("depthai:/dev/video0", r"no path"),
        ("depthai-imu:?rate=0", r"rate must be positive"),
    ],
)
def test_bad_uris(uri, match):
    with pytest.raises(ValueError, match=match):
        (open_imu if uri.startswith("depthai-imu") else open_camera)(uri)


def test_unknown_socket(monkeypatch):
    _install(monkeypatch, Board(MXID))
    with pytest.raises(ValueError, match=r"unknown socket 'CAM_Z'.*CAM_A"):
        open_camera("depthai:?socket=CAM_Z").open()


# ------------------------------------------------------------------------------------ the IMU
def test_imu_samples_in_si_units_with_spread_host_times_then_a_lost_board(monkeypatch):
    board = Board(MXID, imu_batches_before_error=2, packets_per_batch=4)
    _install(monkeypatch, board)
    samples = []
    with open_imu(f"depthai-imu://{MXID}?rate=200") as imu:
        assert board.imu_config == {
            "sensors": ["ACCELEROMETER_CALIBRATED", "GYROSCOPE_CALIBRATED"],
            "rate": 200,
            "threshold": 1,
            "max_batch": 10,
            "rates": {"ACCELEROMETER_CALIBRATED": 200, "GYROSCOPE_CALIBRATED": 200},
        }
        with pytest.raises(DeviceIOError, match=r"MessageQueue was closed.*device lost"):
            for _ in range(20):
                samples.append(imu.read(timeout=1.0))
    assert len(samples) == 8 and board.closed == 1
    for i, s in enumerate(samples):
        assert s.accel == pytest.approx((0.01 * i, -0.02, 9.81))  # m/s^2, gravity on +z
        assert s.gyro == pytest.approx((0.001 * i, 0.002, -0.003))  # rad/s
        assert s.t_device_ns == round((1234.5 + i / 200) * 1e6) * 1000
    # within a batch, host times keep the device spacing (5 ms), not one bunched instant
    gaps = np.diff([s.t_host_ns for s in samples[:4]])
    np.testing.assert_allclose(gaps, 5_000_000, atol=1000)


def test_imu_batch_without_packets_is_no_timeout(monkeypatch):
    # read() returns None only when its timeout runs out: an empty IMUData is waited past
    _install(monkeypatch, Board(MXID, empty_batches=2, imu_batches_before_error=4))
    with open_imu("depthai-imu:?rate=200") as imu:
        sample = imu.read(1.0)
        assert sample is not None
        assert sample.t_device_ns == round(1234.5 * 1e6) * 1000  # the first report, 3rd message
        assert imu.read(0) is not None  # the rest of that batch, at once
        assert imu.dropped == 0  # empty messages skip no sequence number


def test_imu_falls_back_to_raw_streams_on_an_older_sdk(monkeypatch):
    board = Board(MXID, imu_batches_before_error=1)
    _install(monkeypatch, board, calibrated_imu_streams=False)
    with open_imu("depthai-imu:?rate=100") as imu:
        assert imu.read(1.0) is not None
    assert board.imu_config["sensors"] == ["ACCELEROMETER_RAW", "GYROSCOPE_RAW"]


def _read_for(dai, imu, seconds):
    """Every sample of the next ``seconds`` of the fake board's (virtual) time."""
    out, t_end = [], dai.clock() + seconds
    while dai.clock() < t_end:
        out.append(imu.read(timeout=0.5))
    assert None not in out
    return out


def test_bmi270_rounds_the_rate_down_and_the_backend_reads_it_back(monkeypatch):
    """rate=333 is not refused: the BMI270 runs at 250 Hz, and the timestamps say so."""
    board = Board(MXID, imu="BMI270", packets_per_batch=5)
    dai = _install(monkeypatch, board)
    with open_imu("depthai-imu:?rate=333") as imu:
        samples = _read_for(dai, imu, 1.2)
        assert imu.rate_measured
        assert imu.rate_hz == pytest.approx(250.0, rel=1e-6)
        assert imu.accel_rate_hz == pytest.approx(250.0, rel=1e-6)
    steps = np.diff([s.t_device_ns for s in samples])
    assert set(steps) == {4_000_000}


def test_bno08x_rates_differ_and_samples_are_paired_by_time(monkeypatch):
    """rate=200 on a BNO08x: accelerometer rounded up to 250 Hz, calibrated gyroscope capped at
    100 Hz. One sample per new gyroscope report (no repeats from the packets), with the
    accelerometer interpolated at its time."""
    board = Board(MXID, imu="BNO086", packets_per_batch=5)
    dai = _install(monkeypatch, board)
    with open_imu("depthai-imu:?rate=200") as imu:
        samples = _read_for(dai, imu, 1.2)
        assert imu.rate_hz == pytest.approx(100.0, rel=1e-6)
        # the accelerometer's own rate, from its sequence numbers, though the board sends only
        # its newest report per gyroscope packet: 1.5 of every 2.5 reports never arrive
        assert imu.accel_rate_hz == pytest.approx(250.0, rel=1e-6)
        assert imu.dropped == 0
        accel_seen = round((samples[-1].t_device_ns / 1e9 - 1234.5) * 250) + 1
        assert imu.accel_dropped >= accel_seen - len(samples) - 2 > 0
    assert board.imu_config["rates"] == {
        "ACCELEROMETER_CALIBRATED": 250,
        "GYROSCOPE_CALIBRATED": 100,
    }
    assert len(samples) >= 110
    for s in samples:
        k = round((s.t_device_ns / 1e9 - 1234.5) * 100)  # the gyroscope report number
        assert s.gyro == pytest.approx((0.001 * k, 0.002, -0.003))
        # the fake's accelerometer x is 0.01 per report at 250 Hz: linear in time
        assert s.accel[0] == pytest.approx(0.01 * 250 * k / 100, abs=1e-9)
    assert np.all(np.diff([s.t_device_ns for s in samples]) == 10_000_000)


def test_imu_drops_are_counted_from_sequence_numbers(monkeypatch):
    dai = _install(monkeypatch, Board(MXID, packets_per_batch=4))
    with open_imu("depthai-imu:?rate=200") as imu:
        first = [imu.read(1.0) for _ in range(4)]
        dai.clock.advance(0.3)  # 15 batches arrive; the 4-deep host queue keeps the newest 4
        later = [imu.read(1.0) for _ in range(20)]
        assert all(s is not None for s in first + later)
        stamps = [s.t_device_ns for s in first + later]
        missing = int(sum(round(d / 5_000_000) - 1 for d in np.diff(stamps)))
        assert missing == 11 * 4 and imu.dropped == missing


def test_board_gone_between_listing_and_booting(monkeypatch):
    dai = _install(monkeypatch, Board(MXID, vanishes=True))
    with pytest.raises(DeviceInitError, match=rf"cannot boot DepthAI device {MXID}"):
        open_camera("depthai:").open()
    assert dai.searched_s == pytest.approx(10.0)  # the SDK searches ~10 s before it gives up


def test_camera_and_imu_share_one_board(monkeypatch, scene):
    board = Board(MXID, scene=scene)
    _install(monkeypatch, board)
    cam = open_camera("depthai:?width=64&height=40&fps=30&imu_rate=100")
    imu = open_imu(f"depthai-imu://{MXID}?rate=100")
    with cam, imu:
        assert cam.read(1.0) is not None
        sample = imu.read(1.0)
        assert sample is not None and sample.accel[2] == pytest.approx(9.81)
        with pytest.raises(DeviceInitError, match=r"already runs its imu stream"):
            open_imu("depthai-imu:?rate=200").open()
        cam.close()
        assert board.booted  # the IMU still uses the board
        assert imu.read(1.0) is not None
    assert board.closed == 1 and not board.booted


def test_camera_after_imu_only_pipeline_is_a_clear_error(monkeypatch, scene):
    _install(monkeypatch, Board(MXID, scene=scene))
    with open_imu("depthai-imu:") as imu:
        with pytest.raises(DeviceInitError, match=r"without the camera stream.*before depthai-imu"):
            open_camera("depthai:").open()
        assert imu.read(1.0) is not None


def test_board_without_imu_runs_the_camera_alone(monkeypatch, scene):
    _install(monkeypatch, Board(MXID, scene=scene, imu="NONE"))
    with open_camera("depthai:?width=64&height=40") as cam:
        assert cam.read(1.0) is not None
        with pytest.raises(DeviceInitError, match=r"without the imu stream"):
            open_imu("depthai-imu:").open()


#: a board's IMU-to-camera transform as DepthAI stores it (rotation, translation in cm)
IMU_TO_CAM_CM = np.array(
    [[0.0, -1.0, 0.0, 2.0], [1.0, 0.0, 0.0, -1.5], [0.0, 0.0, 1.0, 0.5], [0.0, 0.0, 0.0, 1.0]]
)


def test_board_calibration_gives_the_camera_imu_extrinsics_in_metres(monkeypatch, scene):
    _install(monkeypatch, Board(MXID, scene=scene, imu_to_camera_cm={"CAM_A": IMU_TO_CAM_CM}))
    cam = open_camera("depthai:?width=64&height=40")
    assert cam.imu_extrinsics is None  # read at open
    with cam:
        imu = cam.imu_extrinsics
        np.testing.assert_allclose(imu.rotation, IMU_TO_CAM_CM[:3, :3], atol=1e-12)
        np.testing.assert_allclose(imu.translation, [0.02, -0.015, 0.005], atol=1e-12)
        assert cam.read(1.0) is not None


@pytest.mark.parametrize("board_calib", [{}, {"CAM_A": IMU_TO_CAM_CM}], ids=["none", "other"])
def test_board_without_extrinsics_of_the_socket_runs_without_them(monkeypatch, scene, board_calib):
    _install(monkeypatch, Board(MXID, scene=scene, imu_to_camera_cm=board_calib))
    with open_camera("depthai:?width=64&height=40&socket=CAM_B") as cam:
        assert cam.imu_extrinsics is None
        assert cam.read(1.0) is not None


def test_real_sdk_calibration_handler_gives_what_the_fake_gives(real_dai):
    """The direction and units of the fake's extrinsics are the real SDK's: a real
    ``CalibrationHandler`` holding ``setImuExtrinsics(CAM_A, R, t_cm)`` reads back as the fake."""
    from hal.calibration import imu_extrinsics_from_depthai
    from hal.errors import CalibrationError

    dai = real_dai
    cam_a = dai.CameraBoardSocket.CAM_A
    handler = dai.CalibrationHandler()
    with pytest.raises(CalibrationError, match="no IMU-to-camera extrinsics"):
        imu_extrinsics_from_depthai(handler, cam_a)  # a board without an IMU calibration
    handler.setCameraIntrinsics(
        cam_a, [[500.0, 0.0, 320.0], [0.0, 500.0, 200.0], [0, 0, 1]], 640, 400
    )
    t_cm = IMU_TO_CAM_CM[:3, 3].tolist()
    handler.setImuExtrinsics(cam_a, IMU_TO_CAM_CM[:3, :3].tolist(), t_cm, t_cm)
    fake = fake_depthai.make([Board(MXID, imu_to_camera_cm={"CAM_A": IMU_TO_CAM_CM})])
    fake_handler = fake.Device(fake.DeviceInfo(MXID)).readCalibration()
    fake_cam_a = fake.CameraBoardSocket.CAM_A
    for name in ("getImuToCameraExtrinsics", "getCameraToImuExtrinsics"):
        np.testing.assert_allclose(
            getattr(handler, name)(cam_a, False),
            getattr(fake_handler, name)(fake_cam_a, False),
            atol=1e-6,
            err_msg=name,
        )
    real, faked = (
        imu_extrinsics_from_depthai(h, s) for h, s in ((handler, cam_a), (fake_handler, fake_cam_a))
    )
    np.testing.assert_allclose(real.matrix(), faked.matrix(), atol=1e-6)
    np.testing.assert_allclose(real.translation, [0.02, -0.015, 0.005], atol=1e-6)


# ------------------------------------------------------------------------- the fake vs depthai
#: every name of the SDK the backends use: (dotted path in the module, attribute or None)
USED_API = [
    ("Device", "getAllAvailableDevices"),
    ("Device", "setMaxReconnectionAttempts"),
    ("Device", "getConnectedIMU"),
    ("Device", "readCalibration"),
    ("CalibrationHandler", "getImuToCameraExtrinsics"),
    ("CalibrationHandler", "getCameraToImuExtrinsics"),
    ("Device", "close"),
    ("DeviceInfo", "getDeviceId"),
    ("Pipeline", "create"),
    ("Pipeline", "start"),
    ("Pipeline", "isRunning"),
    ("Pipeline", "stop"),
    ("node.Camera", "build"),
    ("node.Camera", "requestOutput"),
    ("node.IMU", "enableIMUSensor"),
    ("node.IMU", "setBatchReportThreshold"),
    ("node.IMU", "setMaxBatchReports"),
    ("MessageQueue", "get"),
    ("MessageQueue", "tryGet"),
    ("MessageQueue", "QueueException"),
    ("ImgFrame", "getType"),
    ("ImgFrame", "getFrame"),
    ("ImgFrame", "getCvFrame"),
    ("ImgFrame", "getTimestampDevice"),
    ("ImgFrame", "getSequenceNum"),
    ("ImgFrame", "getExposureTime"),
    ("CameraExposureOffset", "MIDDLE"),
    ("MessageQueue", "has"),
    ("IMUReport", "getSequenceNum"),
    ("ImgFrame.Type", "GRAY8"),
    ("ImgFrame.Type", "RAW8"),
    ("ImgFrame.Type", "NV12"),
    ("IMUData", "packets"),
    ("IMUPacket", "acceleroMeter"),
    ("IMUPacket", "gyroscope"),
    ("IMUSensor", "ACCELEROMETER_CALIBRATED"),
    ("IMUSensor", "GYROSCOPE_CALIBRATED"),
    ("IMUSensor", "ACCELEROMETER_RAW"),
    ("IMUSensor", "GYROSCOPE_RAW"),
    ("CameraBoardSocket", "CAM_A"),
    ("XLinkError", None),
    ("XLinkReadError", None),
]


def _resolve(module, dotted):
    obj = module
    for part in dotted.split("."):
        obj = getattr(obj, part)
    return obj


@pytest.fixture(scope="module")
def real_dai():
    from hal.depthai_board import stdout_to_stderr

    with stdout_to_stderr():
        return pytest.importorskip("depthai")


@pytest.mark.parametrize("path, attr", USED_API, ids=[f"{p}.{a}" for p, a in USED_API])
def test_the_names_exist_in_the_real_sdk_and_in_the_fake(real_dai, path, attr):
    for module in (real_dai, fake_depthai.make([])):
        owner = _resolve(module, path)
        if attr is not None:
            assert hasattr(owner, attr), f"{module.__name__}.{path}.{attr}"


def test_real_sdk_signatures_and_behaviour_the_backends_rely_on(real_dai):
    import datetime

    dai = real_dai
    assert int(dai.__version__.split(".")[0]) >= 3
    assert issubclass(dai.XLinkReadError, dai.XLinkError) and issubclass(
        dai.XLinkError, RuntimeError
    )
    assert "fps: Optional[float]" in dai.node.Camera.requestOutput.__doc__
    assert "maxSize: int" in dai.Node.Output.createOutputQueue.__doc__
    assert "blocking: bool" in dai.Node.Output.createOutputQueue.__doc__
    assert "defaultDevice: depthai.Device" in dai.Pipeline.__init__.__doc__
    assert "deviceInfo: depthai.DeviceInfo" in dai.Device.__init__.__doc__
    assert (
        "sensors: list[depthai.IMUSensor], reportRate: int" in dai.node.IMU.enableIMUSensor.__doc__
    )
    # a timed-out get returns None (not an exception); a closed queue raises QueueException
    queue = dai.MessageQueue("probe", 4, False)
    t0 = time.monotonic()
    assert queue.get(datetime.timedelta(seconds=0.05)) is None
    # the real SDK on the real clock: it waits its timeout (never less: a loaded machine only
    # makes it longer), and returns; the upper bound only guards against a hang (100x)
    assert 0.04 <= time.monotonic() - t0 < 5.0
    assert queue.tryGet() is None
    queue.close()
    with pytest.raises(dai.MessageQueue.QueueException):
        queue.tryGet()
    assert dai.ImgFrame().getTimestampDevice() == datetime.timedelta(0)
    # a closed queue raises even with messages buffered, and has() raises too
    full = dai.MessageQueue("probe2", 4, False)
    full.send(dai.ImgFrame())
    assert full.has()
    full.close()
    for call in (full.has, full.tryGet, full.get):
        with pytest.raises(dai.MessageQueue.QueueException):
            call()
    # the end of exposure by default; the offsets move it by the exposure time
    doc = dai.ImgFrame.getTimestampDevice.__doc__
    assert "offset: depthai.CameraExposureOffset" in doc
    assert set(dai.CameraExposureOffset.__members__) == {"START", "MIDDLE", "END"}


def test_the_fake_queue_behaves_like_the_sdk_when_closed(monkeypatch):
    dai = _install(monkeypatch, Board(MXID))
    queue = dai.MessageQueue(None, iter(()), 4, False)
    queue._pipeline = type("P", (), {"_closed": False, "_failed": False})()
    queue._buf.append("message")
    assert queue.has()
    queue._pipeline._closed = True
    for call in (queue.has, queue.tryGet, queue.get):
        with pytest.raises(dai.MessageQueue.QueueException):
            call()


def test_the_fake_takes_an_int_report_rate_only(monkeypatch):
    dai = _install(monkeypatch, Board(MXID))
    imu = dai.node.IMU(None)
    with pytest.raises(TypeError):
        imu.enableIMUSensor([dai.IMUSensor.GYROSCOPE_CALIBRATED], 200.0)

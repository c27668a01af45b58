"""The V4L2 backend's real code against a fake object that behaves like ``cv2.VideoCapture``."""

from __future__ import annotations

import errno
import threading
import time

import cv2
import numpy as np
import pytest

import hal.camera.v4l2 as v4l2
from hal.camera import open_camera
from hal.camera.v4l2 import V4L2Camera, decode_fourcc, parse_fourcc
from hal.errors import DeviceInitError, DeviceIOError
from hal.uri import DeviceUri


class FakeCapture:
    """What ``cv2.VideoCapture(path, cv2.CAP_V4L2)`` does with a camera, minus the camera.

    Parameters
    ----------
    frames
        BGR images delivered in order; after the last one ``read`` fails (a disconnect).
    modes
        The driver's (width, height, fps, fourcc) modes. As OpenCV's ``cap_v4l.cpp`` and a V4L2
        driver do: a size is applied only once both width and height were set, and then the
        nearest size of the pixel format is taken (``VIDIOC_S_FMT`` adjusts); ``CAP_PROP_FPS`` is
        rounded to an integer (``cvRound``) and the driver takes its nearest frame interval (which
        ``get`` reads back, possibly fractional); a pixel format the driver lacks is refused.
        Frames are stamped one period apart, two periods with ``CAP_PROP_BUFFERSIZE`` 1 (the
        driver has no free buffer while OpenCV converts the only one, and skips a frame).
    silent_reads
        Number of failed reads before the first frame (a stream that starts late); -1 = forever.
    block_s
        Seconds each ``read`` blocks, as ``VIDIOC_DQBUF`` does while the camera exposes.
    gate
        A ``threading.Semaphore``: each ``read`` blocks until the test releases it once (a driver
        call that returns only when the test says so; 10 s at most, then a failed read).
    raises
        An exception the first ``read`` raises instead of returning.
    """

    def __init__(
        self,
        frames,
        modes=((640, 480, 30.0, "YUYV"),),
        silent_reads=0,
        block_s=0.0,
        opened=True,
        gate=None,
        raises=None,
    ):
        self.frames = list(frames)
        self.modes = list(modes)
        w, h, fps, fourcc = self.modes[0]
        self.props = {
            cv2.CAP_PROP_FRAME_WIDTH: float(w),
            cv2.CAP_PROP_FRAME_HEIGHT: float(h),
            cv2.CAP_PROP_FPS: float(fps),
            cv2.CAP_PROP_FOURCC: float(cv2.VideoWriter_fourcc(*fourcc)),
            cv2.CAP_PROP_BUFFERSIZE: 4.0,
            cv2.CAP_PROP_POS_MSEC: 0.0,
        }
        self.silent_reads = silent_reads
        self.block_s = block_s
        self.opened = opened
        self.gate = gate
        self.raises = raises
        self.released = threading.Event()
        self.reads = 0
        self.api = None
        self.pending = {}  # OpenCV's width_set / height_set
        self.t_ms = 1000.0

    def isOpened(self):  # noqa: N802 (OpenCV's name)
        return self.opened

    def _mode(self, p=None):
        p = self.props if p is None else p
        return (
            int(p[cv2.CAP_PROP_FRAME_WIDTH]),
            int(p[cv2.CAP_PROP_FRAME_HEIGHT]),
            p[cv2.CAP_PROP_FPS],
            decode_fourcc(p[cv2.CAP_PROP_FOURCC]),
        )

    def set(self, prop, value):
        if prop == cv2.CAP_PROP_BUFFERSIZE:
            self.props[prop] = float(value)
            return True
        w, h, fps, cc = self._mode()
        if prop in (cv2.CAP_PROP_FRAME_WIDTH, cv2.CAP_PROP_FRAME_HEIGHT):
            self.pending[prop] = int(round(value))
            if len(self.pending) < 2:
                return True  # OpenCV: "two subsequent calls setting WIDTH and HEIGHT"
            want = (self.pending[cv2.CAP_PROP_FRAME_WIDTH], self.pending[cv2.CAP_PROP_FRAME_HEIGHT])
            self.pending = {}
            same = [m for m in self.modes if m[3] == cc]
            best = min(same, key=lambda m: abs(m[0] - want[0]) + abs(m[1] - want[1]))
            rates = [m[2] for m in same if m[:2] == best[:2]]
            rate = fps if fps in rates else rates[0]
            self._put(best[0], best[1], rate, cc)
            return True
        if prop == cv2.CAP_PROP_FPS:
            asked = round(value)  # cvRound: half to even, as Python's round
            if asked <= 0:
                return False
            rates = [m[2] for m in self.modes if (m[0], m[1], m[3]) == (w, h, cc)]
            self._put(w, h, min(rates, key=lambda r: abs(1.0 / r - 1.0 / asked)), cc)
            return True
        if prop == cv2.CAP_PROP_FOURCC:
            code = decode_fourcc(value)
            same = [m for m in self.modes if m[3] == code]
            if not same:
                return False
            match = [m for m in same if m[:2] == (w, h)] or same
            self._put(*match[0][:3], code)
            return True
        return False

    def _put(self, w, h, fps, cc):
        self.props[cv2.CAP_PROP_FRAME_WIDTH] = float(w)
        self.props[cv2.CAP_PROP_FRAME_HEIGHT] = float(h)
        self.props[cv2.CAP_PROP_FPS] = float(fps)
        self.props[cv2.CAP_PROP_FOURCC] = float(cv2.VideoWriter_fourcc(*cc))

    def period_ms(self):
        skip = 2.0 if self.props[cv2.CAP_PROP_BUFFERSIZE] == 1 else 1.0
        return skip * 1000.0 / self.props[cv2.CAP_PROP_FPS]

    def get(self, prop):
        return self.props.get(prop, 0.0)

    def read(self):
        if self.block_s:
            time.sleep(self.block_s)
        if self.gate is not None and not self.gate.acquire(timeout=10.0):
            return False, None
        if self.raises is not None:
            raise self.raises
        self.reads += 1
        if self.silent_reads < 0 or self.reads <= self.silent_reads:
            return False, None
        if not self.frames:
            return False, None
        self.props[cv2.CAP_PROP_POS_MSEC] = self.t_ms
        self.t_ms += self.period_ms()
        return True, self.frames.pop(0)

    def release(self):
        self.released.set()


def _bgr(value, shape=(480, 640)):
    img = np.zeros((*shape, 3), np.uint8)
    img[..., 0] = value  # blue only: gray = round(0.114 * value)
    img[0, 0] = (10, 20, 30)
    return img


@pytest.fixture
def node(tmp_path):
    path = tmp_path / "video0"  # stands for /dev/video0: the backend checks that it exists
    path.write_bytes(b"")
    return str(path)


def _camera(node, fake, query=""):
    uri = DeviceUri.parse(f"v4l2://{node}{query}")
    cam = V4L2Camera(uri, capture_factory=lambda path, api: _record_api(fake, api))
    return cam


def _record_api(fake, api):
    fake.api = api
    return fake


def test_frames_then_disconnect_is_a_device_io_error(node):
    fake = FakeCapture([_bgr(200), _bgr(100), _bgr(50)])
    with _camera(node, fake, "?width=640&height=480&fps=30&fourcc=YUYV") as cam:
        assert fake.api == cv2.CAP_V4L2
        assert fake.props[cv2.CAP_PROP_BUFFERSIZE] == 2.0
        frames = []
        with pytest.raises(DeviceIOError, match=r"read failed after 3 frames") as err:
            while True:
                frame = cam.read(timeout=2.0)
                assert frame is not None
                frames.append(frame)
        assert err.value.errno is not None
    # a consumer slower than the reader misses frames: they are counted, never lost silently
    assert len(frames) + cam.dropped == 3
    last = frames[-1]
    assert last.image.dtype == np.uint8 and last.image.shape == (480, 640)
    assert last.image.flags.c_contiguous
    assert int(last.image[5, 5]) == round(0.114 * 50)
    expected = cv2.cvtColor(_bgr(50), cv2.COLOR_BGR2GRAY)
    np.testing.assert_array_equal(last.image, expected)
    assert last.seq == 2 and last.t_device_ns == int(round((1000.0 + 2 * 1000.0 / 30) * 1e6))
    assert fake.released.wait(2.0)


def test_consumer_keeping_up_gets_every_frame_in_order(node):
    # the driver delivers the next frame only once the previous one was read (the gate), so
    # "keeping up" does not depend on how the scheduler of a loaded machine runs the threads
    gate = threading.Semaphore(0)
    fake = FakeCapture([_bgr(i) for i in range(5)], gate=gate)
    with _camera(node, fake) as cam:
        seqs = []
        with pytest.raises(DeviceIOError):
            while True:
                gate.release()
                seqs.append(cam.read(timeout=2.0).seq)
    assert seqs == [0, 1, 2, 3, 4] and cam.dropped == 0


def test_opened_but_no_frames_is_a_disconnect_not_a_hang(node):
    fake = FakeCapture([], silent_reads=-1)
    with _camera(node, fake, "?first_frame_timeout=0.2") as cam:
        t0 = time.monotonic()
        with pytest.raises(DeviceIOError, match=r"opened but gave no frame within 0.2 s"):
            while cam.read(timeout=1.0) is None:
                pass
        # the error (not None for ever) is the check; the bound only guards against a hang
        # (25x the 0.2 s: a loaded machine stretches the driver's retries)
        assert time.monotonic() - t0 < 5.0


def test_late_first_frame_within_the_deadline_is_fine(node):
    fake = FakeCapture([_bgr(1)], silent_reads=3)
    with _camera(node, fake, "?first_frame_timeout=2") as cam:
        frame = cam.read(timeout=2.0)
    assert frame is not None and frame.seq == 0


def test_read_respects_its_timeout_while_the_driver_blocks(node, monkeypatch):
    monkeypatch.setattr(v4l2, "CLOSE_JOIN_TIMEOUT", 0.1)
    gate = threading.Semaphore(0)  # the driver call returns only when the test releases it
    fake = FakeCapture([_bgr(1)], gate=gate)
    cam = _camera(node, fake)
    cam.open()
    try:
        t0 = time.monotonic()
        assert cam.read(timeout=0.1) is None
        elapsed = time.monotonic() - t0
        # the driver never returns by itself: any finite bound shows read kept its own deadline
        assert 0.09 <= elapsed < 2.0
        assert cam.read(timeout=0) is None
    finally:
        t0 = time.monotonic()
        cam.close()
        assert time.monotonic() - t0 < 2.0  # close does not wait for the blocked driver call
    assert not fake.released.is_set()
    gate.release()  # the driver call returns: the reader sees it was stopped
    assert fake.released.wait(3.0)  # and releases the capture itself


def test_reader_left_blocked_by_close_stays_stopped_after_reopen(node, monkeypatch):
    """A supervisor closes and reopens a camera whose driver call hangs: the old reader must not
    resume into the new session (a frame of the old capture, or its failure, in the new one)."""
    monkeypatch.setattr(v4l2, "CLOSE_JOIN_TIMEOUT", 0.05)
    gate = threading.Semaphore(0)
    stuck = FakeCapture([_bgr(200), _bgr(200)], gate=gate)
    fresh = FakeCapture([_bgr(0), _bgr(0)])
    captures = iter([stuck, fresh])
    cam = V4L2Camera(DeviceUri.parse(f"v4l2://{node}"), capture_factory=lambda p, a: next(captures))
    cam.open()
    assert cam.read(timeout=0.05) is None
    cam.close()  # gives up on the blocked reader after CLOSE_JOIN_TIMEOUT
    cam.open()
    gate.release()  # the old driver call returns a frame now
    assert stuck.released.wait(3.0), "the old reader went on reading after its close"
    values = []
    with pytest.raises(DeviceIOError, match=r"read failed after 2 frames"):
        while True:
            values.append(int(cam.read(timeout=2.0).image[5, 5]))
    cam.close()
    assert values and set(values) == {0}  # only frames of the new capture


def test_driver_exception_keeps_its_errno(node):
    fake = FakeCapture([_bgr(1)], raises=OSError(errno.ENODEV, "No such device"))
    with _camera(node, fake) as cam:
        with pytest.raises(DeviceIOError, match=r"capture failed") as err:
            cam.read(timeout=2.0)
    assert err.value.errno == errno.ENODEV


def test_refused_size_is_reported_with_what_the_camera_gave(node):
    fake = FakeCapture([_bgr(1)], modes=[(640, 480, 30.0, "YUYV")])
    cam = _camera(node, fake, "?width=1280&height=720")
    with pytest.raises(DeviceInitError, match=r"refused width=1280 \(camera gave 640\)"):
        cam.open()
    assert not cam.is_open and fake.released.is_set()


def test_refused_fps_and_fourcc(node):
    fake = FakeCapture([_bgr(1)], modes=[(640, 480, 30.0, "YUYV")])
    cam = _camera(node, fake, "?fps=60&fourcc=MJPG")
    with pytest.raises(DeviceInitError) as err:
        cam.open()
    text = str(err.value)
    assert "fps=60 (camera gave 30)" in text and "fourcc=MJPG (camera gave 'YUYV')" in text


def test_accepted_mode_is_read_back(node):
    fake = FakeCapture(
        [_bgr(1, (720, 1280))], modes=[(640, 480, 30.0, "YUYV"), (1280, 720, 30.0, "MJPG")]
    )
    with _camera(node, fake, "?width=1280&height=720&fourcc=MJPG") as cam:
        assert (cam.width, cam.height, cam.fourcc) == (1280, 720, "MJPG")
        assert cam.read(2.0).size == (1280, 720)


def test_not_opened_capture_is_an_init_error(node):
    cam = _camera(node, FakeCapture([], opened=False))
    with pytest.raises(DeviceInitError, match=r"cannot open"):
        cam.open()


def test_missing_node_names_the_path(tmp_path):
    cam = open_camera(f"v4l2://{tmp_path}/video9")
    with pytest.raises(DeviceInitError, match=r"no such device .*video9") as err:
        cam.open()
    assert err.value.errno == 2


def test_module_factory_is_used_by_open_camera(node, monkeypatch):
    fake = FakeCapture([_bgr(7)])
    monkeypatch.setattr(v4l2, "CAPTURE_FACTORY", lambda path, api: fake)
    with open_camera(f"v4l2://{node}") as cam:
        assert cam.read(2.0).seq == 0


@pytest.mark.parametrize(
    "uri, match",
    [
        ("v4l2:///dev/video0?widht=640", r"unknown option\(s\) widht"),
        ("v4l2:///dev/video0?fps=0", r"fps must be positive"),
        ("v4l2:///dev/video0?fourcc=TOOLONG", r"fourcc='TOOLONG' is invalid"),
        ("v4l2:?width=640", r"expected v4l2:///dev/videoN"),
    ],
    ids=["unknown", "zero fps", "bad fourcc", "no path"],
)
def test_bad_uris(uri, match):
    with pytest.raises(ValueError, match=match):
        open_camera(uri)


def test_fourcc_helpers():
    assert parse_fourcc("Y10") == "Y10 "  # V4L2_PIX_FMT_Y10 is 'Y10 '
    assert parse_fourcc("GREY") == "GREY"
    for wrong in ("Y8", "Y800", "gray"):
        with pytest.raises(ValueError, match="8-bit grey is GREY"):
            parse_fourcc(wrong)
    assert decode_fourcc(cv2.VideoWriter_fourcc(*"MJPG")) == "MJPG"


def test_grey_camera(node):
    fake = FakeCapture([_bgr(1)], modes=[(640, 480, 30.0, "YUYV"), (640, 480, 30.0, "GREY")])
    with _camera(node, fake, "?fourcc=GREY") as cam:
        assert cam.fourcc == "GREY"
    with pytest.raises(ValueError, match="GREY"):
        open_camera(f"v4l2://{node}?fourcc=Y8")


MODES = [(640, 480, 30.0, "YUYV"), (1280, 720, 30.0, "YUYV"), (1280, 720, 7.5, "YUYV"),
         (1280, 720, 15.0, "YUYV")]  # fmt: skip


@pytest.mark.parametrize(
    "query, modes",
    [("?width=1280", MODES), ("?height=720", [(1280, 960, 30.0, "YUYV"), *MODES])],
)
def test_one_dimension_is_completed_so_opencv_applies_the_size(node, query, modes):
    """OpenCV applies a size only once both were set: the other is taken from the current mode
    and the driver adjusts the pair (640x480 -> 1280x480 -> its nearest mode, 1280x720)."""
    fake = FakeCapture([_bgr(1, (720, 1280))], modes=modes)
    with _camera(node, fake, query) as cam:
        assert (cam.width, cam.height) == (1280, 720)


def test_fractional_rate_reaches_the_driver_rounded_and_is_read_back(node):
    """fps=7.5: OpenCV asks for 8 (cvRound), the driver takes its nearest interval, 7.5."""
    fake = FakeCapture([_bgr(1, (720, 1280))], modes=MODES)
    with _camera(node, fake, "?width=1280&height=720&fps=7.5") as cam:
        assert cam.fps == 7.5


def test_delivered_rate_is_measured_and_one_buffer_halves_it(node, caplog):
    """With CAP_PROP_BUFFERSIZE 1 a real driver skips every other frame; the default (2) does
    not. The delivered rate comes from the frames' own timestamps, not from the mode."""
    for query, expected in (("", 30.0), ("?buffers=1", 15.0)):
        gate = threading.Semaphore(0)
        fake = FakeCapture([_bgr(i) for i in range(40)], gate=gate)
        with _camera(node, fake, query) as cam:
            for _ in range(40):
                gate.release()
                assert cam.read(timeout=2.0) is not None
            assert cam.fps == 30.0
            assert cam.delivered_fps == pytest.approx(expected, rel=1e-6)
            gate.release()  # the reader's next read ends the stream: close need not wait for it
    assert "delivers 15.0 fps of the mode's 30" in caplog.text


def test_buffers_option_is_checked(node):
    with pytest.raises(ValueError, match="buffers must be 1 to 10"):
        open_camera(f"v4l2://{node}?buffers=0")

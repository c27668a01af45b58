"""The file: camera on real images, a written video, TUM-style lists and a recorded session."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from hal.camera import open_camera
from hal.camera.file import natural_key
from hal.errors import DeviceInitError, DeviceIOError
from hal.types import Frame
from tests.fakes import fake_clock


def _gray(path):
    return cv2.cvtColor(cv2.imread(str(path), cv2.IMREAD_UNCHANGED), cv2.COLOR_BGR2GRAY)


def test_real_rgbd_folder_in_name_order_as_gray(shared_data):
    color = shared_data / "rgbd" / "color"
    with open_camera(f"file://{color}?rate=0") as cam:
        frames = list(cam)
    assert [f.seq for f in frames] == [0, 1, 2, 3, 4]
    for i, frame in enumerate(frames, start=1):
        assert frame.image.dtype == np.uint8 and frame.image.shape == (480, 640)
        assert frame.image.flags.c_contiguous and frame.t_device_ns is None
        np.testing.assert_array_equal(frame.image, _gray(color / f"{i}.png"))


def test_real_catadioptric_folder_keeps_only_images(shared_data):
    folder = shared_data / "catadioptric"  # two JPEGs beside calibration .txt/.yaml files
    with open_camera(f"file://{folder}?rate=0") as cam:
        frames = list(cam)
    assert [f.size for f in frames] == [(1920, 1080)] * 2
    np.testing.assert_array_equal(
        frames[0].image, _gray(folder / "indoor_lab_catadioptric_1920x1080.jpg")
    )


def test_names_sorted_by_number_value(tmp_path):
    for n in (10, 2, 1):
        cv2.imwrite(str(tmp_path / f"frame{n}.png"), np.full((4, 6), n, np.uint8))
    with open_camera(f"file://{tmp_path}?rate=0") as cam:
        assert [int(f.image[0, 0]) for f in cam] == [1, 2, 10]
    assert sorted(["a10", "a9", "b1"], key=natural_key) == ["a9", "a10", "b1"]


@pytest.fixture
def tum_folder(tmp_path, shared_data):
    """The 5 real frames listed TUM-style, out of name order, at 20 Hz."""
    color = shared_data / "rgbd" / "color"
    (tmp_path / "rgb").mkdir()
    for i in range(1, 6):
        (tmp_path / "rgb" / f"{i}.png").symlink_to(color / f"{i}.png")
    lines = ["# color images", "# timestamp filename", ""]
    for k, i in enumerate([3, 1, 4, 5, 2]):
        lines.append(f"{1305031102.175304 + 0.05 * k:.6f} rgb/{i}.png")
    (tmp_path / "timestamps.txt").write_text("\n".join(lines) + "\n")
    return tmp_path


def test_timestamps_list_sets_order_device_time_and_pace(tum_folder, shared_data, monkeypatch):
    clock = fake_clock.install(monkeypatch)  # the pace clock: the schedule is checked exactly
    color = shared_data / "rgbd" / "color"
    frames, handed = [], []
    with open_camera(f"file://{tum_folder}") as cam:  # rate=1: recorded pace
        for frame in cam:
            frames.append(frame)
            handed.append(clock())
            if frame.seq == 1:
                clock.advance(0.08)  # the machine stalls 80 ms after frame 1
    np.testing.assert_array_equal(frames[0].image, _gray(color / "3.png"))
    np.testing.assert_array_equal(frames[4].image, _gray(color / "2.png"))
    t_dev = [f.t_device_ns for f in frames]
    assert t_dev[0] == round(1305031102.175304 * 1e9)
    np.testing.assert_allclose(np.diff(t_dev), 50_000_000, atol=2000)
    # frame k is handed out k * 50 ms after frame 0: the pace is kept from the first frame, so
    # the stall makes frame 2 (due at 100 ms) come at once, at 130 ms, and frame 3 keeps its
    # 150 ms (compared with frame 0, not with the previous frame)
    assert np.array(handed) - handed[0] == pytest.approx([0, 0.05, 0.13, 0.15, 0.2], abs=1e-6)
    host = [f.t_host_ns for f in frames]  # the host's clock when each was handed out
    assert host == sorted(host)


def test_rate_and_timeout(tum_folder, monkeypatch):
    clock = fake_clock.install(monkeypatch)
    # rate 0.1: 500 ms between frames
    with open_camera(f"file://{tum_folder}?rate=0.1") as cam:
        assert cam.read(1.0).seq == 0
        t0 = clock()
        assert cam.read(timeout=0.03) is None  # the next frame is due later: None, on time
        assert clock() - t0 == pytest.approx(0.03)  # returned on its timeout, not at the frame
        assert cam.read(timeout=1.0).seq == 1  # and it was not lost, given at its time
        assert clock() - t0 == pytest.approx(0.5)


def test_list_file_given_directly(tum_folder):
    with open_camera(f"file://{tum_folder / 'timestamps.txt'}?rate=0") as cam:
        assert len(list(cam)) == 5


@pytest.mark.parametrize(
    "line, match",
    [
        ("1305031103.0 rgb/missing.png", r"timestamps.txt:4: .* no such image"),
        ("abc rgb/1.png", r"timestamps.txt:4: .* not a number"),
        ("1305031103.0", r"timestamps.txt:4: .* expected 'TIMESTAMP FILENAME'"),
        ("1.0 rgb/1.png", r"timestamps.txt:4: .* goes back in time"),
    ],
    ids=["missing file", "bad number", "no name", "decreasing"],
)
def test_malformed_list_names_the_line(tum_folder, line, match):
    listing = tum_folder / "timestamps.txt"
    lines = listing.read_text().splitlines()
    listing.write_text("\n".join([lines[3], "# c", "", line]) + "\n")
    cam = open_camera(f"file://{tum_folder}")
    with pytest.raises(DeviceInitError, match=match):
        cam.open()
    assert not cam.is_open


def _folder_with_a_bad_image(tmp_path):
    for n in range(4):
        cv2.imwrite(str(tmp_path / f"{n}.png"), np.full((8, 8), 10 * n, np.uint8))
    (tmp_path / "2.png").write_bytes(b"\x89PNG\r\n\x1a\n truncated")
    return tmp_path


def test_undecodable_image_is_an_error_naming_the_file_after_the_good_ones(tmp_path):
    folder = _folder_with_a_bad_image(tmp_path)
    with open_camera(f"file://{folder}?rate=0") as cam:
        got = [cam.read(), cam.read()]
        with pytest.raises(DeviceIOError, match=r"image 2 .*2\.png does not decode"):
            cam.read()
    assert [int(f.image[0, 0]) for f in got] == [0, 10]


def test_skip_bad_skips_and_counts(tmp_path):
    folder = _folder_with_a_bad_image(tmp_path)
    with open_camera(f"file://{folder}?rate=0&skip_bad=1") as cam:
        values = [int(f.image[0, 0]) for f in cam]
        assert cam.skipped == 1
    assert values == [0, 10, 30]


def test_image_of_another_size_is_an_error(tmp_path):
    cv2.imwrite(str(tmp_path / "0.png"), np.zeros((8, 8), np.uint8))
    cv2.imwrite(str(tmp_path / "1.png"), np.zeros((8, 9), np.uint8))
    with open_camera(f"file://{tmp_path}?rate=0") as cam:
        cam.read()
        with pytest.raises(DeviceIOError, match=r"1\.png is 9x8, the first image \(8, 8\)"):
            cam.read()


@pytest.fixture(scope="module")
def video(tmp_path_factory):
    """Five 64x48 gray frames in a lossless FFV1/Matroska file at 25 fps, and the frames."""
    path = tmp_path_factory.mktemp("video") / "five.mkv"
    rng = np.random.default_rng(3)
    frames = [rng.integers(0, 256, (48, 64), dtype=np.uint8) for _ in range(5)]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), 25.0, (64, 48), True)
    assert writer.isOpened(), "this OpenCV build cannot write FFV1"
    for f in frames:
        writer.write(cv2.cvtColor(f, cv2.COLOR_GRAY2BGR))
    writer.release()
    return path, frames


def test_video_frames_and_pts(video):
    path, written = video
    with open_camera(f"file://{path}?rate=0") as cam:
        frames = list(cam)
    assert len(frames) == 5
    for i, (frame, ref) in enumerate(zip(frames, written, strict=True)):
        np.testing.assert_array_equal(frame.image, ref)  # FFV1 is lossless
        assert frame.t_device_ns == i * 40_000_000


def test_video_loop_keeps_device_time_increasing(video):
    path, written = video
    with open_camera(f"file://{path}?rate=0&loop=1") as cam:
        frames = [cam.read() for _ in range(12)]
    assert [f.seq for f in frames] == list(range(12))
    np.testing.assert_array_equal(frames[5].image, written[0])
    assert [f.t_device_ns for f in frames] == [i * 40_000_000 for i in range(12)]


def test_video_at_recorded_pace(video, monkeypatch):
    clock = fake_clock.install(monkeypatch)
    path, _ = video
    with open_camera(f"file://{path}") as cam:
        t0 = clock()
        assert len(list(cam)) == 5
        assert clock() - t0 == pytest.approx(0.16, abs=1e-3)  # 4 frame periods of 40 ms


def test_not_a_video(tmp_path):
    bad = tmp_path / "notes.avi"
    bad.write_text("not a video")
    with pytest.raises(DeviceInitError, match=r"notes\.avi does not open as a video"):
        open_camera(str(bad)).open()


def test_missing_path(tmp_path):
    with pytest.raises(DeviceInitError, match=r"no such file or folder") as err:
        open_camera(f"file://{tmp_path}/nothing.mp4").open()
    assert err.value.errno == 2


@pytest.mark.parametrize(
    "query, match",
    [
        ("?rate=-1", r"rate=.-1. is invalid \(expected a pace >= 0"),
        ("?speed=2", r"unknown option\(s\) speed"),
        ("?strict=1", r"strict do not apply to a folder"),
    ],
)
def test_bad_options(tmp_path, query, match):
    with pytest.raises(ValueError, match=match):
        open_camera(f"file://{tmp_path}{query}")


def test_session_replays_bit_identical_frames(tmp_path):
    """Sessions go through engineer E's SessionCamera; frames and both clocks come back."""
    from hal.recording.writer import SessionWriter

    rng = np.random.default_rng(7)
    written = [
        Frame(
            rng.integers(0, 256, (30, 40), dtype=np.uint8),
            i,
            10_000 + i * 33_000_000,
            None if i == 1 else 5_000 + i * 33_333_333,
        )
        for i in range(4)
    ]
    path = tmp_path / "s.mcap"
    with SessionWriter(path) as writer:
        for frame in written:
            writer.write_frame(frame)
    with open_camera(f"file://{path}?rate=0") as cam:
        frames = list(cam)
        assert cam.calibration is None
    assert len(frames) == 4
    for got, ref in zip(frames, written, strict=True):
        np.testing.assert_array_equal(got.image, ref.image)
        assert (got.seq, got.t_host_ns, got.t_device_ns) == (
            ref.seq,
            ref.t_host_ns,
            ref.t_device_ns,
        )
    with pytest.raises(ValueError, match=r"loop do not apply to a session"):
        open_camera(f"file://{path}?loop=1")

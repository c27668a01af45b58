"""A recording carries its calibration's rig mask: the writer attaches the file's bytes, replay
gives a calibration whose mask comes from the recording (same fingerprint, same mask) after the
file is gone; recordings without the attachment replay as before, or stop in one line."""

from __future__ import annotations

import os
import tomllib
from pathlib import Path

import numpy as np
import pytest

from hal.calibration import Calibration, MirrorRing, load_calibration, save_calibration
from hal.calibration.rig_mask import read_rig_mask, write_rig_mask
from hal.errors import CalibrationError, RecordingError
from hal.recording import SessionCamera, SessionGps, SessionImu, SessionReader, SessionWriter
from hal.recording.reader import rig_mask_cache_dir
from hal.recording.writer import RIG_MASK_ATTACHMENT
from tests.unit.test_recording import (
    assert_frames_equal,
    make_fixes,
    make_frames,
    make_imu,
    replay_all,
    write_session,
)

W, H = 64, 48  # make_frames' size


@pytest.fixture(autouse=True)
def cache(tmp_path, monkeypatch) -> Path:
    """Each test's own mask cache (never the user's)."""
    monkeypatch.delenv("CACHE_DIRECTORY", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    return tmp_path / "cache" / "omnihelm" / "rig-masks"


def masked_calibration(folder: Path) -> tuple[Calibration, np.ndarray]:
    """A calibration file with ``rig_mask = "rig-mask.png"`` beside it (a radial rod), loaded."""
    folder.mkdir(parents=True, exist_ok=True)
    scene = np.ones((H, W), bool)
    scene[24:, 30:34] = False  # the rod
    write_rig_mask(scene, folder / "rig-mask.png")
    ring = MirrorRing((31.5, 23.5), (4.0, 22.0), rig_mask=str(folder / "rig-mask.png"))
    calib = Calibration(
        model="omni", size=(W, H), center=(31.5, 23.5), focal=(30.0, 30.0), xi=1.0, mirror=ring
    )
    save_calibration(calib, folder / "calibration.toml")  # names the mask relatively
    return load_calibration(folder / "calibration.toml"), scene


def test_a_recording_replays_its_mask_after_the_file_is_gone(tmp_path, cache):
    calib, scene = masked_calibration(tmp_path / "calib")
    fingerprint = calib.fingerprint()
    frames, imu, fixes = make_frames(4), make_imu(10), make_fixes(2)
    path = tmp_path / "s.mcap"
    write_session(path, frames, imu, fixes, calibration=calib)
    (tmp_path / "calib" / "rig-mask.png").unlink()

    with SessionReader(path) as reader:
        doc = tomllib.loads(reader.calibration_toml)
        assert doc["mirror"]["rig_mask"] == RIG_MASK_ATTACHMENT  # no path of this machine
        assert RIG_MASK_ATTACHMENT in reader.attachments
    camera = SessionCamera(path)
    got = camera.calibration
    assert got.fingerprint() == fingerprint
    assert np.array_equal(got.mirror.rig_scene(got.size), scene)
    assert Path(got.mirror.rig_mask).parent == cache
    assert got.with_mirror(None) == calib.with_mirror(None)
    assert_frames_equal(replay_all(SessionCamera(path, rate=0)), frames)

    # a second read (another process) finds the cached file; a tampered one is rewritten
    Path(got.mirror.rig_mask).write_bytes(b"not a png")
    again = SessionCamera(path).calibration
    assert again.mirror.rig_mask == got.mirror.rig_mask
    assert again.fingerprint() == fingerprint


def test_rerecording_a_replay_keeps_the_mask(tmp_path):
    calib, _ = masked_calibration(tmp_path / "calib")
    fingerprint = calib.fingerprint()  # of the mask's contents: computed while it is there
    first = tmp_path / "a.mcap"
    write_session(first, make_frames(2), calibration=calib)
    (tmp_path / "calib" / "rig-mask.png").unlink()
    second = tmp_path / "b.mcap"
    write_session(second, make_frames(2), calibration=SessionCamera(first).calibration)
    with SessionReader(second) as reader:
        assert reader.calibration().fingerprint() == fingerprint


def test_a_mask_that_cannot_be_read_refuses_the_recording_before_it_exists(tmp_path):
    calib, _ = masked_calibration(tmp_path / "calib")
    (tmp_path / "calib" / "rig-mask.png").unlink()
    path = tmp_path / "s.mcap"
    with pytest.raises(RecordingError, match="rig mask.*no such rig mask file") as info:
        SessionWriter(path, calibration=calib)
    assert "\n" not in str(info.value)
    assert not path.exists()


def _old_recording(path: Path, calib: Calibration, frames=(), imu=(), fixes=()) -> None:
    """A recording as the writer made it before masks were attached: the calibration names the
    mask by its absolute path, no ``rig-mask.png`` attachment (the old writer's one call)."""
    text = calib.dumps()
    assert os.path.isabs(tomllib.loads(text)["mirror"]["rig_mask"])
    with SessionWriter(path, device={"camera": "synthetic"}) as w:
        w._mcap.add_attachment(0, 0, "calibration.toml", "application/toml", text.encode())
        for sample in sorted([*frames, *imu, *fixes], key=lambda s: s.t_host_ns):
            write = {"Frame": w.write_frame, "ImuSample": w.write_imu, "GpsFix": w.write_gps}
            write[type(sample).__name__](sample)


def test_an_old_recording_replays_unchanged_where_its_mask_is(tmp_path):
    calib, _ = masked_calibration(tmp_path / "calib")
    path = tmp_path / "old.mcap"
    _old_recording(path, calib, frames=make_frames(2))
    with SessionReader(path) as reader:
        assert RIG_MASK_ATTACHMENT not in reader.attachments
    assert SessionCamera(path).calibration == calib  # the same file, the same path


def test_a_mask_neither_attached_nor_here_is_one_line_and_the_rest_replays(tmp_path):
    calib, _ = masked_calibration(tmp_path / "calib")
    frames, imu, fixes = make_frames(3), make_imu(8), make_fixes(2)
    path = tmp_path / "old.mcap"
    _old_recording(path, calib, frames=frames, imu=imu, fixes=fixes)
    (tmp_path / "calib" / "rig-mask.png").unlink()
    with pytest.raises(CalibrationError, match="rig-mask.png is not attached") as info:
        SessionCamera(path).calibration  # noqa: B018 - the property reads it
    message = str(info.value)
    assert "\n" not in message and str(path) in message and "mirror.rig_mask" in message
    assert_frames_equal(replay_all(SessionCamera(path, rate=0)), frames)
    assert len(replay_all(SessionImu(path, rate=0))) == len(imu)
    assert replay_all(SessionGps(path, rate=0)) == fixes


def test_an_attached_mask_of_another_size_is_refused_in_one_line(tmp_path):
    calib, _ = masked_calibration(tmp_path / "calib")
    path = tmp_path / "s.mcap"
    write_session(path, make_frames(1), calibration=calib)
    with SessionReader(path) as reader:
        reader.attachments[RIG_MASK_ATTACHMENT] = _png(np.ones((H, W + 2), bool), tmp_path)
        with pytest.raises(CalibrationError, match="mask is 66x48, the calibration is for 64x48"):
            reader.calibration()


def _png(scene: np.ndarray, folder: Path) -> bytes:
    write_rig_mask(scene, folder / "other.png")
    return (folder / "other.png").read_bytes()


def test_recordings_without_a_mask_are_unchanged(tmp_path, cache):
    calib, _ = masked_calibration(tmp_path / "calib")
    plain = calib.with_mirror(MirrorRing(calib.mirror.center, calib.mirror.radius))
    path = tmp_path / "s.mcap"
    write_session(path, make_frames(1), calibration=plain)
    with SessionReader(path) as reader:
        assert set(reader.attachments) == {"calibration.toml", "device.json"}
        assert reader.calibration() == plain
    assert not cache.exists()


def test_cache_dir_follows_systemd_then_xdg_then_home():
    assert rig_mask_cache_dir({"CACHE_DIRECTORY": "/var/cache/omnihelm:/x"}) == Path(
        "/var/cache/omnihelm/rig-masks"
    )
    assert rig_mask_cache_dir({"XDG_CACHE_HOME": "/c", "HOME": "/h"}) == Path(
        "/c/omnihelm/rig-masks"
    )
    assert rig_mask_cache_dir({"HOME": "/h"}) == Path("/h/.cache/omnihelm/rig-masks")


def test_calib_mask_takes_the_session_calibration_with_its_mask(tmp_path):
    """``omnihelm calib mask S.mcap`` reads the session's calibration through the reader: its
    attached mask loads though the file is gone (the command: tests/unit/test_rig_mask.py)."""
    calib, _ = masked_calibration(tmp_path / "calib")
    path = tmp_path / "s.mcap"
    fingerprint = calib.fingerprint()
    write_session(path, make_frames(2), calibration=calib)
    (tmp_path / "calib" / "rig-mask.png").unlink()
    from device.commands._calib_mask import _session_calibration

    assert _session_calibration(str(path)).fingerprint() == fingerprint
    assert read_rig_mask(_session_calibration(str(path)).mirror.rig_mask, (W, H)).shape == (H, W)

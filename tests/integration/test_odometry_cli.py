"""``omnihelm odometry`` on the real RGB-D frames, a simulated session, and bad input."""

from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from device.cli import main
from pipeline.geometry import parse_tum

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "odometry"
CALIB = str(FIXTURES / "rgbd_calibration.toml")


def _run(capsys, *argv):
    code = main(["odometry", *map(str, argv)])
    out, err = capsys.readouterr()
    return code, out, err


def test_rgbd_frames(shared_data, tmp_path, capsys):
    out = tmp_path / "rgbd.tum"
    code, stdout, err = _run(
        capsys, shared_data / "rgbd" / "color", "--calib", CALIB, "--out", out, "--json"
    )
    assert code == 0, err
    import json

    summary = json.loads(stdout)
    assert summary["frames"] == summary["poses"] == 5
    assert summary["imu"] is False
    t, poses = parse_tum(out.read_text())
    assert len(t) == 5 and t[0] == 0.0 and np.all(np.diff(t) > 0)
    assert np.allclose(poses[0], np.eye(4))


def test_sim_session_with_its_imu(tmp_path, capsys):
    uri = "sim:?building=1&walk=route&frames=8&fps=10&rate=0"
    out = tmp_path / "sim.tum"
    code, stdout, err = _run(capsys, uri, "--imu", uri, "--out", out, "--json")
    assert code == 0, err
    assert '"imu": true' in stdout
    assert len(parse_tum(out.read_text())[0]) == 8


def _frames(tmp_path, shared_data, n=3):
    folder = tmp_path / "frames"
    folder.mkdir()
    for k in range(1, n + 1):
        shutil.copy(shared_data / "rgbd" / "color" / f"{k}.png", folder / f"{k}.png")
    return folder


def _one_line_error(code, out, err):
    assert code == 2
    assert out == ""
    assert err.count("\n") == 1 and err.startswith("omnihelm odometry: error: ")


def test_empty_folder(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    res = _run(capsys, tmp_path / "empty", "--calib", CALIB, "--out", tmp_path / "t.tum")
    _one_line_error(*res)
    assert "empty" in res[2]
    assert not (tmp_path / "t.tum").exists()


def test_unreadable_image(tmp_path, shared_data, capsys):
    folder = _frames(tmp_path, shared_data)
    (folder / "4.png").write_bytes(b"not a png at all")
    res = _run(capsys, folder, "--calib", CALIB, "--out", tmp_path / "t.tum")
    _one_line_error(*res)
    assert "4.png" in res[2]


def test_images_of_two_sizes(tmp_path, shared_data, capsys):
    folder = _frames(tmp_path, shared_data)
    small = cv2.imread(str(folder / "3.png"))[:240, :320]
    cv2.imwrite(str(folder / "3.png"), small)
    res = _run(capsys, folder, "--calib", CALIB, "--out", tmp_path / "t.tum")
    _one_line_error(*res)
    assert "320x240" in res[2] or "3.png" in res[2]


def test_calibration_of_another_size(tmp_path, shared_data, capsys):
    calib = tmp_path / "half.toml"
    calib.write_text(
        Path(CALIB).read_text().replace("[640, 480]", "[320, 240]").replace("325.5", "162.5")
    )
    res = _run(capsys, _frames(tmp_path, shared_data), "--calib", calib, "--out", tmp_path / "t")
    _one_line_error(*res)
    assert "640x480" in res[2] and "320x240" in res[2]


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--camera-height", "-2"], "--camera-height"),
        (["--no-imu", "--imu", "file:///x.csv"], "--no-imu"),
    ],
)
def test_bad_options(tmp_path, shared_data, capsys, argv, needle):
    res = _run(
        capsys, shared_data / "rgbd" / "color", "--calib", CALIB, "--out", tmp_path / "t.tum", *argv
    )
    _one_line_error(*res)
    assert needle in res[2]


def test_source_without_calibration(tmp_path, shared_data, capsys):
    res = _run(capsys, shared_data / "rgbd" / "color", "--out", tmp_path / "t.tum")
    _one_line_error(*res)
    assert "--calib" in res[2]


def test_unmeasured_poses_are_marked(tmp_path, capsys):
    """Blank frames give vision nothing: their poses are carried on, and marked so."""
    import json

    from hal.calibration import load_calibration

    w, h = load_calibration(CALIB).size
    folder = tmp_path / "blank"
    folder.mkdir()
    for k in range(1, 4):
        cv2.imwrite(str(folder / f"{k}.png"), np.full((h, w), 90, np.uint8))
    out = tmp_path / "blank.tum"
    code, stdout, err = _run(capsys, folder, "--calib", CALIB, "--out", out, "--json")
    assert code == 0, err
    summary = json.loads(stdout)
    assert summary["seen"] == 0 and summary["unmeasured"] == [1, 2]
    lines = out.read_text().splitlines()
    assert lines[0].startswith("# timestamp tx ty tz qx qy qz qw")
    assert lines[1] == "# time: from the first frame (no timestamps.txt: at the folder's fps), s"
    assert lines[2].startswith("# the world frame")
    notes = [i for i, line in enumerate(lines) if line.startswith("# unmeasured")]
    assert len(notes) == 2 and all(not lines[i + 1].startswith("#") for i in notes)
    assert len(parse_tum(out.read_text())[0]) == 3  # comments are skipped by TUM readers

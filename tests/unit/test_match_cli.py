"""``omnihelm match`` on the real images of shared/data, and its bad-input errors."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from device.cli import main

ROOT = Path(__file__).resolve().parents[2]


def run(capsys, *argv):
    code = main(["match", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_rgbd_frames_json_and_overlay(shared_data, capsys, tmp_path):
    c1 = str(shared_data / "rgbd" / "color" / "1.png")
    c2 = str(shared_data / "rgbd" / "color" / "2.png")
    overlay = tmp_path / "m.png"
    code, out, err = run(capsys, c1, c2, "--points", "150", "--overlay", str(overlay), "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert set(doc) == {"points1", "points2", "matches"}
    p1, p2, m = np.array(doc["points1"]), np.array(doc["points2"]), np.array(doc["matches"])
    assert 0 < len(p1) <= 150 and 0 < len(p2) <= 150
    assert len(m) > 10
    assert m[:, 0].max() < len(p1) and m[:, 1].max() < len(p2)
    assert len(set(m[:, 0])) == len(m) and len(set(m[:, 1])) == len(m)
    img = cv2.imread(str(overlay))
    assert img is not None and img.shape == (480, 640, 3)


def test_real_catadioptric_with_its_calibration(shared_data, capsys, tmp_path):
    from hal.calibration import MirrorRing, load_calibration, save_calibration

    src = cv2.imread(str(shared_data / "catadioptric" / "outdoor_catadioptric_1920x1080.jpg"))
    crop = cv2.cvtColor(src[80:, 310:1540], cv2.COLOR_BGR2GRAY)
    img1 = tmp_path / "a.png"
    img2 = tmp_path / "b.png"
    cv2.imwrite(str(img1), crop)
    # the second frame: the first turned by 2 degrees about the mirror's centre
    ring = MirrorRing(center=(609.7, 510.9), radius=(220.0, 477.0))
    R = cv2.getRotationMatrix2D(ring.center, 2.0, 1.0)
    cv2.imwrite(str(img2), cv2.warpAffine(crop, R, (crop.shape[1], crop.shape[0])))
    calib = load_calibration(shared_data / "catadioptric" / "outdoor_mei.yaml", size=(1230, 1000))
    toml = tmp_path / "c.toml"
    save_calibration(calib.with_mirror(ring), toml)
    code, out, err = run(capsys, str(img1), str(img2), "--calib", str(toml), "--json")
    assert code == 0, err
    doc = json.loads(out)
    p1 = np.array(doc["points1"])
    r = np.linalg.norm(p1 - ring.center, axis=1)
    assert (r >= 220.0 + 4).all() and (r <= 477.0 - 4).all()
    m = np.array(doc["matches"])
    p2 = np.array(doc["points2"])
    moved = p1[m[:, 0]] @ R[:, :2].T + R[:, 2]
    err_px = np.linalg.norm(moved - p2[m[:, 1]], axis=1)
    assert len(m) > 50 and np.mean(err_px <= 2.0) > 0.8


@pytest.mark.parametrize("case", ["missing", "unreadable", "sizes", "calib_size", "points"])
def test_bad_input_one_line_exit_2(case, shared_data, capsys, tmp_path):
    c1 = str(shared_data / "rgbd" / "color" / "1.png")
    junk = tmp_path / "junk.png"
    junk.write_bytes(b"not an image")
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), np.zeros((100, 120), np.uint8))
    calib = str(ROOT / "tests" / "fixtures" / "calib" / "omnihelm_omni.toml")  # 1280x1024
    argv = {
        "missing": [c1, str(tmp_path / "nope.png")],
        "unreadable": [c1, str(junk)],
        "sizes": [c1, str(small)],
        "calib_size": [str(small), str(small), "--calib", calib],
        "points": [c1, c1, "--points", "0"],
    }[case]
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert out == "" and len(err.strip().splitlines()) == 1 and err.startswith("omnihelm match")

"""The simulator's realism check (tools/sim_bench.py): any real image with its calibration."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from tools.sim_bench import REALISM_KEYS, main, parse_crop, real_reference, realism_stats


def test_parse_crop():
    assert parse_crop(":,300:1600") == (slice(None), slice(300, 1600))
    assert parse_crop("80:,310:1540") == (slice(80, None), slice(310, 1540))
    for bad in ("300:1600", "a:b,1:2", "1:2:3,4:5"):
        with pytest.raises(ValueError):
            parse_crop(bad)


def test_real_reference_scales_the_ring_of_any_image(shared_data, tmp_path):
    d = shared_data / "catadioptric"
    img, center, radius = real_reference(
        str(d / "indoor_lab_catadioptric_1920x1080.jpg"),
        str(d / "indoor_lab_calib_results_ocamcalib.txt"),
        200.0,
        crop=parse_crop(":,300:1600"),
    )
    assert radius[1] == pytest.approx(200.0)
    assert img.shape == (360, 433)  # 1080x1300 at 200 / 600
    stats = realism_stats(img, center, radius)
    assert set(stats) == set(REALISM_KEYS)
    # the same image under another name, its ring given by hand: the same statistics
    copy = tmp_path / "frame.png"
    full = cv2.imread(str(d / "indoor_lab_catadioptric_1920x1080.jpg"), cv2.IMREAD_GRAYSCALE)
    cv2.imwrite(str(copy), full[:, 300:1600])
    img2, c2, r2 = real_reference(
        str(copy),
        str(d / "indoor_lab_calib_results_ocamcalib.txt"),
        200.0,
        ring=(674.318875, 545.872616, 235.0, 600.0),
    )
    np.testing.assert_allclose(c2, center)
    assert realism_stats(img2, c2, r2) == pytest.approx(stats, rel=1e-6)


def test_realism_refuses_a_calibration_of_another_size(shared_data, capsys):
    d = shared_data / "catadioptric"
    rc = main(
        [
            "--realism",
            "--real",
            str(d / "outdoor_catadioptric_1920x1080.jpg"),
            "--real-calib",
            str(d / "indoor_lab_calib_results_ocamcalib.txt"),
        ]
    )
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--real-crop" in err[0] and "1300x1080" in err[0]


def test_realism_needs_a_ring(shared_data, capsys):
    d = shared_data / "catadioptric"
    rc = main(
        [
            "--realism",
            "--real",
            str(d / "outdoor_catadioptric_1920x1080.jpg"),
            "--real-calib",
            str(d / "outdoor_mei.yaml"),
            "--real-crop",
            "80:,310:1540",
        ]
    )
    assert rc == 2
    assert "--real-ring" in capsys.readouterr().err

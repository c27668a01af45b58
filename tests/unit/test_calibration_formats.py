"""Calibrations both ways: every format written and read back equal for the models it holds
(the shared real files and the fixtures), a model a format cannot hold refused in one line, the
wide-angle models ds, eucm and kb in Kalibr's camchain and the TOML, and ``calib convert --to``."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from device.cli import main
from hal.calibration import (
    FORMATS,
    Calibration,
    ImuExtrinsics,
    MirrorRing,
    format_for_path,
    load_calibration,
    save_calibration,
)
from hal.calibration.kalibr import yaml_float
from hal.errors import CalibrationError
from tests.unit.test_calib_cli import FIXTURES

WIDE = FIXTURES / "kalibr_camchain_wide.yaml"
SUFFIX = {"toml": ".toml", "kalibr": ".yaml", "opencv": ".yaml", "ocamcalib": ".txt"}
IMU = ImuExtrinsics(
    [[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]], [0.01, -0.02, 0.03], 0.0042
)


def _shared(shared_data) -> dict[str, Calibration]:
    d = shared_data / "catadioptric"
    return {
        "mei": load_calibration(d / "outdoor_mei.yaml", size=(1230, 1000)),
        "ocam-txt": load_calibration(d / "indoor_lab_calib_results_ocamcalib.txt"),
        "ocam-yaml": load_calibration(d / "outdoor_scaramuzza.yaml"),
    }


def _fixtures() -> dict[str, Calibration]:
    out = {f"wide-{c}": load_calibration(WIDE, camera=c) for c in ("cam0", "cam1", "cam2")}
    out["kalibr-omni"] = load_calibration(FIXTURES / "kalibr_camchain_omni.yaml")
    out["kalibr-pinhole"] = load_calibration(FIXTURES / "kalibr_camchain_omni.yaml", camera="cam1")
    out["imucam"] = load_calibration(FIXTURES / "kalibr_imucam.yaml")
    return out


def _write_read(calib: Calibration, fmt: str, tmp_path, name: str = "out") -> Calibration:
    path = tmp_path / f"{name}-{fmt}{SUFFIX[fmt]}"
    save_calibration(calib, path, fmt)
    return load_calibration(path)


def test_the_shared_files_round_trip_exactly_in_every_format_that_holds_them(shared_data, tmp_path):
    calibs = _shared(shared_data)
    mei = calibs["mei"]
    for fmt in ("toml", "opencv"):
        assert _write_read(mei, fmt, tmp_path) == mei, fmt
    xml = tmp_path / "mei.xml"
    assert save_calibration(mei, xml) == [] and "<opencv_storage>" in xml.read_text()
    assert load_calibration(xml) == mei
    # Kalibr has no skew: the same camera without it (and with an IMU) goes there and back
    unskewed = replace(mei, skew=0.0, imu=IMU)
    assert _write_read(unskewed, "kalibr", tmp_path) == unskewed
    for name in ("ocam-txt", "ocam-yaml"):
        calib = calibs[name]
        for fmt in ("toml", "ocamcalib"):
            assert _write_read(calib, fmt, tmp_path, name) == calib, (name, fmt)
    # the real calib_results.txt's ROI line is its mirror ring, written back
    assert calibs["ocam-txt"].mirror is not None


@pytest.mark.parametrize("name", list(_fixtures()))
def test_kalibr_files_round_trip_through_kalibr_and_toml(name, tmp_path):
    calib = _fixtures()[name]
    for fmt in ("kalibr", "toml"):
        back = _write_read(calib, fmt, tmp_path, name)
        assert back == calib and back.fingerprint() == calib.fingerprint(), fmt
    if calib.model in FORMATS["opencv"]:
        assert _write_read(calib, "opencv", tmp_path, name) == replace(calib, imu=None)


def test_the_wide_models_of_a_kalibr_camchain():
    ds, eucm, kb = (load_calibration(WIDE, camera=c) for c in ("cam0", "cam1", "cam2"))
    assert (ds.model, ds.xi, ds.alpha, ds.beta, ds.distortion) == (
        "ds",
        -0.17723,
        0.59253,
        None,
        None,
    )
    assert ds.focal == (158.28, 158.27) and ds.center == (254.93, 256.9) and ds.size == (512, 512)
    assert (eucm.model, eucm.xi, eucm.alpha, eucm.beta) == ("eucm", None, 0.63015, 1.04225)
    assert kb.model == "kb" and kb.distortion[0] == 0.0034823894022493434 and kb.xi is None
    assert kb.imu is not None and kb.imu.time_offset_s == -0.0025
    # the three see the same 512x512 fisheye: their rays agree within 0.6 degrees
    px = np.array([[254.9, 256.9], [400.0, 256.9], [254.9, 60.0], [100.0, 420.0]])
    rays = [c.camera_model().lift(px) for c in (ds, eucm, kb)]
    for r in rays[1:]:
        angle = np.arccos(np.clip(np.sum(r * rays[0], axis=1), -1, 1))
        assert np.all(angle < 0.01), angle


def test_the_kalibr_text_is_kalibrs(tmp_path):
    kb = load_calibration(WIDE, camera="cam2")
    path = tmp_path / "camchain-imucam.yaml"
    save_calibration(kb, path, "kalibr")
    import yaml

    doc = yaml.safe_load(path.read_text())["cam0"]
    assert doc["camera_model"] == "pinhole" and doc["distortion_model"] == "equidistant"
    assert doc["intrinsics"] == [*kb.focal, *kb.center]
    assert doc["distortion_coeffs"] == list(kb.distortion)
    assert doc["resolution"] == [512, 512] and doc["timeshift_cam_imu"] == -0.0025
    np.testing.assert_array_equal(np.array(doc["T_cam_imu"]), kb.imu.matrix())
    ds = load_calibration(WIDE, camera="cam0")
    save_calibration(ds, path, "kalibr")
    doc = yaml.safe_load(path.read_text())["cam0"]
    assert doc["camera_model"] == "ds" and doc["intrinsics"] == [
        -0.17723,
        0.59253,
        *ds.focal,
        *ds.center,
    ]
    assert doc["distortion_model"] == "none" and "T_cam_imu" not in doc
    # floats YAML 1.1 reads back as floats, exactly
    for v in (1e-05, -2.5e-12, 3e20, 0.1, 1.0):
        assert yaml.safe_load(yaml_float(v)) == v and isinstance(
            yaml.safe_load(yaml_float(v)), float
        )


@pytest.mark.parametrize(
    ("name", "fmt", "message"),
    [
        ("ocam", "kalibr", r"out\.yaml: the kalibr format cannot hold the ocam model \(it holds"),
        ("ocam", "opencv", r"the opencv format cannot hold the ocam model"),
        ("ds", "opencv", r"the opencv format cannot hold the ds model \(it holds omni, pinhole"),
        ("kb", "ocamcalib", r"the ocamcalib format cannot hold the kb model \(it holds ocam\)"),
        ("skewed", "kalibr", r"the kalibr format cannot hold the skew \(0\.5 px\) of this omni"),
    ],
)
def test_a_model_a_format_cannot_hold_is_refused_in_one_line(name, fmt, message, tmp_path):
    calibs = {
        "ocam": load_calibration(FIXTURES / "omnihelm_ocam.toml"),
        "ds": load_calibration(WIDE),
        "kb": load_calibration(WIDE, camera="cam2"),
        "skewed": replace(load_calibration(FIXTURES / "kalibr_camchain_omni.yaml"), skew=0.5),
    }
    path = tmp_path / f"out{SUFFIX[fmt]}"
    with pytest.raises(CalibrationError, match=message) as err:
        save_calibration(calibs[name], path, fmt)
    assert "\n" not in str(err.value) and str(err.value).startswith(str(path))
    assert not path.exists()


def test_what_a_format_has_no_place_for_is_said(tmp_path):
    calib = load_calibration(FIXTURES / "kalibr_camchain_omni.yaml").with_imu(IMU)
    ringed = calib.with_mirror(MirrorRing((600.0, 500.0), (100.0, 480.0)))
    assert save_calibration(ringed, tmp_path / "a.yaml", "kalibr") == ["the mirror ring"]
    dropped = save_calibration(ringed, tmp_path / "b.yaml", "opencv")
    assert dropped == ["the mirror ring", "the IMU extrinsics"]
    assert save_calibration(ringed, tmp_path / "c.toml") == []
    ocam = load_calibration(FIXTURES / "omnihelm_ocam.toml")
    off_centre = ocam.with_mirror(MirrorRing((1.0, 2.0), (10.0, 20.0))).with_imu(IMU)
    dropped = save_calibration(off_centre, tmp_path / "d.txt")
    assert dropped == [
        "the mirror ring (its centre is not the calibration's)",
        "the IMU extrinsics",
    ]
    assert load_calibration(tmp_path / "d.txt").mirror is None


def test_the_format_of_an_output_path():
    assert format_for_path("a/calibration.toml") == "toml"
    assert format_for_path("calib_results.TXT") == "ocamcalib"
    assert format_for_path("omnidir.xml") == "opencv"
    assert format_for_path("calibration") == "toml"  # as before: TOML unless said otherwise
    with pytest.raises(CalibrationError, match=r"x\.yaml: a \.yaml calibration is kalibr's or"):
        format_for_path("x.yaml")


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "cam0:\n  camera_model: ds\n  intrinsics: [0.1, 0.5, 300, 300, 320, 240]\n"
            "  distortion_model: radtan\n  distortion_coeffs: [0, 0, 0, 0]\n"
            "  resolution: [640, 480]\n",
            r"key 'cam0\.distortion_model': expected 'none' for camera_model 'ds'.*'radtan'",
        ),
        (
            "cam0:\n  camera_model: eucm\n  intrinsics: [0.5, 1.0, 300, 300, 320]\n"
            "  resolution: [640, 480]\n",
            r"key 'cam0\.intrinsics': expected 6 numbers \[alpha, beta, fu, fv, pu, pv\]",
        ),
        (
            "cam0:\n  camera_model: eucm\n  intrinsics: [1.5, 1.0, 300, 300, 320, 240]\n"
            "  resolution: [640, 480]\n",
            r"key 'alpha': expected a number in \[0, 1\) for model 'eucm', got 1\.5",
        ),
        (
            "cam0:\n  camera_model: pinhole\n  intrinsics: [300, 300, 320, 240]\n"
            "  distortion_model: equidistant\n  distortion_coeffs: [0.1, 0.01]\n"
            "  resolution: [640, 480]\n",
            r"key 'cam0\.distortion_coeffs': expected 4 numbers \[k1, k2, k3, k4\]",
        ),
        (
            "cam0:\n  camera_model: omni\n  intrinsics: [0.9, 300, 300, 320, 240]\n"
            "  distortion_model: equidistant\n  distortion_coeffs: [0, 0, 0, 0]\n"
            "  resolution: [640, 480]\n",
            r"'cam0\.distortion_model': expected 'radtan', 'none' for camera_model 'omni'",
        ),
    ],
)
def test_bad_kalibr_wide_models_give_one_line(text, message, tmp_path):
    path = tmp_path / "camchain.yaml"
    path.write_text(text)
    with pytest.raises(CalibrationError, match=message) as err:
        load_calibration(path)
    assert "\n" not in str(err.value) and str(path) in str(err.value)


def test_the_toml_of_the_wide_models(tmp_path):
    text = """[camera]
model = "ds"
size = [512, 512]
xi = -0.2
alpha = 0.6
focal = [158.0, 158.5]
center = [255.0, 256.5]
"""
    ds = Calibration.loads(text)
    assert (ds.model, ds.xi, ds.alpha, ds.distortion) == ("ds", -0.2, 0.6, None)
    assert Calibration.loads(ds.dumps()) == ds
    with pytest.raises(CalibrationError, match=r"key 'camera\.beta': expected only the keys"):
        Calibration.loads(text + "beta = 1.0\n")
    with pytest.raises(CalibrationError, match=r"missing key 'camera\.alpha'"):
        Calibration.loads(text.replace("alpha = 0.6\n", ""))
    kb = Calibration.loads(
        '[camera]\nmodel = "kb"\nsize = [512, 512]\nfocal = [190.0, 190.0]\n'
        "center = [255.0, 256.0]\ndistortion = [0.003, 0.0007, -0.002, 0.0002]\n"
    )
    assert kb.distortion == (0.003, 0.0007, -0.002, 0.0002) and kb.skew == 0.0
    assert set(kb.to_dict()) == {
        "model",
        "size",
        "xi",
        "focal",
        "center",
        "distortion",
        "mirror",
        "imu",
    }
    eucm = load_calibration(WIDE, camera="cam1")
    assert {"alpha", "beta"} <= set(eucm.to_dict()) and "skew" not in eucm.to_dict()
    assert Calibration.from_dict(eucm.to_dict()) == eucm


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"model": "ds", "xi": 0.1}, r"key 'alpha': expected a number in \[0, 1\)"),
        ({"model": "eucm", "alpha": 0.5}, r"key 'beta': expected a number > 0"),
        ({"model": "eucm", "alpha": 0.5, "beta": 1.0, "xi": 0.3}, r"key 'xi': expected absent"),
        ({"model": "ds", "xi": 0.1, "alpha": 0.5, "beta": 1.0}, r"key 'beta': expected absent"),
        ({"model": "omni", "xi": 0.1, "alpha": 0.5}, r"key 'alpha': expected absent"),
        (
            {"model": "ds", "xi": 0.1, "alpha": 0.5, "distortion": (0.0,) * 4},
            r"key 'distortion': expected absent for model 'ds'",
        ),
        ({"model": "kb", "skew": 0.5}, r"key 'skew': expected 0 for model 'kb'"),
    ],
)
def test_constructed_wide_calibrations_are_checked(kwargs, message):
    with pytest.raises(CalibrationError, match=message):
        Calibration(size=(640, 480), center=(320.0, 240.0), focal=(300.0, 300.0), **kwargs)


@pytest.mark.parametrize("camera", ["cam0", "cam1", "cam2"])
def test_crop_and_scale_of_the_wide_models_see_the_same_rays(camera):
    calib = load_calibration(WIDE, camera=camera)
    px = np.array([[254.9, 256.9], [400.0, 256.9], [100.0, 420.0]])
    ref = calib.camera_model().lift(px)
    cropped = calib.cropped(10, 20, 480, 480).camera_model().lift(px - [10, 20])
    scaled = calib.scaled(0.5).camera_model().lift(0.5 * (px + 0.5) - 0.5)
    np.testing.assert_allclose(cropped, ref, atol=1e-12)
    np.testing.assert_allclose(scaled, ref, atol=1e-12)


def test_calib_convert_to_every_format(capsys, tmp_path, shared_data):
    src = shared_data / "catadioptric" / "indoor_lab_calib_results_ocamcalib.txt"
    out = tmp_path / "calib_results.txt"
    assert main(["calib", "convert", str(src), str(out)]) == 0  # .txt: OCamCalib's
    text, _ = capsys.readouterr()
    assert "wrote" in text and "ocamcalib" in text
    assert load_calibration(out) == load_calibration(src)
    kb_yaml = tmp_path / "camchain.yaml"
    assert (
        main(["calib", "convert", str(WIDE), str(kb_yaml), "--camera", "cam2", "--to", "kalibr"])
        == 0
    )
    capsys.readouterr()
    assert load_calibration(kb_yaml) == load_calibration(WIDE, camera="cam2")
    mei = tmp_path / "omnidir.yaml"
    argv = ["calib", "convert", str(FIXTURES / "kalibr_imucam.yaml"), str(mei), "--to", "opencv"]
    assert main([*argv, "--json"]) == 0
    doc = json.loads(capsys.readouterr()[0])
    assert doc["format"] == "opencv" and doc["not_written"] == ["the IMU extrinsics"]
    assert load_calibration(mei) == load_calibration(FIXTURES / "kalibr_imucam.yaml").with_imu(None)
    assert main(argv[:-2]) == 2  # .yaml without --to
    err = capsys.readouterr()[1]
    assert "omnidir.yaml: a .yaml calibration is kalibr's or opencv's" in err
    assert main(["calib", "convert", str(src), str(tmp_path / "x.yaml"), "--to", "kalibr"]) == 2
    err = capsys.readouterr()[1].strip()
    assert err.endswith(
        "x.yaml: the kalibr format cannot hold the ocam model "
        "(it holds omni, pinhole, kb, ds, eucm)"
    )
    assert len(err.splitlines()) == 1 and not (tmp_path / "x.yaml").exists()


def test_a_kb_distortion_that_leaves_the_image_without_rays_is_refused(tmp_path):
    """The radtan models' rule holds for kb's k1..k4: d(theta) turning back at 10 degrees leaves
    most pixels without a ray."""
    path = tmp_path / "kb.toml"
    path.write_text(
        '[camera]\nmodel = "kb"\nsize = [512, 512]\nfocal = [190.0, 190.0]\n'
        "center = [255.0, 256.0]\ndistortion = [-10.0, 0.0, 0.0, 0.0]\n"
    )
    with pytest.raises(CalibrationError, match=r"kb\.toml: key 'distortion': expected .* usable"):
        load_calibration(path)

"""Calibration files: each reader on a real or realistic file, round trips, crop, scale, errors."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from hal.calibration import Calibration, MirrorRing, load_calibration, save_calibration
from hal.camera_model import OcamModel, OmniModel
from hal.errors import CalibrationError

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "calib"
MEI = {  # outdoor_mei.yaml, for the crop img[80:, 310:1540] of outdoor_catadioptric_1920x1080.jpg
    "xi": 1.518101310566618789,
    "focal": (4.713502901972780137e02, 4.637532551380899122e02),
    "center": (6.168342517755241943e02, 5.187616735013154994e02),
    "skew": 9.326437725584912908e-01,
    "distortion": (-1.506407162284525147e-01, 6.715185517729774789e-01, -1.959992256241554695e-02,
                   -5.398566865249176602e-03),
}  # fmt: skip


def assert_is_mei(calib: Calibration, size=(1230, 1000)) -> None:
    assert calib.model == "omni"
    assert calib.size == size
    assert calib.xi == pytest.approx(MEI["xi"], rel=1e-15)
    np.testing.assert_allclose(calib.focal, MEI["focal"], rtol=1e-15)
    np.testing.assert_allclose(calib.center, MEI["center"], rtol=1e-15)
    np.testing.assert_allclose(calib.distortion, MEI["distortion"], rtol=1e-15)
    assert calib.skew == pytest.approx(MEI["skew"], rel=1e-15)


# ---------------------------------------------------------------- readers
def test_plain_yaml_k_d_xi_real_file(shared_data):
    path = shared_data / "catadioptric" / "outdoor_mei.yaml"
    assert_is_mei(load_calibration(path, size=(1230, 1000)))
    with pytest.raises(CalibrationError, match=r"outdoor_mei\.yaml.*image_width.*--size W H"):
        load_calibration(path)  # the file has no image size


@pytest.mark.parametrize("name", ["omnidir_opencv.yml", "omnidir_opencv.xml"])
def test_opencv_filestorage_yaml_and_xml(name):
    calib = load_calibration(FIXTURES / name, size=(1230, 1000))
    assert_is_mei(calib)
    assert calib.mirror is None
    if name.endswith(".yml"):  # it stores image_width/image_height itself
        assert_is_mei(load_calibration(FIXTURES / name))
        with pytest.raises(CalibrationError, match="image_width/image_height.*1280, 1024"):
            load_calibration(FIXTURES / name, size=(1280, 1024))


def test_opencv_filestorage_written_by_opencv(tmp_path):
    """A file written by cv2.FileStorage itself (the header OpenCV 4 or 5 writes)."""
    import cv2

    path = tmp_path / "omni.yml"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    K = np.array([[MEI["focal"][0], MEI["skew"], MEI["center"][0]],
                  [0.0, MEI["focal"][1], MEI["center"][1]], [0.0, 0.0, 1.0]])  # fmt: skip
    fs.write("K", K)
    fs.write("D", np.array([MEI["distortion"]]))
    fs.write("xi", MEI["xi"])
    fs.write("image_width", 1230)
    fs.write("image_height", 1000)
    fs.release()
    assert_is_mei(load_calibration(path))


def test_kalibr_camchain_omni_and_pinhole():
    path = FIXTURES / "kalibr_camchain_omni.yaml"
    assert_is_mei(dataclasses.replace(load_calibration(path), skew=MEI["skew"]))
    cam1 = load_calibration(path, camera="cam1")
    assert cam1.model == "pinhole" and cam1.size == (752, 480)
    assert cam1.focal == (458.654, 457.296) and cam1.center == (367.215, 248.375)
    assert isinstance(cam1.camera_model(), OmniModel) and cam1.camera_model().xi == 0.0
    with pytest.raises(CalibrationError, match="no camera 'cam7'.*cam0, cam1"):
        load_calibration(path, camera="cam7")


def test_ocamcalib_calib_results_real_file(shared_data):
    calib = load_calibration(
        shared_data / "catadioptric" / "indoor_lab_calib_results_ocamcalib.txt"
    )
    assert calib.model == "ocam"
    assert calib.size == (1300, 1080)  # file: "height width" = 1080 1300
    assert calib.center == (674.318875, 545.872616)  # file: row 545.87, column 674.32
    assert calib.polynomial == (-2.665880e02, 0.0, 1.220001e-03, -5.781730e-07, 2.003631e-09)
    assert len(calib.inverse_polynomial) == 12 and calib.inverse_polynomial[0] == 443.183827
    assert calib.affine == (0.999998, 0.000003, 0.000026)
    assert calib.mirror == MirrorRing((674.318875, 545.872616), (235.0, 600.0))  # "ROI max min"
    assert isinstance(calib.camera_model(), OcamModel)
    assert calib.to_dict()["xi"] is None and calib.to_dict()["focal"] is None


def test_ocamcalib_as_yaml_real_file(shared_data):
    calib = load_calibration(shared_data / "catadioptric" / "outdoor_scaramuzza.yaml")
    assert calib.model == "ocam" and calib.size == (1230, 1000)
    assert calib.center == (608.819613, 489.624522)  # xy: [row, column] swapped
    assert calib.affine == (0.998454, -0.008966, -0.008322)
    assert len(calib.polynomial) == 5 and len(calib.inverse_polynomial) == 17


def test_product_toml_example_of_the_issue():
    calib = load_calibration(FIXTURES / "omnihelm_omni.toml")
    assert calib.to_dict() == {
        "model": "omni",
        "size": [1280, 1024],
        "xi": 1.3217,
        "focal": [346.85, 346.78],
        "center": [644.54, 520.33],
        "distortion": [0.0731, 0.0754, 0.0006, -0.0010],
        "skew": 0.0,
        "mirror": {"center": [644.5, 520.3], "radius": [80.0, 500.0]},
        "imu": None,
    }
    pinhole = load_calibration(FIXTURES / "omnihelm_pinhole.toml")
    assert pinhole.to_dict()["xi"] == 0.0 and pinhole.to_dict()["distortion"] == [0.0] * 4
    assert pinhole.to_dict()["mirror"] is None


def test_ocam_toml_matches_the_calib_results_file(shared_data):
    txt = load_calibration(shared_data / "catadioptric" / "indoor_lab_calib_results_ocamcalib.txt")
    assert load_calibration(FIXTURES / "omnihelm_ocam.toml") == txt


@pytest.mark.parametrize(
    "source",
    ["omnihelm_omni.toml", "omnihelm_pinhole.toml", "omnihelm_ocam.toml", "omnidir_opencv.yml",
     "kalibr_camchain_omni.yaml"],
)  # fmt: skip
def test_save_then_load_is_exact(source, tmp_path):
    calib = load_calibration(FIXTURES / source)
    out = tmp_path / "calibration.toml"
    save_calibration(calib, out)
    assert load_calibration(out) == calib
    assert out.stat().st_mode & 0o777 == 0o644
    assert not list(tmp_path.glob(".calibration.toml.*"))  # no temp file left behind


# ---------------------------------------------------------------- crop and resize
def test_cropped_calibration_sees_the_same_rays(shared_data):
    """outdoor_mei.yaml is for img[80:, 310:1540]: given for the full image, same ray per pixel."""
    crop = load_calibration(shared_data / "catadioptric" / "outdoor_mei.yaml", size=(1230, 1000))
    full = crop.cropped(-310, -80, 1920, 1080)
    assert full.size == (1920, 1080)
    assert full.center == pytest.approx((MEI["center"][0] + 310, MEI["center"][1] + 80))
    px_crop = np.array([[616.0, 518.0], [200.0, 300.0], [1000.0, 900.0]])
    np.testing.assert_allclose(
        full.camera_model().lift(px_crop + [310, 80]), crop.camera_model().lift(px_crop), atol=1e-12
    )
    assert full.cropped(310, 80, 1230, 1000) == dataclasses.replace(
        crop, center=full.cropped(310, 80, 1230, 1000).center
    )
    assert full.cropped(310, 80, 1230, 1000).center == pytest.approx(crop.center, abs=1e-12)
    with pytest.raises(ValueError, match="positive"):
        crop.cropped(0, 0, 0, 10)


@pytest.mark.parametrize("name", ["omnihelm_omni.toml", "omnihelm_ocam.toml"])
def test_scaled_calibration_sees_the_same_rays(name):
    calib = load_calibration(FIXTURES / name)
    half = calib.scaled(0.5)
    assert half.size == (calib.size[0] // 2, calib.size[1] // 2)
    rng = np.random.default_rng(2)
    cx, cy = calib.center
    ang, rad = rng.uniform(-np.pi, np.pi, 200), rng.uniform(100, 450, 200)
    px = np.stack([cx + rad * np.cos(ang), cy + rad * np.sin(ang)], axis=1)
    px_half = 0.5 * (px + 0.5) - 0.5  # pixel centres of the half-size image
    np.testing.assert_allclose(
        half.camera_model().lift(px_half), calib.camera_model().lift(px), atol=1e-9
    )
    assert half.mirror.radius == (calib.mirror.radius[0] / 2, calib.mirror.radius[1] / 2)
    with pytest.raises(ValueError, match="whole pixels"):
        calib.scaled(0.3333)


# ---------------------------------------------------------------- bad input
BAD = [
    ("bad_missing_focal.toml", r"missing key 'camera\.focal' \(2 numbers \[fx, fy\]"),
    ("bad_wrong_type.toml", r"key 'camera\.focal': expected 2 numbers .*got '346\.85, 346\.78'"),
    ("bad_nan_xi.toml", r"key 'camera\.xi': expected a number >= 0 \(finite\), got nan"),
    ("bad_inf_center.toml", r"key 'camera\.center': expected .*\(finite\), got \[inf, 520\.33\]"),
    ("bad_zero_focal.toml", r"key 'camera\.focal': expected focal lengths > 0, got \[0\.0, 346"),
    ("bad_negative_xi.toml", r"key 'camera\.xi': expected xi >= 0, got -0\.2"),
    ("bad_truncated.toml", r"not valid TOML: Unclosed array"),
    ("bad_truncated_opencv.yml", r"not a readable OpenCV FileStorage file: .*Parsing error"),
    ("bad_truncated_opencv.xml", r"not a readable OpenCV FileStorage file: .*Parsing error"),
    ("bad_truncated_calib_results.txt", r"missing key 'invpol' \(the inverse mapping polynomial"),
    (
        "bad_kalibr_model.yaml",
        r"key 'cam0\.camera_model': expected 'omni', 'pinhole', 'ds' or 'eucm'.*'omni-radtan'",
    ),
    ("bad_nan_opencv.yml", r"key 'D': expected 4 numbers \[k1, k2, p1, p2\] \(finite\), got \[nan"),
]


@pytest.mark.parametrize(("name", "message"), BAD, ids=[b[0] for b in BAD])
def test_bad_file_gives_one_line_naming_file_and_key(name, message):
    with pytest.raises(CalibrationError, match=message) as info:
        load_calibration(FIXTURES / name)
    text = str(info.value)
    assert text.startswith(str(FIXTURES / name) + ": ")
    assert "\n" not in text


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("", "empty file"),
        ("hello world\n", "unknown calibration format"),
        ("[camera]\nmodel = 'fisheye'\n", r"key 'camera\.model': expected one of"),
        ("[camera]\nmodel = 'omni'\nsize = [640.5, 480]\n", r"camera\.size.*positive integers"),
        ("[camera]\nmodel = 'omni'\nfocl = [1, 1]\n", r"key 'camera\.focl': expected only"),
        ("[camera]\nmodel = 'pinhole'\nsize = [64, 48]\nfocal = [50.0, 50.0]\ncenter = [32.0, 24.0]"
         "\n[mirror]\ncenter = [32.0, 24.0]\nradius = [30.0, 10.0]\n",
         r"mirror\.radius': expected 0 <= r_min < r_max"),
        ("[camera]\nmodel = 'ocam'\nsize = [64, 48]\ncenter = [32.0, 24.0]\npolynomial = [5.0, 1.0]"
         "\ninverse_polynomial = [1.0, 2.0]\naffine = [1.0, 0.0, 0.0]\n",
         r"camera\.polynomial': expected a0 < 0"),
        ("K: [500, 0, 320, 0, 500, 240, 0, 0, 1]\nD: [0, 0, 0]\nXi: [1.0]\n", r"'D': expected 4"),
        ("K: [500, 0, 320, 0, 500]\n", r"key 'K': expected a 3x3 camera matrix"),
        ("cam0:\n  camera_model: omni\n  intrinsics: [1.0, 300, 300, 320]\n", r"cam0\.intrinsics"),
        ("a: [1, 2\n", r"not valid YAML: .* at line"),
    ],
)  # fmt: skip
def test_bad_content(tmp_path, content, message):
    suffix = ".toml" if content.startswith("[camera]") else ".yaml"
    if content in ("", "hello world\n"):
        suffix = ".txt"
    path = tmp_path / f"calib{suffix}"
    path.write_text(content)
    with pytest.raises(CalibrationError, match=message) as info:
        load_calibration(path, size=(640, 480))
    assert "\n" not in str(info.value) and str(path) in str(info.value)


def test_unreadable_file(tmp_path):
    with pytest.raises(CalibrationError, match=r"nope\.toml: cannot read: No such file"):
        load_calibration(tmp_path / "nope.toml")
    (tmp_path / "bin.yaml").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(CalibrationError, match="not UTF-8"):
        load_calibration(tmp_path / "bin.yaml")


def test_constructed_calibration_is_checked():
    with pytest.raises(CalibrationError, match="focal"):
        Calibration("omni", (64, 48), (32.0, 24.0), focal=(-1.0, 1.0), xi=1.0)
    with pytest.raises(CalibrationError, match="xi"):
        Calibration("omni", (64, 48), (32.0, 24.0), focal=(1.0, 1.0), xi=float("nan"))
    with pytest.raises(CalibrationError, match="radius"):
        MirrorRing((1.0, 1.0), (5.0, 5.0))


# ---------------------------------------------------------------- review additions
OPENCV_K = "K: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ {} ]\n"
OPENCV_SIZE = "image_width: 640\nimage_height: 480\n"


@pytest.mark.parametrize(
    ("body", "message"),
    [
        # a matrix whose data is shorter than rows x cols (a cut-off or hand-edited file)
        (OPENCV_K.format("500., 0., 320.") + OPENCV_SIZE, r"key 'K': expected a 3x3 camera"),
        ("K:\n   a: 1\n" + OPENCV_SIZE, r"key 'K': expected a 3x3 camera"),  # a map, no matrix
        ("", r"missing key 'K'"),  # the header and nothing else
    ],
    ids=["short-matrix-data", "map-not-matrix", "header-only"],
)
def test_opencv_filestorage_bad_nodes_give_one_line(tmp_path, body, message):
    path = tmp_path / "omni.yml"
    path.write_text("%YAML:1.0\n---\n" + body)
    with pytest.raises(CalibrationError, match=message) as info:
        load_calibration(path)
    assert str(info.value).startswith(f"{path}: ") and "\n" not in str(info.value)


def test_opencv_filestorage_ignores_an_unreadable_key_it_does_not_use(tmp_path):
    path = tmp_path / "omni.yml"
    k = "500., 0., 320., 0., 500., 240., 0., 0., 1."
    path.write_text("%YAML:1.0\n---\n" + OPENCV_K.format(k) + OPENCV_SIZE + "notes:\n   by: me\n")
    calib = load_calibration(path)
    assert calib.model == "pinhole" and calib.focal == (500.0, 500.0) and calib.size == (640, 480)


def test_plain_yaml_with_a_document_marker(tmp_path):
    """'---' starts many YAML files; it is not an OCamCalib number line."""
    path = tmp_path / "mei.yaml"
    path.write_text("---\nK: [500, 0, 320, 0, 500, 240, 0, 0, 1]\nD: [0.1, 0, 0, 0]\nXi: [1.2]\n")
    calib = load_calibration(path, size=(640, 480))
    assert calib.model == "omni" and calib.xi == 1.2 and calib.distortion == (0.1, 0.0, 0.0, 0.0)


def test_saved_toml_loads_under_any_file_name(tmp_path):
    """save_calibration starts the file with a comment; the reader must still know it is TOML."""
    calib = load_calibration(FIXTURES / "omnihelm_omni.toml")
    out = tmp_path / "helmet.calib"
    save_calibration(calib, out)
    assert load_calibration(out) == calib
    mirror_first = tmp_path / "mirror_first.cfg"
    mirror_first.write_text((FIXTURES / "omnihelm_omni.toml").read_text().split("[mirror]")[1])
    mirror_first.write_text("[mirror]" + mirror_first.read_text() + "\n" + out.read_text())
    with pytest.raises(CalibrationError, match=r"mirror_first\.cfg: .*mirror"):
        load_calibration(mirror_first)  # a TOML (duplicate [mirror]), not "unknown format"


@pytest.mark.parametrize(
    ("line", "replacement", "key"),
    [("5 -2.665880e+02", "5 nan", "pol"), ("12 443.183827", "12 inf", "invpol")],
)
def test_ocamcalib_non_finite_coefficient_names_the_key(
    shared_data, tmp_path, line, replacement, key
):
    text = (shared_data / "catadioptric" / "indoor_lab_calib_results_ocamcalib.txt").read_text()
    assert line in text
    path = tmp_path / "calib_results.txt"
    path.write_text(text.replace(line, replacement))
    with pytest.raises(CalibrationError, match=rf"key '{key}': expected finite coeff.*(nan|inf)"):
        load_calibration(path)


def test_scaled_follows_opencv_resize_pixel_centres():
    """Independent of scaled()'s formula: a blob's centroid before and after cv2.resize."""
    import cv2

    w, h, x0, y0 = 160, 120, 70.3, 51.7
    yy, xx = np.mgrid[0:h, 0:w]
    img = np.exp(-((xx - x0) ** 2 + (yy - y0) ** 2) / (2 * 6.0**2))
    small = cv2.resize(img, (w // 2, h // 2), interpolation=cv2.INTER_AREA)
    sy, sx = np.mgrid[0 : h // 2, 0 : w // 2]
    centroid = ((small * sx).sum() / small.sum(), (small * sy).sum() / small.sum())
    calib = Calibration("pinhole", (w, h), (x0, y0), focal=(100.0, 100.0)).scaled(0.5)
    assert calib.center == pytest.approx(centroid, abs=1e-3)  # a plain u/2 is 0.25 px off


@pytest.mark.parametrize("name", ["omnihelm_omni.toml", "kalibr_camchain_omni.yaml"])
def test_given_size_must_agree_with_the_file(name):
    """load_calibration's contract: a given size must agree with a file that stores one."""
    calib = load_calibration(FIXTURES / name)
    assert load_calibration(FIXTURES / name, size=calib.size) == calib
    with pytest.raises(CalibrationError, match=r"\[640, 480\]") as info:
        load_calibration(FIXTURES / name, size=(640, 480))
    assert str(info.value).startswith(f"{FIXTURES / name}: ") and "\n" not in str(info.value)

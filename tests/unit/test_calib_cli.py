"""``omnihelm calib``: every subcommand in-process, bad input (one line, exit 2), one real run."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from device.cli import main
from hal.calibration import load_calibration

ROOT = Path(__file__).resolve().parents[2]
FIXTURES = ROOT / "tests" / "fixtures" / "calib"
OMNI = str(FIXTURES / "omnihelm_omni.toml")


def run(capsys, *argv: str) -> tuple[int, str, str]:
    status = main(["calib", *argv])
    out, err = capsys.readouterr()
    return status, out, err


def test_show_json_has_the_toml_keys(capsys):
    status, out, err = run(capsys, "show", OMNI, "--json")
    assert status == 0 and err == ""
    doc = json.loads(out)
    assert {"model", "size", "xi", "focal", "center", "distortion", "mirror"} <= set(doc)
    assert doc == load_calibration(OMNI).to_dict()
    assert doc["mirror"] == {"center": [644.5, 520.3], "radius": [80.0, 500.0]}


def test_show_human_readable_and_crop_scale(capsys, shared_data):
    mei = str(shared_data / "catadioptric" / "outdoor_mei.yaml")
    status, out, _ = run(capsys, "show", mei, "--size", "1230", "1000")
    assert status == 0
    assert "omni camera, 1230x1000 px" in out and "xi" in out and "mirror" in out
    status, out, _ = run(
        capsys, "show", mei, "--size", "1230", "1000", "--crop", "-310", "-80", "1920", "1080",
        "--scale", "0.5", "--json",
    )  # fmt: skip
    doc = json.loads(out)
    assert doc["size"] == [960, 540]
    assert doc["center"][0] == pytest.approx(0.5 * (616.8342517755242 + 310 + 0.5) - 0.5)


def test_convert_writes_the_product_toml(capsys, tmp_path, shared_data):
    out_path = tmp_path / "calibration.toml"
    src = shared_data / "catadioptric" / "indoor_lab_calib_results_ocamcalib.txt"
    status, out, _ = run(capsys, "convert", str(src), str(out_path))
    assert status == 0 and "wrote" in out
    assert load_calibration(out_path) == load_calibration(src)
    status, _, _ = run(
        capsys, "convert", str(FIXTURES / "kalibr_camchain_omni.yaml"), str(out_path),
        "--mirror", "616.8", "518.8", "220", "477",
    )  # fmt: skip
    calib = load_calibration(out_path)
    assert status == 0 and calib.model == "omni" and calib.mirror.radius == (220.0, 477.0)


def test_lift_json(capsys):
    status, out, _ = run(
        capsys, "lift", OMNI, "--pixel", "644.54", "520.33", "--pixel", "900", "500",
        "--pixel", "0", "0", "--json",
    )  # fmt: skip
    assert status == 0
    bearings = json.loads(out)["bearings"]
    assert bearings[0] == pytest.approx([0.0, 0.0, 1.0], abs=1e-12)
    expect = load_calibration(OMNI).camera_model().lift(np.array([[900.0, 500.0]]))[0]
    assert bearings[1] == pytest.approx(expect.tolist(), abs=1e-15)
    assert bearings[2] is None  # the image corner is outside the mirror's image: no ray


def test_project_json_and_text(capsys):
    status, out, _ = run(
        capsys, "project", OMNI, "--point", "0", "0", "2", "--point", "0", "0", "-1",
        "--point", "1", "0", "-0.3", "--json",
    )  # fmt: skip
    assert status == 0
    pixels = json.loads(out)["pixels"]
    assert pixels[0] == pytest.approx([644.54, 520.33], abs=1e-9)
    assert pixels[1] is None  # behind the mirror (xi > 1)
    assert pixels[2] is not None and 0 <= pixels[2][0] < 1280
    status, out, _ = run(capsys, "project", OMNI, "--point", "0", "0", "-1")
    assert status == 0 and "not seen" in out


def test_lift_then_project_round_trip_through_the_cli(capsys):
    _, out, _ = run(capsys, "lift", OMNI, "--pixel", "300.25", "700.5", "--json")
    x, y, z = json.loads(out)["bearings"][0]
    _, out, _ = run(capsys, "project", OMNI, "--point", repr(x), repr(y), repr(z), "--json")
    assert json.loads(out)["pixels"][0] == pytest.approx([300.25, 700.5], abs=1e-6)


def test_ring_json_on_the_real_image(capsys, shared_data):
    image = shared_data / "catadioptric" / "indoor_lab_catadioptric_1920x1080.jpg"
    status, out, _ = run(capsys, "ring", str(image), "--crop", "300", "0", "1300", "1080", "--json")
    assert status == 0
    mirror = json.loads(out)["mirror"]
    assert set(mirror) == {"center", "radius"}
    assert mirror["radius"][1] == pytest.approx(600.0, abs=10.0)  # OCamCalib ROI: 235..600
    status, out, _ = run(capsys, "ring", str(image))
    assert status == 0 and "radius" in out


def test_bench_json(capsys):
    status, out, _ = run(capsys, "bench", OMNI, "--scale", "0.25", "--repeat", "1", "--json")
    doc = json.loads(out)
    assert status == 0 and doc["size"] == [320, 256] and doc["rows"] == 320 * 256
    assert all(doc[k] > 0 for k in ("lift_numpy_s", "lift_numba_s", "project_numba_s"))


BAD = [
    (["show", str(FIXTURES / "bad_missing_focal.toml")], "missing key 'camera.focal'"),
    (["show", str(FIXTURES / "bad_wrong_type.toml")], "key 'camera.focal': expected 2 numbers"),
    (["show", str(FIXTURES / "bad_nan_xi.toml")], "key 'camera.xi': expected a number >= 0"),
    (["lift", str(FIXTURES / "bad_inf_center.toml"), "--pixel", "1", "1"], "(finite)"),
    (["show", str(FIXTURES / "bad_zero_focal.toml")], "expected focal lengths > 0"),
    (["show", str(FIXTURES / "bad_negative_xi.toml")], "expected xi >= 0, got -0.2"),
    (["show", str(FIXTURES / "bad_truncated.toml")], "not valid TOML"),
    (["convert", str(FIXTURES / "bad_truncated_opencv.yml"), "/nonexistent/x.toml"], "FileStorage"),
    (["show", str(FIXTURES / "bad_truncated_calib_results.txt")], "missing key 'invpol'"),
    (["show", str(FIXTURES / "bad_kalibr_model.yaml")], "'cam0.camera_model'"),
    (["show", str(FIXTURES / "bad_nan_opencv.yml")], "key 'D'"),
    (["show", str(FIXTURES / "bad_short_matrix_opencv.yml")], "key 'K': expected a 3x3"),
    (["show", str(FIXTURES / "does_not_exist.toml")], "cannot read: No such file"),
    (["ring", str(FIXTURES / "omnihelm_omni.toml")], "not a readable image"),
    (["show", OMNI, "--scale", "0.3333"], "does not give whole pixels"),
]


@pytest.mark.parametrize(
    ("argv", "message"), BAD, ids=[f"{a[0]}-{Path(a[1]).name}" for a, _ in BAD]
)
def test_bad_input_one_line_exit_2(capsys, argv, message):
    status, out, err = run(capsys, *argv)
    assert status == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("omnihelm calib: error: ") and message in lines[0]
    if argv[0] != "ring" and "--scale" not in argv:
        assert argv[1] in lines[0]  # names the file


def test_every_subcommand_has_help(capsys):
    for sub in ("show", "convert", "lift", "project", "ring", "bench"):
        with pytest.raises(SystemExit) as info:
            main(["calib", sub, "--help"])
        assert info.value.code == 0
        assert "usage: omnihelm calib " + sub in capsys.readouterr().out


def test_real_process_bad_file_exit_2_no_traceback():
    exe = Path(sys.executable).with_name("omnihelm")
    proc = subprocess.run(
        [str(exe), "calib", "show", str(FIXTURES / "bad_negative_xi.toml"), "--json"],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
    )
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert proc.stderr.strip().count("\n") == 0 and "Traceback" not in proc.stderr
    assert "bad_negative_xi.toml: key 'camera.xi': expected xi >= 0" in proc.stderr


def test_ring_without_a_mirror_names_the_image(capsys, tmp_path):
    import cv2

    image = tmp_path / "uniform.png"
    cv2.imwrite(str(image), np.full((200, 300), 90, np.uint8))
    status, out, err = run(capsys, "ring", str(image), "--json")
    assert status == 2 and out == ""
    assert err.strip().count("\n") == 0
    assert err.startswith(f"omnihelm calib: error: {image}: ") and "no mirror" in err


def test_bench_rejects_zero_repeats(capsys):
    status, out, err = run(capsys, "bench", OMNI, "--scale", "0.125", "--repeat", "0")
    assert status == 2 and out == ""
    assert err.strip() == "omnihelm calib: error: --repeat must be >= 1, got 0"


def test_show_says_from_how_far_the_floor_is_in_view(capsys, tmp_path, shared_data):
    """The real Mei mirror with its image's ring (``eval real``'s) sees down to 20 deg below the
    horizon: a wall's floor boundary is in view from ``h / tan(20 deg)`` away (3.96 m at ZInD's
    1.44 m camera height), half as far at half the height; a ring cut to its outer part sees no
    floor at all."""
    from hal.calibration import MirrorRing, save_calibration
    from pipeline.eval.real_data import mei_calibration

    calib = mei_calibration(shared_data)
    path = tmp_path / "mei.toml"
    save_calibration(calib, path, "toml")

    def floor_m(height: float) -> tuple[float, float]:
        status, out, _ = run(capsys, "show", str(path), "--camera-height", str(height))
        assert status == 0
        fov = next(x for x in out.splitlines() if "field of view" in x)
        lo = float(fov.split()[3].split("..")[0])
        floor = next(x for x in out.splitlines() if x.strip().startswith("floor"))
        return lo, float(floor.split("from ")[1].split(" m")[0])

    lo, d = floor_m(1.44)
    assert lo == pytest.approx(-20.0, abs=0.3)
    assert d == pytest.approx(1.44 / np.tan(np.radians(-lo)), abs=0.01)
    assert floor_m(0.72)[1] == pytest.approx(d / 2, abs=0.01)

    (cx, cy), (_, r_max) = calib.mirror.center, calib.mirror.radius
    outer = calib.with_mirror(MirrorRing((cx, cy), (0.9 * r_max, r_max)))
    save_calibration(outer, path, "toml")
    status, out, _ = run(capsys, "show", str(path))
    assert status == 0 and "floor               not in view" in out

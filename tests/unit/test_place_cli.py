"""``omnihelm lines / describe / train / classify`` on the real outdoor catadioptric image."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

from device.cli import main
from hal.calibration import MirrorRing, load_calibration, save_calibration

#: the outdoor image's mirror ring as `omnihelm calib ring` estimates it (full 1920x1080 image)
RING = MirrorRing((919.6, 590.8), (219.9, 477.4))


@pytest.fixture(scope="module")
def outdoor(shared_data, tmp_path_factory):
    """(image path, calibration TOML path) of the full image, and of a half-size copy."""
    d = shared_data / "catadioptric"
    tmp = tmp_path_factory.mktemp("outdoor")
    # outdoor_mei.yaml is for the crop img[80:, 310:1540]: un-crop it to the full image
    full = (
        load_calibration(d / "outdoor_mei.yaml", size=(1230, 1000))
        .cropped(-310, -80, 1920, 1080)
        .with_mirror(RING)
    )
    save_calibration(full, tmp / "full.toml")
    save_calibration(full.scaled(0.5), tmp / "half.toml")
    img = cv2.imread(str(d / "outdoor_catadioptric_1920x1080.jpg"), cv2.IMREAD_GRAYSCALE)
    half = cv2.resize(img, (960, 540), interpolation=cv2.INTER_AREA)
    cv2.imwrite(str(tmp / "half.png"), half)
    cv2.imwrite(str(tmp / "half_flipped.png"), cv2.flip(half, 1))  # another "place"
    return {
        "image": str(d / "outdoor_catadioptric_1920x1080.jpg"),
        "calib": str(tmp / "full.toml"),
        "half": str(tmp / "half.png"),
        "flipped": str(tmp / "half_flipped.png"),
        "half_calib": str(tmp / "half.toml"),
        "dir": tmp,
    }


def run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_lines_on_the_real_image(outdoor, capsys, tmp_path):
    overlay = tmp_path / "overlay.png"
    code, out, err = run(
        capsys,
        "lines",
        outdoor["image"],
        "--calib",
        outdoor["calib"],
        "--json",
        "--overlay",
        str(overlay),
    )
    assert code == 0, err
    doc = json.loads(out)
    lines = doc["lines"]
    assert len(lines) > 100
    assert {ln["class"] for ln in lines} == {"vertical", "horizontal", "none"}
    assert all(ln["pixels"] >= 20 and abs(np.linalg.norm(ln["normal"]) - 1) < 1e-9 for ln in lines)
    v = np.array(doc["vanishing_points"]["vertical"])
    # the camera stood upright: the vertical VP is close to the optical axis (measured 6 deg)
    assert math.degrees(math.acos(abs(v[2]))) < 10.0
    assert sum(ln["class"] == "vertical" for ln in lines) >= 10
    assert len(doc["vanishing_points"]["horizontal"]) == 2
    img = cv2.imread(str(overlay))
    assert img.shape == (1080, 1920, 3) and (img[..., 2] > img[..., 1] + 100).any()


def test_describe_sizes(outdoor, capsys):
    for n in (2, 4):
        code, out, err = run(
            capsys,
            "describe",
            outdoor["half"],
            "--calib",
            outdoor["half_calib"],
            "--n",
            str(n),
            "--json",
        )
        assert code == 0, err
        doc = json.loads(out)
        assert doc["n"] == n and len(doc["descriptor"]) == 3 * 4 * n * n
        assert 99.0 < sum(doc["descriptor"]) <= 100.0 + 1e-9
        assert 0 <= doc["orientation_deg"] < 360


def test_train_and_classify(outdoor, capsys, tmp_path):
    csv = tmp_path / "labels.csv"
    csv.write_text(f"image,label\n{outdoor['half']},street\n{outdoor['flipped']},mirrored\n")
    model = tmp_path / "m.npz"
    code, out, err = run(
        capsys,
        "train",
        "--calib",
        outdoor["half_calib"],
        "--labels",
        str(csv),
        "--out",
        str(model),
        "--n",
        "4",
        "--json",
    )
    assert code == 0, err
    assert json.loads(out)["classes"] == {"mirrored": 1, "street": 1}
    code, out, err = run(
        capsys, "classify", "--model", str(model), outdoor["flipped"], outdoor["half"], "--json"
    )
    assert code == 0, err
    rows = [json.loads(x) for x in out.splitlines()]
    assert [r["label"] for r in rows] == ["mirrored", "street"]
    assert all(r["distance"] == 0.0 for r in rows)
    # the model's calibration given explicitly is accepted, and so is another one that sees its
    # band of elevations (the same mirror at full size; a too-narrow one: test_place.py)
    code, out, err = run(
        capsys,
        "classify",
        "--model",
        str(model),
        "--calib",
        outdoor["half_calib"],
        outdoor["half"],
        "--json",
        "--temporal",
    )
    assert code == 0 and json.loads(out)["changed"] is True
    # a sequence (10 frames/s): one odd image is smoothed away, a lasting change is followed;
    # every image gets a line, in order, each with its own smoothed label
    seq = [outdoor["half"]] * 6 + [outdoor["flipped"]] + [outdoor["half"]] * 4
    seq += [outdoor["flipped"]] * 8
    code, out, err = run(capsys, "classify", "--model", str(model), *seq, "--json", "--temporal")
    assert code == 0, err
    rows = [json.loads(x) for x in out.splitlines()]
    assert [r["image"] for r in rows] == seq
    assert [r["label"] for r in rows][6] == "mirrored"
    filtered = [r["filtered_label"] for r in rows]
    assert filtered[:11] == ["street"] * 11 and filtered[-6:] == ["mirrored"] * 6
    assert sum(r["changed"] for r in rows) == 2 and rows[0]["changed"]
    code, out, err = run(
        capsys,
        "classify",
        "--model",
        str(model),
        "--calib",
        outdoor["calib"],
        outdoor["image"],
        "--json",
    )
    assert code == 0, err
    assert json.loads(out)["label"] == "street"


def test_clear_errors(outdoor, capsys, tmp_path):
    # an image of the wrong size for the calibration
    code, _, err = run(capsys, "lines", outdoor["half"], "--calib", outdoor["calib"])
    assert code == 2 and "image is 960x540, the calibration is for 1920x1080" in err
    # a model file that is not one
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"garbage")
    code, _, err = run(capsys, "classify", "--model", str(bad), outdoor["half"])
    assert code == 2 and "bad.npz" in err and len(err.strip().splitlines()) == 1
    # a catadioptric calibration without its mirror ring
    ringless = tmp_path / "ringless.toml"
    save_calibration(load_calibration(outdoor["half_calib"]).with_mirror(None), ringless)
    code, _, err = run(capsys, "describe", outdoor["half"], "--calib", str(ringless))
    assert code == 2 and "[mirror]" in err
    # a labels CSV without the columns
    csv = tmp_path / "l.csv"
    csv.write_text("path,place\nx.png,room\n")
    code, _, err = run(
        capsys,
        "train",
        "--calib",
        outdoor["half_calib"],
        "--labels",
        str(csv),
        "--out",
        str(tmp_path / "m.npz"),
    )
    assert code == 2 and "image,label" in err
    assert not (tmp_path / "m.npz").exists()


@pytest.mark.parametrize("kind", ["folder", "mcap"])
def test_train_from_a_simulated_session(kind, capsys, tmp_path):
    ds = tmp_path / "ds"
    code, _, err = run(
        capsys,
        "sim",
        "--building",
        "1",
        "--walk",
        "route",
        "--frames",
        "4",
        "--size",
        "160x120",
        "--out",
        str(ds),
    )
    assert code == 0, err
    truth = [json.loads(x) for x in (ds / "truth.jsonl").read_text().splitlines()]
    source = ds
    if kind == "mcap":
        source = tmp_path / "s.mcap"
        code, _, err = run(
            capsys,
            "sim",
            "--building",
            "1",
            "--walk",
            "route",
            "--frames",
            "4",
            "--size",
            "160x120",
            "--out",
            str(source),
        )
        assert code == 0, err
    model = tmp_path / "m.npz"
    code, out, err = run(
        capsys,
        "train",
        "--session",
        str(source),
        "--every",
        "2",
        "--out",
        str(model),
        "--n",
        "2",
        "--json",
    )
    assert code == 0, err
    summary = json.loads(out)
    assert summary["images"] == 2 and summary["size"] == 48
    frames = [str(ds / "frames" / f"{k:06d}.png") for k in (0, 2)]
    code, out, err = run(capsys, "classify", "--model", str(model), *frames, "--json")
    assert code == 0, err
    got = [json.loads(x) for x in out.splitlines()]
    assert [g["label"] for g in got] == [truth[0]["place"], truth[2]["place"]]
    assert all(g["distance"] == 0.0 for g in got)  # the same frames, bit for bit


@pytest.mark.parametrize(
    ("name", "size", "metric"), [("gist", 512, "l2"), ("omnigist", 2048, "sector-l2")]
)
def test_baseline_descriptors_describe_train_classify(
    outdoor, capsys, tmp_path, name, size, metric
):
    code, out, err = run(
        capsys,
        "describe",
        outdoor["half"],
        "--calib",
        outdoor["half_calib"],
        "--descriptor",
        name,
        "--json",
    )
    assert code == 0, err
    doc = json.loads(out)
    assert len(doc["descriptor"]) == size and doc["orientation_deg"] is None
    assert np.isfinite(doc["descriptor"]).all() and np.ptp(doc["descriptor"]) > 0
    csv = tmp_path / "labels.csv"
    csv.write_text(f"image,label\n{outdoor['half']},street\n{outdoor['flipped']},mirrored\n")
    model = tmp_path / f"{name}.npz"
    code, out, err = run(
        capsys,
        "train",
        "--calib",
        outdoor["half_calib"],
        "--labels",
        str(csv),
        "--out",
        str(model),
        "--descriptor",
        name,
        "--json",
    )
    assert code == 0, err
    from pipeline.place import PlaceModel

    m = PlaceModel.load(model)
    assert (m.descriptor, m.metric, m.size) == (name, metric, size)
    # the image rotated by 180 degrees about the mirror's centre: OmniGist's sector shift undoes
    # it (it stays "street"), the plain Gist sees another picture
    half = cv2.imread(outdoor["half"], cv2.IMREAD_GRAYSCALE)
    rot = cv2.warpAffine(
        half, cv2.getRotationMatrix2D(tuple(c / 2 for c in RING.center), 180, 1.0), half.shape[::-1]
    )
    cv2.imwrite(str(tmp_path / "rot.png"), rot)
    code, out, err = run(
        capsys,
        "classify",
        "--model",
        str(model),
        outdoor["flipped"],
        outdoor["half"],
        str(tmp_path / "rot.png"),
        "--json",
    )
    assert code == 0, err
    rows = [json.loads(x) for x in out.splitlines()]
    assert [r["label"] for r in rows[:2]] == ["mirrored", "street"]
    assert rows[0]["distance"] == 0.0 and rows[1]["distance"] == 0.0
    if name == "omnigist":
        assert rows[2]["label"] == "street"

"""The simulated helmet's default place model: looked up, never trained, on the daemon's start
path; made by ``omnihelm train --sim`` under a key of what it is made from."""

from __future__ import annotations

import numpy as np
import pytest

from device.place_model import (
    TRAIN_COMMAND,
    default_model,
    default_model_path,
    make_default_model,
    model_key,
)
from pipeline.lines import LineConfig
from pipeline.place import PlaceConfig
from sim.session import default_calibration

P = PlaceConfig()


def test_the_key_follows_the_calibration_and_is_stable():
    omni = default_calibration("omni", (160, 120))
    assert model_key(omni, P) == model_key(default_calibration("omni", (160, 120)), P)
    assert model_key(omni, P) != model_key(default_calibration("omni", (320, 240)), P)
    assert model_key(omni, P) != model_key(default_calibration("pinhole", (160, 120)), P)
    assert len(model_key(omni, P)) == 16
    # and the place settings it is made with
    assert model_key(omni, P) != model_key(omni, PlaceConfig(lines=LineConfig(canny_low=20.0)))


def test_a_missing_model_is_not_trained_and_the_reason_names_the_command(tmp_path):
    calib = default_calibration("omni", (160, 120))
    path, reason = default_model(calib, P, tmp_path)
    assert path is None and str(default_model_path(calib, P, tmp_path)) in reason
    assert f"'{TRAIN_COMMAND} --size 160x120'" in reason
    assert list(tmp_path.iterdir()) == []
    # the helmet's own (made at set-up) and another camera
    assert f"'{TRAIN_COMMAND}'" in default_model(default_calibration("omni"), P, tmp_path)[1]
    pinhole = default_calibration("pinhole", (320, 240))
    assert "--sim --camera pinhole --size 320x240'" in default_model(pinhole, P, tmp_path)[1]


def test_a_made_model_is_found_and_not_made_again(tmp_path):
    calib = default_calibration("omni", (160, 120))
    made = default_model_path(calib, P, tmp_path)
    made.write_bytes(b"a model")  # the lookup does not read it (the place stage loads it)
    assert default_model(calib, P, tmp_path) == (made, "")
    assert make_default_model(calib, P, tmp_path) == (made, False)
    assert made.read_bytes() == b"a model"


def test_a_calibration_not_of_the_simulator_has_no_default(tmp_path):
    calib = default_calibration("omni", (160, 120))
    other = type(calib)(**{**calib.__dict__, "size": (161, 120)})
    path, reason = default_model(other, P, tmp_path)
    assert path is None and "set [pipeline] place_model" in reason
    with pytest.raises(ValueError, match="not the simulator's"):
        make_default_model(other, P, tmp_path)


def test_train_sim_makes_the_model_the_daemon_finds_once(tmp_path, monkeypatch, capsys):
    from device.cli import main

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.delenv("CACHE_DIRECTORY", raising=False)
    # 96x72: the smallest of these sizes whose mirror sees the default band (64x48's ring pixels
    # see -13.3..14.1 deg, and training through it is refused)
    calib = default_calibration("omni", (96, 72))
    assert default_model(calib, P)[0] is None
    assert main(["train", "--sim", "--size", "96x72", "--json"]) == 0
    path = default_model_path(calib, P)
    assert capsys.readouterr().out.strip() == f'{{"model": "{path}", "trained": true}}'
    assert default_model(calib, P) == (path, "") and path.parent == tmp_path / "omnihelm"
    made = path.stat().st_mtime_ns
    assert main(["train", "--sim", "--size", "96x72"]) == 0
    assert "already made" in capsys.readouterr().out and path.stat().st_mtime_ns == made


# ------------------------------------------------------------------ the default band
def test_the_default_model_serves_the_mei_mirror_and_refuses_the_downward_lab_ocam(
    tmp_path, shared_data, capsys
):
    """The simulated helmet's default model bins the horizon band, which the real Mei mirror
    sees (its frames are classified) and the lab's OCam crop, looking down, does not (refused in
    one line giving both bands); the daemon's and ``classify``'s check alike."""
    import cv2

    from device.cli import main
    from device.place_model import train_sim_model
    from hal.calibration import load_calibration
    from hal.calibration.types import MirrorRing
    from pipeline.eval.real_data import mei_calibration
    from pipeline.lines import BearingTable
    from pipeline.lis import HORIZON_BAND_DEG, field_of_view
    from pipeline.place import ModelError, PlaceRecognizer

    helmet = default_calibration("omni")
    model = train_sim_model(helmet, "omni", P, frames=3)  # the default model's recipe, 3 frames
    # 3 frames of each training building, none of them the built-in walk's (a held-out building)
    from device.config import SIM_DEFAULT
    from device.place_model import TRAIN_BUILDINGS
    from hal.uri import DeviceUri

    assert len(model) == 3 * len(TRAIN_BUILDINGS) and len(set(TRAIN_BUILDINGS)) > 1
    assert int(DeviceUri.parse(SIM_DEFAULT).options["building"]) not in TRAIN_BUILDINGS
    assert model.elevation_deg == HORIZON_BAND_DEG == P.lis.elevation_deg
    lo, hi = model.field_of_view
    assert lo < -40 and hi > 23  # the whole mirror is not what it bins

    mei = BearingTable.from_calibration(mei_calibration(shared_data))
    assert field_of_view(mei)[0] > lo + 15  # Mei's mirror sees far less below the horizon
    recognizer = PlaceRecognizer(model, mei, P)  # accepted
    image = np.zeros(mei.valid.shape, np.uint8)
    image[:, ::40] = 200  # bars: lines to classify
    assert recognizer.update(image).label in model.classes

    lab = load_calibration(shared_data / "catadioptric/indoor_lab_calib_results_ocamcalib.txt")
    lab = lab.cropped(300, 0, 1300, 1080).with_mirror(MirrorRing((681, 553), (239, 594)))
    f0, f1 = field_of_view(BearingTable.from_calibration(lab))
    assert f1 < HORIZON_BAND_DEG[0]  # it looks down: no horizon
    with pytest.raises(ModelError) as exc:
        PlaceRecognizer(model, BearingTable.from_calibration(lab), P)
    message = str(exc.value)
    assert "\n" not in message and "-20.0..20.0 deg" in message
    assert f"this camera sees {f0:.1f}..{f1:.1f} deg" in message and "none of the band" in message

    # classify says the same, exit 2; a model through the lab's camera needs a band it sees
    model.save(tmp_path / "m.npz")
    (tmp_path / "lab.toml").write_text(lab.dumps())
    frame = tmp_path / "f.png"
    cv2.imwrite(str(frame), np.zeros((1080, 1300), np.uint8))
    args = ["classify", "--model", str(tmp_path / "m.npz"), "--calib", str(tmp_path / "lab.toml")]
    assert main([*args, str(frame)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "none of the band" in err
    # describing through it needs a band it sees: its own field of view ("")
    describe = ["describe", str(frame), "--calib", str(tmp_path / "lab.toml")]
    assert main(describe) == 2
    assert "set it to a band this camera sees" in capsys.readouterr().err
    (tmp_path / "own.toml").write_text('[place.lis]\nelevation_deg = ""\n')
    assert main([*describe, "--config", str(tmp_path / "own.toml")]) == 0


def test_the_buildings_on_threads_make_the_same_model():
    from device.place_model import train_sim_model

    calib = default_calibration("omni", (96, 72))
    one = train_sim_model(calib, "omni", P, frames=3, buildings=(2, 4, 5), workers=1)
    two = train_sim_model(calib, "omni", P, frames=3, buildings=(2, 4, 5), workers=2)
    assert one.descriptors.shape == (9, one.descriptors.shape[1])
    assert np.array_equal(one.descriptors, two.descriptors)
    assert np.array_equal(one.labels, two.labels) and one.classes == two.classes

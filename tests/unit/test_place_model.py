"""The simulated helmet's default place model: looked up, never trained, on the daemon's start
path; made by ``omnihelm train --sim`` under a key of what it is made from."""

from __future__ import annotations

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
    calib = default_calibration("omni", (64, 48))
    assert default_model(calib, P)[0] is None
    assert main(["train", "--sim", "--size", "64x48", "--json"]) == 0
    path = default_model_path(calib, P)
    assert capsys.readouterr().out.strip() == f'{{"model": "{path}", "trained": true}}'
    assert default_model(calib, P) == (path, "") and path.parent == tmp_path / "omnihelm"
    made = path.stat().st_mtime_ns
    assert main(["train", "--sim", "--size", "64x48"]) == 0
    assert "already made" in capsys.readouterr().out and path.stat().st_mtime_ns == made

"""omnihelm doctor: each check made to fail by a fake at its lowest boundary (a missing device
node in a tmp dir, a node this user may not open, a player that exits 1, an empty numba cache
dir via NUMBA_CACHE_DIR, a calibration file that does not read, a mirror ring the frames do not
show, a model of another calibration or other settings), and the exit status."""

from __future__ import annotations

import grp
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from device.config import load_config
from device.doctor import (
    FAIL,
    OK,
    WARN,
    Host,
    Report,
    check_audio,
    check_calibration,
    check_config,
    check_devices,
    check_groups,
    check_place_model,
    format_text,
    run_checks,
    target_of,
)
from tests.fakes.fake_audio import make_fake_audio

ROOT = Path(__file__).resolve().parents[2]
NOENV = {"OMNIHELM_CONFIG": "/nonexistent/omnihelm.toml", "HOME": "/nonexistent"}


def _config(tmp_path: Path, text: str):
    path = tmp_path / "omnihelm.toml"
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return load_config(config_file=path, env=NOENV)


def test_a_bad_value_fails_the_config_check_and_stops_there(tmp_path):
    path = tmp_path / "omnihelm.toml"
    path.write_text("[record]\nmax_gb = -2\n", encoding="utf-8")
    check, config = check_config({}, path, NOENV)
    assert config is None and check.status == FAIL
    assert "[record] max_gb = -2: expected" in check.summary and str(path) in check.summary
    report = run_checks({}, config_file=path, host=Host(env=NOENV), sound=False)
    assert [c.name for c in report.checks] == ["config", "environment"]
    assert report.exit_status == 1
    out = format_text(report)
    assert out.splitlines()[0].startswith("FAIL  config") and "FAILED" in out


def test_the_config_check_lists_each_value_with_its_source(tmp_path):
    path = tmp_path / "omnihelm.toml"
    path.write_text('[speech]\nvoice = "fr"\n', encoding="utf-8")
    env = {**NOENV, "OMNIHELM_GPS": ""}
    check, config = check_config({("devices", "imu"): ""}, path, env)
    assert check.status == OK and config.speech.voice == "fr"
    values = {(v["section"], v["key"]): v["source"] for v in check.details["values"]}
    assert values["speech", "voice"] == f"file {path}"
    assert values["devices", "gps"] == "environment OMNIHELM_GPS"
    assert values["devices", "imu"] == "command line --imu"
    assert values["devices", "camera"] == "default"
    text = format_text(Report([check]))
    assert f'[speech] voice = "fr"    (file {path})' in text
    assert "[devices] camera" not in text  # a default: only with --all
    assert "[devices] camera" in format_text(Report([check]), every_key=True)


def test_a_missing_camera_node_fails_and_a_missing_gps_warns(tmp_path):
    config = _config(
        tmp_path,
        f"""
        [devices]
        camera = "v4l2://{tmp_path}/video0"
        imu = "i2c://{tmp_path}/i2c-1?address=0x68"
        gps = "{tmp_path}/dev/ttyUSB0"
        [input]
        device = "{tmp_path}/omnihelm-button"
        """,
    )
    (tmp_path / "i2c-1").touch()
    check, denied = check_devices(config, Host(env=NOENV))
    assert check.status == FAIL and denied == []
    assert check.details["camera"]["status"] == FAIL
    assert f"{tmp_path}/video0: no such device node" in check.summary
    assert check.details["imu"]["status"] == OK
    assert check.details["gps"]["status"] == WARN  # a bare path: a file for the GPS
    assert check.details["button"]["status"] == WARN
    assert "99-omnihelm.rules" in check.fix  # /dev/omnihelm-* names come from the udev rule
    assert "omnihelm probe" in check.fix


def test_a_node_this_user_may_not_open_names_its_group(tmp_path):
    node = tmp_path / "video0"
    node.touch()
    try:
        video = grp.getgrnam("video").gr_gid
    except KeyError:
        pytest.skip("no video group here")
    os.chown(node, -1, video)
    # os.access is the boundary: root opens everything, so the test says "denied" through it
    host = Host(env=NOENV, access=lambda path, mode: path != str(node), groups=lambda: [0])
    config = _config(tmp_path, f'[devices]\ncamera = "v4l2://{node}"\nimu = ""\ngps = ""\n')
    check, denied = check_devices(config, host)
    assert check.status == FAIL
    assert "permission denied" in check.summary and "group video" in check.summary
    assert "usermod -aG video" in check.fix
    assert denied == [video]
    groups = check_groups(config, host, denied)
    assert groups.status == WARN and groups.details["missing"] == ["video"]
    assert "usermod -aG video" in groups.fix
    # a node left to root (no udev rule): the fix is the rule, not a group
    os.chown(node, -1, 0)
    check, _ = check_devices(config, host)
    assert "belongs to root, not video" in check.fix and "99-omnihelm.rules" in check.fix


def test_uris_map_to_their_nodes():
    assert target_of("camera", "v4l2:///dev/video2?fps=30").path == "/dev/video2"
    assert target_of("imu", "i2c://1?address=0x68").path == "/dev/i2c-1"
    assert target_of("gps", "/dev/ttyACM0").kind == "serial"
    assert target_of("gps", "socket://localhost:2947").kind == "network"
    assert target_of("camera", "depthai://14442C10").board == "14442C10"
    assert target_of("button", "/dev/omnihelm-button").kind == "evdev"
    assert target_of("camera", "sim:?building=2").kind == "sim"
    with pytest.raises(ValueError, match="expected a URI of"):
        target_of("camera", "i2c://1")


def _sound_card(tmp_path: Path) -> Host:
    asound = tmp_path / "asound"
    asound.mkdir()
    (asound / "cards").write_text(" 0 [Headset        ]: USB-Audio - USB Headset\n")
    dev = tmp_path / "dev"
    (dev / "snd").mkdir(parents=True)
    (dev / "snd" / "pcmC0D0p").touch()
    return Host(env=NOENV, dev_root=str(dev), asound_root=str(asound))


def test_a_player_that_exits_1_warns_with_its_error(tmp_path, monkeypatch):
    fake = make_fake_audio(tmp_path / "audio")
    monkeypatch.setenv("PATH", f"{fake.dir}:{os.environ['PATH']}")
    host = _sound_card(tmp_path)
    config = load_config(env=NOENV)
    check = check_audio(config, host)
    assert check.status == OK, check.summary
    assert "test utterance played" in check.summary and fake.played == 1
    fake.set("busy")  # another program holds the device: aplay exits 1
    check = check_audio(config, host)
    assert check.status == WARN
    assert "aplay: main:850: audio open error: Device or resource busy" in check.summary
    assert "omnihelm say" in check.fix
    assert check.details["utterance"]["outcome"] == "failed"
    # --no-sound: only the nodes; none here is a warning (a sandbox has no /dev/snd)
    check = check_audio(
        config, Host(env=NOENV, dev_root=str(tmp_path), asound_root=str(tmp_path)), sound=False
    )
    assert check.status == WARN and "no ALSA playback device" in check.summary
    assert "skipped" in check.summary and fake.played == 1


def _doctor_numba(env: dict, code: str) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", code],
        env={**os.environ, **env},
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout.splitlines()[-1])


NUMBA_CHECK = """
import json, os
from dataclasses import asdict
from device.doctor import Host, check_numba_cache
print(json.dumps(asdict(check_numba_cache(Host(env=dict(os.environ))))))
"""


def test_an_empty_numba_cache_dir_warns(tmp_path):
    env = {"NUMBA_CACHE_DIR": str(tmp_path / "numba"), "CACHE_DIRECTORY": str(tmp_path / "cache")}
    (tmp_path / "numba").mkdir()
    check = _doctor_numba(env, NUMBA_CHECK)
    assert check["status"] == WARN and "no warm-up recorded" in check["summary"]
    assert check["fix"].startswith(f"NUMBA_CACHE_DIR={tmp_path / 'numba'} omnihelm warm-up")
    # a warm-up recorded for that folder, then the folder emptied: every kernel is cold
    record = _doctor_numba(
        env,
        "import json; from device.kernel_cache import record_path; import os;"
        "print(json.dumps(str(record_path(os.environ))))",
    )
    Path(record).parent.mkdir(parents=True, exist_ok=True)
    kernels = ["pipeline.kernels.lines._fit_segments", "hal.camera_kernels._omni_lift"]
    Path(record).write_text(json.dumps({"kernels": kernels}))
    check = _doctor_numba(env, NUMBA_CHECK)
    assert check["status"] == WARN, check
    assert "not cached for this source" in check["summary"]
    assert set(check["details"]["cold"]) <= set(kernels) and check["details"]["cold"]


def test_cached_entries_reads_the_index_as_numba_does(tmp_path):
    """A kernel compiled once has an entry; its source edited (another stamp): none."""
    (tmp_path / "kern.py").write_text(
        "from numba import njit\n\n@njit(cache=True)\ndef twice(x):\n    return 2 * x\n"
    )
    env = {"NUMBA_CACHE_DIR": str(tmp_path / "numba"), "PYTHONPATH": f"{tmp_path}:{ROOT}"}
    code = (
        "import json, sys, kern; from device.kernel_cache import cached_entries;"
        "before = cached_entries(kern.twice);"
        "sys.argv[-1] == 'compile' and kern.twice(3);"
        "print(json.dumps([before, cached_entries(kern.twice)]))"
    )
    run = lambda *a: json.loads(  # noqa: E731
        subprocess.run(
            [sys.executable, "-c", code, *a],
            env={**os.environ, **env},
            capture_output=True,
            text=True,
            check=True,
        ).stdout
    )
    assert run("look") == [0, 0]
    assert run("compile") == [0, 1]
    assert run("look") == [1, 1]
    with open(tmp_path / "kern.py", "a") as fh:  # the kernel's bytecode unchanged, its file not
        fh.write("# edited\n")
    assert run("look") == [0, 0]  # the source's stamp changed: numba would compile again


def test_an_unreadable_calibration_fails(tmp_path):
    bad = ROOT / "tests" / "fixtures" / "calib" / "bad_truncated.toml"
    config = _config(tmp_path, f'[pipeline]\ncalibration = "{bad}"\n')
    check, calibration = check_calibration(config, Host(env=NOENV))
    assert calibration is None and check.status == FAIL
    assert str(bad) in check.summary and "calib convert" in check.fix


def _sim_calibration(tmp_path: Path, shift: float):
    from hal.calibration import MirrorRing
    from sim.session import default_calibration

    calib = default_calibration("omni", (320, 240))
    (cx, cy), radius = calib.mirror.center, calib.mirror.radius
    calib = calib.with_mirror(MirrorRing((cx + shift, cy), radius))
    path = tmp_path / f"calib-{shift:g}.toml"
    path.write_text(calib.dumps(), encoding="utf-8")
    return path, calib


def test_a_mirror_ring_the_live_frame_does_not_show_warns(tmp_path):
    camera = "sim:?building=1&walk=route&fps=10&rate=0&size=320x240"
    for shift, status in ((0.0, OK), (12.0, WARN)):
        path, _ = _sim_calibration(tmp_path, shift)
        config = _config(
            tmp_path, f'[devices]\ncamera = "{camera}"\n[pipeline]\ncalibration = "{path}"\n'
        )
        check, calibration = check_calibration(config, Host(env=NOENV))
        assert check.status == status, check.summary
        assert calibration is not None and "ring" in check.details
    assert "px off" in check.summary and "calib ring" in check.fix


def _model(path: Path, calibration, place) -> Path:
    """A model made with ``place`` through ``calibration``, without its band of elevations (the
    fields allow it): the fingerprint decides, it serves only this calibration."""
    import dataclasses

    from pipeline.lines import BearingTable
    from pipeline.lis import descriptor_size
    from pipeline.place import PlaceModel

    describer = place.describer(BearingTable.from_calibration(calibration))
    values = np.zeros((2, descriptor_size(place.lis.n)), np.float32)
    model = PlaceModel.from_describer(describer, values, ["corridor", "room"], calibration)
    dataclasses.replace(model, elevation_deg=None, field_of_view=None).save(path)
    return path


def test_a_model_of_another_calibration_or_settings_fails(tmp_path):
    from sim.session import default_calibration

    ours = default_calibration("omni", (320, 240))
    other = default_calibration("omni", (640, 480))
    config = load_config(env=NOENV)
    model = _model(tmp_path / "m.npz", ours, config.stage_settings().place)
    config = _config(tmp_path, f'[pipeline]\nplace_model = "{model}"\n')
    check = check_place_model(config, ours)
    assert check.status == OK, check.summary
    check = check_place_model(config, other)
    assert check.status == FAIL and "made for another calibration" in check.summary
    assert "omnihelm train" in check.fix
    config = _config(tmp_path, f'[pipeline]\nplace_model = "{model}"\n[place.lis]\nn = 16\n')
    check = check_place_model(config, ours)
    assert check.status == FAIL and "[place.lis] n" in check.summary
    config = _config(tmp_path, '[pipeline]\nstages = ["odometry"]\n')
    assert check_place_model(config, other).status == OK  # left out: nothing to check


def test_a_depthai_board_that_is_not_plugged_in_fails_the_camera(tmp_path):
    from tests.fakes import fake_depthai

    config = _config(
        tmp_path,
        '[devices]\ncamera = "depthai://14442C10D13EABCE00"\nimu = "depthai-imu:"\ngps = ""\n',
    )
    plugged = Host(
        env=NOENV, dai_module=fake_depthai.make([fake_depthai.Board("14442C10D13EABCE00")])
    )
    check, _ = check_devices(config, plugged)
    assert check.status == OK, check.summary
    other = Host(env=NOENV, dai_module=fake_depthai.make([fake_depthai.Board("AAAA")]))
    check, _ = check_devices(config, other)
    assert check.status == FAIL and "board 14442C10D13EABCE00 not available" in check.summary
    assert check.details["imu"]["status"] == OK  # depthai-imu: with no id, any board
    check, _ = check_devices(config, Host(env=NOENV, dai_module=fake_depthai.make([])))
    assert check.details["imu"]["status"] == WARN and "DepthAI no board available" in check.summary
    assert "99-omnihelm.rules" in check.fix


def test_the_command_exits_1_on_a_failed_check_and_2_on_a_missing_config(tmp_path, capsys):
    from device.cli import main

    assert main(["doctor", "--config", str(tmp_path / "none.toml")]) == 2
    assert "no such file" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text("[daemon]\nqueue_size = 0\n")
    assert main(["doctor", "--config", str(bad), "--no-sound", "--json"]) == 1
    doc = json.loads(capsys.readouterr().out)
    assert doc["status"] == FAIL and doc["checks"][0]["name"] == "config"

"""Camera-IMU calibration from a head turn (``pipeline.calibration.imu``, ``omnihelm calib imu``
and ``calib check``), against the simulator's truth."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from device.cli import main
from hal.calibration import ImuExtrinsics, MirrorRing, load_calibration, save_calibration
from pipeline.calibration.imu import (
    CameraRates,
    GyroIntegral,
    NotExcitedError,
    calibrate_imu,
    camera_rates,
    rate_agreement,
)
from pipeline.geometry import exp_so3, log_so3
from sim.session import R_BC, SimOptions, SimSession
from sim.walk import WalkConfig

_DEG = math.pi / 180.0


def angle_deg(A: np.ndarray, B: np.ndarray) -> float:
    return math.degrees(float(np.linalg.norm(log_so3(A.T @ B))))


def vision_like(session: SimSession, sigma_deg: float, seed: int = 0):
    """The true camera orientations of the frames, each with a white rotation error of
    ``sigma_deg`` per axis (what vision's odometry gives, without rendering)."""
    R_wc, _ = session.walk.camera_pose(session.walk.frame_t, R_BC["omni"])
    rng = np.random.default_rng(seed)
    noisy = np.array([R @ exp_so3(rng.normal(0.0, sigma_deg * _DEG, 3)) for R in R_wc])
    return session.walk.frame_t_ns, noisy


@pytest.mark.parametrize(
    ("mount", "offset"), [((10.0, -5.0, 30.0), 0.015), ((80.0, 20.0, -60.0), 0.005)]
)
def test_rotation_and_offset_of_a_30_s_head_turn_with_the_mpu6050(mount, offset):
    s = SimSession(SimOptions(walk="head-turn", imu_rotation=mount, imu_time_offset=offset))
    t, R = vision_like(s, 0.1)
    c = calibrate_imu(camera_rates(t, R), s.imu.t_ns, s.imu.gyro)
    truth = s.imu_truth()
    assert angle_deg(truth.rotation, c.rotation) < 0.5
    assert abs(c.time_offset_s - offset) < 0.002
    # the nominal extrinsics are far off: the answer is not the starting point
    assert angle_deg(s.view().calibration.imu.rotation, truth.rotation) > 20
    # the turn-on bias (1 deg/s sigma) is found too, and the uncertainty is a real number
    assert np.allclose(c.gyro_bias, s.imu.gyro_bias.mean(axis=0), atol=0.1 * _DEG)
    assert 0 < c.rotation_std_deg < 0.5 and 0 < c.offset_std_ms < 2
    assert c.excitation_deg_s[0] > 15


def test_a_turn_about_one_axis_is_refused_with_the_spread_in_deg_s():
    cfg = WalkConfig(head_turn_pitch=(0.0, 0.0), head_turn_roll=(0.0, 0.0))
    s = SimSession(SimOptions(walk="head-turn", imu_time_offset=0.01), walk_config=cfg)
    t, R = vision_like(s, 0.1)
    with pytest.raises(NotExcitedError, match=r"all three axes: .* deg/s") as info:
        calibrate_imu(camera_rates(t, R), s.imu.t_ns, s.imu.gyro)
    assert info.value.excitation_deg_s < 5.0  # vision's noise alone: 0.1 degree per frame


def test_too_few_intervals_and_a_gyro_off_the_frames_clock_are_refused():
    s = SimSession(SimOptions(walk="head-turn", frames=200))
    t, R = vision_like(s, 0.1)
    rates = camera_rates(t, R)
    with pytest.raises(ValueError, match="too few frame intervals"):
        calibrate_imu(
            CameraRates(rates.t0_ns[:50], rates.t1_ns[:50], rates.omega[:50]),
            s.imu.t_ns,
            s.imu.gyro,
        )
    with pytest.raises(ValueError, match="not on the frames' clock"):
        calibrate_imu(rates, s.imu.t_ns + 10**12, s.imu.gyro)


def test_camera_rates_of_a_constant_turn_and_its_unmeasured_frames():
    w = np.array([0.3, -0.2, 0.5])
    t = np.arange(6, dtype=np.int64) * 50_000_000
    R = np.array([exp_so3(w * k * 0.05) for k in range(6)])
    ok = np.array([False, True, True, False, True, True])  # the first frame counts as measured
    r = camera_rates(t, R, ok)
    assert list(r.t0_ns) == [0, t[1], t[4]]
    assert np.allclose(r.omega, w, atol=1e-12)
    r2 = camera_rates(t, R, None, step=2)
    assert list(r2.t1_ns - r2.t0_ns) == [100_000_000] * 4 and np.allclose(r2.omega, w)
    with pytest.raises(ValueError, match="increase"):
        camera_rates(t[::-1], R)


def test_gyro_means_and_rotations_are_exact_for_a_linear_rate():
    t = np.arange(0, 1_000_000_001, 5_000_000, dtype=np.int64)
    s = t * 1e-9
    g = np.stack([0.1 + 0.4 * s, -0.3 * s, np.full_like(s, 0.2)], axis=1)
    gi = GyroIntegral(t, g)
    rates = CameraRates(np.array([101_000_000]), np.array([333_000_000]), np.zeros((1, 3)))
    for d in (0.0, 0.0123):
        a, b = 0.101 + d, 0.333 + d
        expect = [0.1 + 0.2 * (a + b), -0.15 * (a + b), 0.2]
        assert np.allclose(gi.means(rates, d)[0], expect, atol=1e-12)
    # about a fixed axis the integrated rotation is the exponential of the integral
    gz = np.zeros_like(g)
    gz[:, 2] = 0.5 + s
    R = GyroIntegral(t, gz).rotations(rates, 0.0, np.zeros(3))[0]
    angle = 0.5 * (0.333 - 0.101) + 0.5 * (0.333**2 - 0.101**2)
    assert np.allclose(R, exp_so3(np.array([0.0, 0.0, angle])), atol=1e-12)
    late = CameraRates(np.array([900_000_000]), np.array([1_100_000_000]), np.zeros((1, 3)))
    assert np.isnan(gi.means(late, 0.0)).all()


def test_the_simulated_imu_is_turned_and_late_by_the_options():
    plain = SimSession(SimOptions(walk="head-turn", frames=60, imu="perfect"))
    moved = SimSession(
        SimOptions(
            walk="head-turn",
            frames=60,
            imu="perfect",
            imu_rotation=(0, 0, 90),
            imu_time_offset=0.02,
        )
    )
    # the sample stamped t + 20 ms is the motion at t, in axes turned 90 degrees about z:
    # the IMU's x is the helmet's y (left), its y the helmet's -x
    k = 4  # 20 ms at 200 Hz
    a, b = plain.imu.gyro[100:200], moved.imu.gyro[100 + k : 200 + k]
    assert np.allclose(b[:, 0], a[:, 1]) and np.allclose(b[:, 1], -a[:, 0])
    assert np.allclose(b[:, 2], a[:, 2])
    truth = moved.imu_truth()
    assert truth.time_offset_s == 0.02
    # v_cam = R v_imu: the IMU's x (the helmet's left) is the camera's -x (right is +x)
    assert np.allclose(truth.rotation @ [1, 0, 0], [-1, 0, 0], atol=1e-12)
    assert moved.metadata()["imu_truth"]["time_offset_s"] == 0.02
    with pytest.raises(ValueError, match="imu time offset"):
        SimOptions(imu_time_offset=2.0)
    with pytest.raises(ValueError, match="imu rotation"):
        SimOptions(imu_rotation=(0, 200, 0))


def test_rate_agreement_fits_the_bias_and_grows_with_a_wrong_rotation():
    s = SimSession(SimOptions(walk="head-turn", frames=300, imu_time_offset=0.01))
    t, R = vision_like(s, 0.05)
    rates, truth = camera_rates(t, R), s.imu_truth()
    window = (t[::10], R[::10])
    right = rate_agreement(rates, s.imu.t_ns, s.imu.gyro, truth.rotation, 0.01, window)
    off = truth.rotation @ exp_so3(np.full(3, 3 * _DEG / math.sqrt(3)))
    wrong = rate_agreement(rates, s.imu.t_ns, s.imu.gyro, off, 0.01, window)
    assert right.rms_deg_s < 0.5 < 1.5 < wrong.rms_deg_s
    assert np.allclose(right.gyro_bias, s.imu.gyro_bias.mean(axis=0), atol=0.1 * _DEG)


# ------------------------------------------------------------------ the commands, rendered
@pytest.fixture(scope="module")
def head_turn(tmp_path_factory):
    """A rendered 6 s head turn (320x240, 20 fps) with the MPU-6050 mounted turned and late,
    and the camera's calibration (the nominal [imu])."""
    d = tmp_path_factory.mktemp("headturn")
    session = d / "turn.mcap"
    argv = ["sim", "--walk", "head-turn", "--frames", "120", "--size", "320x240"]
    argv += ["--imu-rotation", "10", "-5", "30", "--imu-time-offset", "0.015", "--no-range"]
    assert main([*argv, "--out", str(session)]) == 0
    opts = SimOptions(
        walk="head-turn",
        frames=120,
        size=(320, 240),
        imu_rotation=(10, -5, 30),
        imu_time_offset=0.015,
    )
    sim = SimSession(opts)
    calib = d / "camera.toml"
    save_calibration(sim.view().calibration, calib)
    return session, calib, sim.imu_truth(), d


def test_calib_imu_finds_the_truth_and_check_passes_it_and_fails_wrong_ones(head_turn, capsys):
    session, calib, truth, d = head_turn
    out = d / "found.toml"
    status = main(
        ["calib", "imu", str(session), "--calib", str(calib), "--out", str(out), "--json"]
    )
    doc = json.loads(capsys.readouterr().out)
    assert status == 0
    found = load_calibration(out)
    # 6 s at 320x240 (measured: 0.29 degree, 0.9 ms; the 30 s 640x480 turn: 0.15, 0.4)
    assert angle_deg(truth.rotation, found.imu.rotation) < 1.0
    assert abs(found.imu.time_offset_s - truth.time_offset_s) < 0.003
    assert doc["imu"]["time_offset_s"] == found.imu.time_offset_s
    assert doc["uncertainty"]["rotation_std_deg"] > 0 and doc["uncertainty"]["offset_std_ms"] > 0
    assert doc["rotation_change_deg"] > 20  # from the nominal [imu] of --calib
    # the camera part is kept
    assert found.with_imu(None) == load_calibration(calib).with_imu(None)

    def check(path) -> tuple[int, dict]:
        code = main(["calib", "check", str(session), "--calib", str(path), "--json"])
        return code, json.loads(capsys.readouterr().out)["checks"]

    code, checks = check(out)
    assert code == 0, checks
    assert all(c["passed"] for c in checks.values())
    # a rotation 3 degrees off: the gyro check fails
    R3 = found.imu.rotation @ exp_so3(np.full(3, 3 * _DEG / math.sqrt(3)))
    bad = d / "rot3.toml"
    save_calibration(found.with_imu(ImuExtrinsics(R3, np.zeros(3), found.imu.time_offset_s)), bad)
    code, checks = check(bad)
    assert code == 1 and checks["gyro"]["passed"] is False and checks["ring"]["passed"]
    # a centre 8 px off (the principal point and the ring): the ring check fails
    (cx, cy), m = found.center, found.mirror
    moved = dataclasses.replace(
        found, center=(cx + 8, cy), mirror=MirrorRing((m.center[0] + 8, m.center[1]), m.radius)
    )
    bad = d / "centre.toml"
    save_calibration(moved, bad)
    code, checks = check(bad)
    assert code == 1 and checks["ring"]["passed"] is False
    assert checks["ring"]["value"] == pytest.approx(8.0, abs=1.0)


def test_calib_imu_without_out_prints_the_table_to_paste(head_turn, capsys):
    import tomllib

    session, calib, truth, _ = head_turn
    assert main(["calib", "imu", str(session), "--calib", str(calib)]) == 0
    out = capsys.readouterr().out
    assert "not written: give --out FILE" in out
    table = tomllib.loads(out[out.index("[imu]") : out.index("(not written")])["imu"]
    assert angle_deg(truth.rotation, np.array(table["rotation"])) < 1.0
    assert abs(table["time_offset_s"] - truth.time_offset_s) < 0.003


def test_calib_imu_and_check_bad_input_is_one_line(head_turn, capsys, tmp_path):
    session, calib, _, _ = head_turn
    assert main(["calib", "imu", str(tmp_path / "none.mcap"), "--calib", str(calib)]) == 2
    err = capsys.readouterr().err
    assert "no such session file" in err and err.count("\n") == 1
    assert main(["calib", "check", str(session), "--calib", str(calib), "--every", "0"]) == 2
    assert "--every 0" in capsys.readouterr().err

"""The odometry stage: gyro integration, the bias filter, and frames of the simulated helmet."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest

from pipeline.geometry import exp_so3, log_so3, rotation_angle
from pipeline.odometry import (
    GyroBias,
    Odometry,
    VisionNoise,
    chi2_3_quantile,
    integrate_gyro,
)


def test_integrate_gyro_constant_rate_and_bias():
    w = np.array([0.1, -0.2, 0.3])
    bias = np.array([0.01, 0.0, -0.02])
    t = np.arange(0, 1_000_000_001, 5_000_000)  # 200 Hz over 1 s
    samples = np.column_stack([t, np.tile(w + bias, (len(t), 1))])
    R = integrate_gyro(samples, 0, 1_000_000_000, bias, None)
    assert np.allclose(log_so3(R), w, atol=1e-12)
    # an interval that does not start or end on a sample: the rate is held/interpolated
    R = integrate_gyro(samples[10:50], 52_500_000, 247_500_000, bias, samples[9])
    assert np.allclose(log_so3(R), w * 0.195, atol=1e-12)


def test_bias_filter_converges_to_the_true_bias():
    rng = np.random.default_rng(0)
    true_b = np.radians([1.0, -0.5, 0.8])
    kf = GyroBias(math.radians(1.0), 2e-5)
    sigma_v = math.radians(0.1)  # vision's rotation noise per measurement
    T = 0.4
    for _ in range(200):
        kf.predict(T)
        # z = log(R_gyro' R_vision) ~ -T (b_true - b) + n
        z = -T * (true_b - kf.b) + rng.normal(0, sigma_v, 3)
        kf.update(z, T, np.eye(3) * sigma_v**2)
    assert np.degrees(np.linalg.norm(kf.b - true_b)) < 0.05
    assert np.all(np.sqrt(np.diag(kf.P)) < math.radians(0.05))


def test_chi2_3_quantiles():
    assert chi2_3_quantile(0.5) == pytest.approx(2.3660, abs=1e-3)
    assert chi2_3_quantile(0.999) == pytest.approx(16.266, abs=1e-2)


def test_vision_noise_learns_how_overconfident_vision_is():
    rng = np.random.default_rng(3)
    sigma = math.radians(0.05)  # what vision's inlier information claims per axis
    cov_v = np.eye(3) * sigma**2
    cov_g = np.eye(3) * (0.2 * sigma) ** 2  # a gyro with a known bias: more precise
    vn = VisionNoise(200, min_samples=10, prior_scale=10.0)
    # frames where the gyro is the less precise teach nothing (its bias is one shared draw)
    for _ in range(50):
        vn.add(rng.normal(0, 30 * sigma, 3), cov_v, cov_v * 4)
    assert vn.scale == 10.0
    # vision's errors are 3x what it claims (variance 9x), with 5 % gross failures
    for _ in range(200):
        d = rng.normal(0, 3 * sigma, 3) + rng.normal(0, 0.2 * sigma, 3)
        if rng.random() < 0.05:
            d = d + rng.normal(0, 50 * sigma, 3)
        vn.add(d, cov_v, cov_g)
    assert vn.scale == pytest.approx(9.0, rel=0.3)
    # honest vision: no inflation below the information's own claim
    vn = VisionNoise(200)
    for _ in range(100):
        vn.add(rng.normal(0, 0.5 * sigma, 3), cov_v, cov_g)
    assert vn.scale == 1.0


@pytest.fixture(scope="module")
def sim_walk():
    """The first 4 s of a simulated route at 10 fps: 2 s standing, then walking off."""
    from sim.session import SimOptions, SimSession

    session = SimSession(SimOptions(building=1, walk="route", frames=40, fps=10.0))
    view = session.view()
    frames = [view.render(k, lines=False).image for k in range(session.walk.n_frames)]
    truth = [view.camera_pose(k) for k in range(session.walk.n_frames)]
    return session, view, frames, truth


def _run(sim_walk, with_imu: bool):
    """The clip through the helmet's front end (the calibration's [imu], its gravity)."""
    from pipeline.eval.frames import imu_per_frame
    from pipeline.frontend import FrontEnd

    session, view, frames, _ = sim_walk
    fe = FrontEnd(view.calibration, use_imu=with_imu)
    t_ns = session.walk.frame_t_ns
    samples = imu_per_frame(session.imu, t_ns)
    return [
        fe.odometry(fe.prepare(image, int(t_ns[k]), samples[k], k))
        for k, image in enumerate(frames)
    ]


@pytest.mark.parametrize("with_imu", [True, False], ids=["imu", "vision"])
def test_sim_walk_rotation_standing_and_distance(sim_walk, with_imu):
    _, _, _, truth = sim_walk
    res = _run(sim_walk, with_imu)
    R0, t0 = truth[0]
    # standing still for the first second: mostly rotation-only frames, no translation at all
    assert sum(r.model == "rotation" for r in res[1:10]) >= 7
    assert all(np.linalg.norm(r.pose[:3, 3]) < 0.01 for r in res[:10])
    # every frame seen, rotation within a degree of the truth at the end
    assert sum(r.ok for r in res[1:]) >= 0.9 * (len(res) - 1)
    R_true = R0.T @ truth[-1][0]
    # measured: vision alone 0.71 deg (1.40 with whole-pixel bearings on the antialiased
    # frames, bound then loosened to 2, tightened back to 1 with the sub-pixel Harris peaks),
    # 1.03 through the front end, whose pixel angle (the mean over the right and lower
    # neighbours, the lines' table, within 0.26 % of the odometry's former right-neighbour
    # angle) turns one frame's RANSAC 0.2 deg further: bound 1.1; with the gyro 0.21 deg both
    # ways (4.43 with the 5-ray antialiasing before the RANSAC held the fused rotation instead
    # of the gyro's whole span, see the README's odometry section)
    bound = 0.5 if with_imu else 1.1
    assert math.degrees(rotation_angle(res[-1].pose[:3, :3].T @ R_true)) < bound
    # walked distance in metres from the floor: within 35 % of the truth
    est = np.array([r.pose[:3, 3] for r in res])
    true = np.array([R0.T @ (t - t0) for _, t in truth])
    d_est = np.sum(np.linalg.norm(np.diff(est, axis=0), axis=1))
    d_true = np.sum(np.linalg.norm(np.diff(true, axis=0), axis=1))
    assert d_true > 1.0
    assert abs(d_est / d_true - 1.0) < 0.35
    assert any(r.scale_from == "floor" for r in res)
    for r in res[1:]:
        assert set(r.timings) == {"points", "matching", "pose", "scale", "total"}
    if with_imu:
        assert res[-1].gyro_bias is not None
    else:
        assert res[-1].gyro_bias is None


def _floor_pose(model, n=40, seed=0, floor=True):
    """A pose of ``n`` bearings seen from the keyframe and 0.1 m further along x: floor points
    1.75 m below the camera (``down`` = +z) or, ``floor=False``, points above the horizon."""
    from pipeline.relpose import RelPose

    rng = np.random.default_rng(seed)
    X1 = np.column_stack(
        [rng.uniform(-6, 6, n), rng.uniform(-6, 6, n), np.full(n, 1.75 if floor else -1.0)]
    )
    t = np.array([1.0, 0.0, 0.0])
    X2 = X1 - 0.1 * t  # X2 = R X1 + s t with s = 0.1, t = -x
    f1 = X1 / np.linalg.norm(X1, axis=1, keepdims=True)
    f2 = X2 / np.linalg.norm(X2, axis=1, keepdims=True)
    pose = RelPose(
        model,
        np.eye(3),
        -t if model == "essential" else np.zeros(3),
        np.ones(n, bool),
        np.eye(5),
        np.eye(3)[:, :2],
        1e-3,
        1.0,
    )
    return pose, f1, f2, np.full(n, 300.0)


def test_a_standing_frame_zeroes_the_kept_speed():
    """After a rotation-only frame (standing), a frame whose length is not measured carries the
    standing speed, not the walking one from before the stop (which drew a zigzag of up to
    0.5 m a frame at the 20 m walk's stop)."""
    from sim.session import default_calibration

    model = default_calibration("omni", (64, 48)).camera_model()
    odo = Odometry(model, gravity_cam=np.array([0.0, 0.0, 1.0]))
    pose, f1, f2, w = _floor_pose("essential")
    # walking: 0.1 m in 0.1 s on the floor, 1 m/s
    t, src = odo._scale(pose, f1, f2, w, pose.R, pose.t, 0.1, 0.1, 100_000_000)
    assert src == "floor"
    assert np.linalg.norm(t) == pytest.approx(0.1, rel=0.02)
    # no floor in view, the floor's votes past the pool's 1.5 s: the walking speed is kept
    pose, f1, f2, w = _floor_pose("essential", floor=False)
    t, src = odo._scale(pose, f1, f2, w, pose.R, pose.t, 0.2, 0.1, 2_000_000_000)
    assert src == "kept"
    assert np.linalg.norm(t) == pytest.approx(0.2, rel=0.02)
    # standing (rotation only), then a frame without the floor: nothing walked
    rot, f1r, f2r, wr = _floor_pose("rotation")
    t, src = odo._scale(rot, f1r, f2r, wr, rot.R, rot.t, 0.3, 0.1, 2_100_000_000)
    assert src == "none" and not np.any(t)
    t, src = odo._scale(pose, f1, f2, w, pose.R, pose.t, 0.4, 0.1, 2_200_000_000)
    assert src == "kept"
    assert np.linalg.norm(t) == 0.0


def test_bad_input_is_refused():
    from sim.session import default_calibration

    model = default_calibration("omni", (64, 48)).camera_model()
    down = np.array([0.0, 0.0, 1.0])
    odo = Odometry(model, gravity_cam=down)
    with pytest.raises(ValueError, match="64x48"):
        odo.update(np.zeros((40, 64), np.uint8), 0)
    with pytest.raises(ValueError, match="uint8"):
        odo.update(np.zeros((48, 64), np.float32), 0)
    odo.update(np.zeros((48, 64), np.uint8), 10)
    with pytest.raises(ValueError, match="not after"):
        odo.update(np.zeros((48, 64), np.uint8), 10)
    with pytest.raises(ValueError, match="rotation"):
        Odometry(model, R_cam_imu=np.eye(3) * 2, gravity_cam=down)
    with pytest.raises(ValueError, match="height"):
        Odometry(model, camera_height=-1.0, gravity_cam=down)
    with pytest.raises(ValueError, match="gravity_cam"):
        Odometry(model, gravity_cam=np.zeros(3))


def test_kernels_run_without_jit():
    """The RANSAC kernels give the same answer interpreted (NUMBA_DISABLE_JIT=1)."""
    code = (
        "import numpy as np\n"
        "from pipeline.geometry import exp_so3\n"
        "from pipeline.relpose import relative_pose, RelPoseConfig\n"
        "rng = np.random.default_rng(1)\n"
        "X = rng.normal(size=(60, 3)); X *= 4 / np.linalg.norm(X, axis=1)[:, None]\n"
        "R = exp_so3(np.array([0.05, 0.1, -0.02])); t = np.array([0.3, 0.0, 0.1])\n"
        "f1 = X / np.linalg.norm(X, axis=1)[:, None]; X2 = X @ R.T + t\n"
        "f2 = X2 / np.linalg.norm(X2, axis=1)[:, None]\n"
        "for prior in (None, R):\n"
        "    p = relative_pose(f1, f2, RelPoseConfig(threshold=1e-3), R_prior=prior)\n"
        "    print(p.model, np.round(p.R, 6).tolist(), np.round(p.t, 6).tolist())\n"
    )
    env = dict(os.environ)
    outs = []
    for jit in ("1", "0"):
        env["NUMBA_DISABLE_JIT"] = jit
        run = subprocess.run(
            [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120
        )
        assert run.returncode == 0, run.stderr
        outs.append(run.stdout)
    assert outs[0] == outs[1]
    assert outs[0].count("essential") == 2
    R = exp_so3(np.array([0.05, 0.1, -0.02]))
    assert str(np.round(R, 6).tolist()) in outs[0]

"""Relative pose on bearings, the rotation-only model, gyro fusion and the floor scale."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.geometry import (
    cross,
    exp_so3,
    format_tum,
    log_so3,
    make_pose,
    matrix_from_quat,
    parse_tum,
    quat_from_matrix,
    rotation_angle,
)
from pipeline.kernels.relpose import _essential_residuals, _rotation_residuals
from pipeline.relpose import (
    FloorConfig,
    RelPoseConfig,
    condition_on_rotation,
    floor_scale,
    floor_votes,
    fuse_rotation_prior,
    refine_essential,
    relative_pose,
    tangent_basis,
    triangulate_depths,
)
from tests.nojit import run_without_jit


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _scene(rng, n=200, R=None, t=None, noise=0.0, outliers=0.0, floor_share=0.0, height=1.5):
    """Points around an omnidirectional camera (all directions), some on the floor z = -height
    (world = camera 1: z up here); returns f1, f2, X1 and the outlier mask."""
    X = rng.normal(size=(n, 3))
    X = _unit(X) * rng.uniform(2.0, 8.0, (n, 1))
    k = int(n * floor_share)
    if k:
        # a room: nothing below its floor
        X[k:, 2] = np.maximum(X[k:, 2], -0.9 * height)
        ang = rng.uniform(0, 2 * np.pi, k)
        r = rng.uniform(1.0, 8.0, k)
        X[:k] = np.stack([r * np.cos(ang), r * np.sin(ang), np.full(k, -height)], axis=1)
    R = np.eye(3) if R is None else R
    t = np.zeros(3) if t is None else t
    X2 = X @ R.T + t
    f1, f2 = _unit(X), _unit(X2)
    if noise:
        f1 = _unit(f1 + rng.normal(0, noise, f1.shape))
        f2 = _unit(f2 + rng.normal(0, noise, f2.shape))
    bad = rng.random(n) < outliers
    bad[:k] = False
    f2[bad] = _unit(rng.normal(size=(int(bad.sum()), 3)))
    return f1, f2, X, bad


def test_so3_round_trip_and_quaternions():
    rng = np.random.default_rng(1)
    for _ in range(50):
        v = rng.normal(size=3) * rng.uniform(0, 3.0)
        R = exp_so3(v)
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-12)
        assert np.allclose(exp_so3(log_so3(R)), R, atol=1e-9)
        assert np.allclose(matrix_from_quat(quat_from_matrix(R)), R, atol=1e-12)
    R = exp_so3(np.array([0.0, math.pi - 1e-6, 0.0]))
    assert np.allclose(exp_so3(log_so3(R)), R, atol=1e-6)


def test_tum_round_trip():
    rng = np.random.default_rng(2)
    poses = np.array([make_pose(exp_so3(rng.normal(size=3)), rng.normal(size=3)) for _ in range(4)])
    t_ns = np.array([0, 33_333_333, 1_500_000_000, 12_000_000_001])
    t, back = parse_tum(format_tum(t_ns, poses))
    assert np.allclose(t, t_ns * 1e-9)
    assert np.allclose(back, poses, atol=1e-6)
    with pytest.raises(ValueError, match="line 2"):
        parse_tum("0 0 0 0 0 0 0 1\n1 2 3\n")


def test_residual_kernels_match_numpy():
    rng = np.random.default_rng(3)
    f1, f2, _, _ = _scene(rng, 50, exp_so3(np.array([0.1, -0.2, 0.3])), np.array([0.3, 0, 0.1]))
    R = exp_so3(rng.normal(size=3) * 0.1)
    t = _unit(rng.normal(size=3))
    tx = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
    E = tx @ R
    out = np.empty(len(f1))
    _essential_residuals(f1, f2, np.ones(len(f1)), E, out)
    e = np.abs(np.einsum("ij,ij->i", f2, f1 @ E.T))
    ref = 0.5 * e * (1 / np.linalg.norm(f1 @ E.T, axis=1) + 1 / np.linalg.norm(f2 @ E, axis=1))
    assert np.allclose(out, ref, atol=1e-12)
    _rotation_residuals(f1, f2, np.ones(len(f1)), R, out)
    assert np.allclose(out, np.linalg.norm(np.cross(f2, f1 @ R.T), axis=1), atol=1e-12)


def _refine_reference(f1, f2, w, R, t, k, iterations):
    """The Gauss-Newton of :func:`refine_essential` in plain numpy (its kernel's reference)."""
    sigma, info = k, np.zeros((5, 5))
    for _ in range(iterations):
        g = f1 @ R.T
        c = np.cross(t, g)
        s = w / np.maximum(np.linalg.norm(c, axis=1), 1e-12)
        r = np.einsum("ij,ij->i", f2, c) * s
        B = tangent_basis(t)
        J = np.empty((len(r), 5))
        J[:, :3] = s[:, None] * ((g @ t)[:, None] * f2 - np.einsum("ij,ij->i", f2, g)[:, None] * t)
        J[:, 3:] = s[:, None] * (np.cross(g, f2) @ B)
        hw = np.where(np.abs(r) <= k, 1.0, k / np.maximum(np.abs(r), 1e-300))
        H = (J * hw[:, None]).T @ J + 1e-12 * np.eye(5)
        dx = -np.linalg.solve(H, (J * hw[:, None]).T @ r)
        R = exp_so3(dx[:3]) @ R
        t = t + B @ dx[3:]
        t /= np.linalg.norm(t)
        sigma = max(1.4826 * float(np.median(np.abs(r))), 1e-9)
        info = H / sigma**2
        if float(dx @ dx) < 1e-16:
            break
    return R, t, info, tangent_basis(t), sigma


def test_refine_kernel_is_the_numpy_gauss_newton():
    rng = np.random.default_rng(8)
    R_true, t_true = exp_so3(np.array([0.02, -0.05, 0.03])), _unit(np.array([0.4, 0.1, -0.2]))
    f1, f2, _, _ = _scene(rng, 120, R_true, 0.3 * t_true, noise=1e-3, outliers=0.1)
    w = rng.uniform(100.0, 300.0, len(f1))
    R0 = exp_so3(rng.normal(size=3) * 0.01) @ R_true
    t0 = _unit(t_true + rng.normal(size=3) * 0.05)
    cfg = RelPoseConfig(threshold=2.0)
    got = refine_essential(f1, f2, w, R0, t0, cfg)
    ref = _refine_reference(f1, f2, w, R0, t0, 2.0, cfg.refine_iterations)
    for a, b in zip(got, ref, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12)
    assert rotation_angle(got[0] @ R_true.T) < rotation_angle(R0 @ R_true.T)
    np.testing.assert_allclose(got[3].T @ got[1], 0.0, atol=1e-12)  # the basis is of t's plane
    np.testing.assert_array_equal(cross(f1, f2), np.cross(f1, f2))
    with pytest.raises(ValueError, match="weights"):
        refine_essential(f1, f2, w[:-1], R0, t0, cfg)


def test_refine_kernel_runs_without_jit():
    run_without_jit(__file__, ("test_refine_kernel_is_the_numpy_gauss_newton",))


@pytest.mark.parametrize("with_prior", [False, True], ids=["vision", "gyro-prior"])
def test_essential_recovers_motion_with_outliers(with_prior):
    rng = np.random.default_rng(4)
    R = exp_so3(np.array([0.02, 0.3, -0.05]))
    t = np.array([0.4, -0.1, 0.2])
    f1, f2, _, bad = _scene(rng, 300, R, t, noise=0.001, outliers=0.3)
    prior = exp_so3(np.array([0.003, -0.002, 0.001])) @ R if with_prior else None
    pose = relative_pose(f1, f2, RelPoseConfig(threshold=0.006), R_prior=prior)
    assert pose.model == "essential"
    assert rotation_angle(pose.R.T @ R) < math.radians(0.1)
    assert np.degrees(np.arccos(pose.t @ _unit(t))) < 1.0
    # nearly every outlier rejected, nearly every inlier kept
    assert np.count_nonzero(pose.inliers & bad) <= 0.05 * bad.sum()
    assert np.count_nonzero(pose.inliers & ~bad) >= 0.95 * (~bad).sum()
    assert pose.information.shape == (5, 5) and np.all(np.linalg.eigvalsh(pose.information) > 0)


def test_tiny_baseline_is_rotation_only():
    rng = np.random.default_rng(5)
    R = exp_so3(np.array([0.0, 0.0, 0.2]))
    f1, f2, _, _ = _scene(rng, 200, R, np.array([1e-4, 0, 0]), noise=0.0005, outliers=0.2)
    pose = relative_pose(f1, f2, RelPoseConfig(threshold=0.004))
    assert pose.model == "rotation"
    assert not np.any(pose.t)
    assert rotation_angle(pose.R.T @ R) < math.radians(0.05)
    # a real baseline is not taken for a rotation
    f1, f2, _, _ = _scene(rng, 200, R, np.array([0.3, 0, 0]), noise=0.0005)
    assert relative_pose(f1, f2, RelPoseConfig(threshold=0.004)).model == ("essential")


def test_too_few_matches_is_none():
    rng = np.random.default_rng(6)
    f1, f2, _, _ = _scene(rng, 7)
    assert relative_pose(f1, f2).model == "none"
    f1, f2 = _unit(rng.normal(size=(60, 3))), _unit(rng.normal(size=(60, 3)))
    assert relative_pose(f1, f2, RelPoseConfig(threshold=1e-4)).model == "none"
    with pytest.raises(ValueError, match="finite"):
        relative_pose(np.full((10, 3), np.nan), np.ones((10, 3)))


def test_fusion_weights_prior_by_covariance():
    rng = np.random.default_rng(7)
    R = exp_so3(np.array([0.01, 0.2, 0.0]))
    t = np.array([0.3, 0.0, 0.1])
    f1, f2, _, _ = _scene(rng, 200, R, t, noise=0.002)
    pose = relative_pose(f1, f2, RelPoseConfig(threshold=0.01))
    off = exp_so3(np.array([0.0, 0.0, 0.01])) @ pose.R
    # a very confident prior wins, a vague one changes nothing
    R_tight, _ = fuse_rotation_prior(pose, off, np.eye(3) * 1e-12)
    R_loose, _ = fuse_rotation_prior(pose, off, np.eye(3) * 1e2)
    assert rotation_angle(R_tight.T @ off) < 1e-5
    assert rotation_angle(R_loose.T @ pose.R) < 1e-5
    # in between: the result lies between the two on the line joining them
    R_mid, _ = fuse_rotation_prior(pose, off, np.linalg.inv(pose.information[:3, :3]))
    a, b = rotation_angle(R_mid.T @ pose.R), rotation_angle(R_mid.T @ off)
    assert 0 < a < 0.01 and 0 < b < 0.01


def test_condition_on_rotation_is_the_limit_of_a_sure_prior():
    rng = np.random.default_rng(11)
    R = exp_so3(np.array([0.01, 0.2, 0.0]))
    t = np.array([0.3, 0.0, 0.1])
    f1, f2, _, _ = _scene(rng, 200, R, t, noise=0.002)
    pose = relative_pose(f1, f2, RelPoseConfig(threshold=0.01))
    off = exp_so3(np.array([0.0, 0.005, 0.01])) @ pose.R
    R_c, t_c = condition_on_rotation(pose, off)
    R_f, t_f = fuse_rotation_prior(pose, off, np.eye(3) * 1e-14)
    assert np.allclose(R_c, off)
    assert rotation_angle(R_f.T @ off) < 1e-6
    assert np.allclose(t_c, t_f, atol=1e-6)
    assert np.linalg.norm(t_c) == pytest.approx(1.0)
    # the translation moved with the rotation as vision's information couples them
    assert not np.allclose(t_c, pose.t, atol=1e-6)


def test_floor_votes_are_not_selected_by_their_own_value():
    """Slow walking: 3 cm between the views, 1 px of noise on 500 px/rad bearings. A lever
    taken at each point's own vote dropped the points that noise made vote low (their median
    came out 6-7 % high); at the pair's median vote the kept votes' median is the truth."""
    t = np.array([0.03, 0.0, 0.0])
    R = exp_so3(np.array([0.0, 0.0, 0.02]))
    for seed in range(4):
        rng = np.random.default_rng(seed)
        f1, f2, _, _ = _scene(rng, 300, R, t, noise=0.001, floor_share=1.0, height=1.5)
        px = np.full(len(f1), 500.0)
        v = floor_votes(f1, f2, R, t / 0.03, np.array([0.0, 0.0, -1.0]), 1.5, FloorConfig(), px)
        assert len(v.scale) > 150
        assert np.median(v.scale) == pytest.approx(0.03, rel=0.03)


def test_floor_scale_finds_floor_among_walls():
    rng = np.random.default_rng(8)
    R = exp_so3(np.array([0.0, 0.0, 0.05]))
    t = np.array([0.12, 0.03, 0.0])  # 12 cm forward: one frame of walking at 10 fps
    f1, f2, X, _ = _scene(rng, 300, R, t, noise=0.0005, floor_share=0.3, height=1.5)
    down = np.array([0.0, 0.0, -1.0])
    pose = relative_pose(f1, f2, RelPoseConfig(threshold=0.003))
    assert pose.model == "essential"
    px = np.full(len(f1), 1.0 / 0.002)  # weights: pixels per radian (a 0.002 rad pixel)
    inl = pose.inliers
    fs = floor_scale(f1[inl], f2[inl], pose.R, pose.t, down, 1.5, weights=px[inl])
    assert fs.scale == pytest.approx(np.linalg.norm(t), rel=0.08)
    # a tight window (precise votes) keeps the floor points only
    tight = floor_scale(
        f1[inl], f2[inl], pose.R, pose.t, down, 1.5, FloorConfig(tolerance=0.05), px[inl]
    )
    assert tight.scale == pytest.approx(np.linalg.norm(t), rel=0.03)
    on_floor = np.abs(X[inl, 2] + 1.5) < 1e-9
    assert np.count_nonzero(tight.floor & ~on_floor) <= 0.1 * np.count_nonzero(tight.floor)
    assert np.count_nonzero(tight.floor & on_floor) >= 0.4 * np.count_nonzero(on_floor)
    # no floor in view (everything above the horizon): no scale
    up = np.array([0.0, 0.0, 1.0])
    sel = (f1 @ up > 0.2) & pose.inliers
    fs = floor_scale(f1[sel], f2[sel], pose.R, pose.t, down, 1.5, FloorConfig(), px[sel])
    assert math.isnan(fs.scale)


def test_triangulation_depths():
    rng = np.random.default_rng(9)
    R = exp_so3(np.array([0.1, 0.0, 0.0]))
    t = np.array([0.5, 0.0, 0.0])
    f1, f2, X, _ = _scene(rng, 40, R, t)
    l1, l2 = triangulate_depths(f1, f2, R, t)
    assert np.allclose(l1, np.linalg.norm(X, axis=1), rtol=1e-6)
    assert np.allclose(l2, np.linalg.norm(X @ R.T + t, axis=1), rtol=1e-6)

"""ATE and RPE against the figures evo itself printed (evo 1.38.1, ``pip install evo``) on the
real RGB-D poses of ``shared/data/rgbd/pose.txt`` and a fixed perturbed estimate of them.

The fixtures ``tests/fixtures/odometry/rgbd_pose.tum`` (pose.txt with timestamps 1..5 s) and
``rgbd_estimate.tum`` (the poses moved by a fixed rigid motion plus fixed per-pose errors)
were given to::

    evo_ape tum rgbd_pose.tum rgbd_estimate.tum --align                    # rmse 0.049475
    evo_rpe tum rgbd_pose.tum rgbd_estimate.tum --delta 0.5 --delta_unit m # rmse 0.080528
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from pipeline.eval.trajectory import (
    align,
    ate_rmse,
    heading_error_deg,
    path_pairs,
    rpe_rmse,
    umeyama_rigid,
)
from pipeline.geometry import exp_so3, make_pose, parse_tum

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "odometry"


def _load(name):
    return parse_tum((FIXTURES / name).read_text(), name)[1]


def test_fixture_is_the_shared_pose_file(shared_data):
    ref = _load("rgbd_pose.tum")
    raw = np.loadtxt(shared_data / "rgbd" / "pose.txt")
    assert np.allclose(ref[:, :3, 3], raw[:, :3], atol=1e-9)


def test_ate_matches_evo():
    ref, est = _load("rgbd_pose.tum"), _load("rgbd_estimate.tum")
    assert ate_rmse(est, ref) == pytest.approx(0.049475, abs=2e-6)


def test_rpe_matches_evo():
    ref, est = _load("rgbd_pose.tum"), _load("rgbd_estimate.tum")
    assert rpe_rmse(est, ref, 0.5) == pytest.approx(0.080528, abs=2e-6)


def test_alignment_undoes_a_rigid_motion_but_not_a_scale():
    rng = np.random.default_rng(0)
    ref = np.array(
        [make_pose(exp_so3(rng.normal(size=3)), rng.normal(size=3) * 3) for _ in range(30)]
    )
    G = make_pose(exp_so3(np.array([0.3, -0.2, 1.0])), np.array([1.0, 2.0, -3.0]))
    est = np.einsum("ij,njk->nik", G, ref)
    assert ate_rmse(est, ref) < 1e-9
    assert np.allclose(align(est, ref), ref, atol=1e-9)
    scaled = ref.copy()
    scaled[:, :3, 3] *= 1.1
    assert ate_rmse(scaled, ref) > 0.05  # no scale fix: the scale error shows
    R, t = umeyama_rigid(ref[:, :3, 3], ref[:, :3, 3])
    assert np.allclose(R, np.eye(3)) and np.allclose(t, 0)


def test_path_pairs_follow_evo():
    # positions 0.3 m apart along x: every 4th pose passes 1 m (0.3 * 4 = 1.2 >= 1)
    ref = np.array([make_pose(np.eye(3), np.array([0.3 * k, 0, 0])) for k in range(13)])
    assert path_pairs(ref, 1.0) == [(0, 4), (4, 8), (8, 12)]
    assert math.isnan(rpe_rmse(ref[:3], ref[:3], 1.0))  # 0.6 m of path: no pair


def test_heading_error_is_the_yaw_of_the_error():
    up = np.array([0.0, 0.0, 1.0])
    R = exp_so3(np.array([0.1, 0.2, 0.3]))
    E = exp_so3(np.radians([0.0, 0.0, 2.5]))
    assert heading_error_deg(E @ R, R, up) == pytest.approx(2.5, abs=1e-9)
    tilt = exp_so3(np.radians([3.0, 0.0, 0.0]))
    assert abs(heading_error_deg(tilt @ R, R, up)) < 0.01

"""Trajectory error metrics with evo's definitions (M. Grupp, *evo*, 2017; the standard evaluator).

- **ATE** (evo ``evo_ape tum ref est --align``, translation part): the estimate is aligned to the
  reference by the least-squares rigid motion of the positions (Umeyama 1991, no scale: the
  odometry's scale is metric, so scale errors must show), then the RMSE of the position
  differences.
- **RPE per metre** (evo ``evo_rpe tum ref est --delta 1 --delta_unit m``, translation part):
  pose pairs ``(i, j)`` of consecutive pair points: the first pose, then each pose where the
  *reference* path has grown by ``delta`` metres since the last pair point (evo 1.38's
  ``filter_pairs_by_path``, consecutive pairs), error
  ``E = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j)``, RMSE of ``|trans(E)|``.

Poses are (N, 4, 4) float64 ``T_world_cam`` sampled at the same times (associate first).
``tests/unit/test_trajectory_metrics.py`` checks these against figures evo 1.38 printed on the
RGB-D poses of ``shared/data/rgbd/pose.txt``.
"""

from __future__ import annotations

import math

import numpy as np

from pipeline.geometry import invert_pose, make_pose


def umeyama_rigid(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rigid motion ``(R, t)`` minimising ``sum |dst_i - (R src_i + t)|^2`` (Umeyama, s = 1).

    Parameters
    ----------
    src, dst
        (N, 3) float64 positions, N >= 2 (N >= 3 not collinear for a unique rotation).
    """
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 3 or len(src) < 2:
        raise ValueError(f"need two (N>=2, 3) position arrays, got {src.shape} and {dst.shape}")
    mu_s, mu_d = src.mean(axis=0), dst.mean(axis=0)
    C = (dst - mu_d).T @ (src - mu_s) / len(src)
    U, _, Vt = np.linalg.svd(C)
    S = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        S[2, 2] = -1.0
    R = U @ S @ Vt
    return R, mu_d - R @ mu_s


def align(est: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """``est`` (N, 4, 4) moved by the rigid motion that best fits its positions to ``ref``'s."""
    R, t = umeyama_rigid(est[:, :3, 3], ref[:, :3, 3])
    return np.einsum("ij,njk->nik", make_pose(R, t), est)


def ate_rmse(est: np.ndarray, ref: np.ndarray) -> float:
    """Absolute trajectory error: RMSE of positions after :func:`align`, in the poses' unit."""
    _check(est, ref)
    d = align(est, ref)[:, :3, 3] - ref[:, :3, 3]
    return float(math.sqrt(np.mean(np.sum(d * d, axis=1))))


def path_pairs(ref: np.ndarray, delta: float) -> list[tuple[int, int]]:
    """evo's consecutive pairs by path length: the first pose and each index where the reference
    path has grown by ``delta`` since the previous such index, paired in order."""
    ids = [0]
    path = 0.0
    p = ref[:, :3, 3]
    for i in range(1, len(p)):
        path += float(np.linalg.norm(p[i] - p[i - 1]))
        if path >= delta:
            ids.append(i)
            path = 0.0
    return list(zip(ids, ids[1:], strict=False))


def rpe_rmse(est: np.ndarray, ref: np.ndarray, delta: float = 1.0) -> float:
    """Relative pose error, translation part, RMSE over :func:`path_pairs` (NaN if none)."""
    _check(est, ref)
    pairs = path_pairs(ref, delta)
    if not pairs:
        return math.nan
    err = []
    for i, j in pairs:
        dq = invert_pose(ref[i]) @ ref[j]
        dp = invert_pose(est[i]) @ est[j]
        E = invert_pose(dq) @ dp
        err.append(float(np.linalg.norm(E[:3, 3])))
    return float(math.sqrt(np.mean(np.square(err))))


def path_length(poses: np.ndarray) -> float:
    """Length of the path through the positions, in the poses' unit."""
    p = poses[:, :3, 3]
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))


def heading_error_deg(R_est: np.ndarray, R_ref: np.ndarray, up: np.ndarray) -> float:
    """Heading (yaw about ``up``) of the rotation error ``R_est R_ref'`` in the world frame, deg.

    Parameters
    ----------
    R_est, R_ref
        (3, 3) world-from-camera rotations in the same world frame.
    up
        (3,) world up direction.
    """
    E = R_est @ R_ref.T
    up = up / np.linalg.norm(up)
    # a horizontal vector, rotated by E, projected on the horizontal plane: its turn about up
    a = np.cross(up, [1.0, 0.0, 0.0])
    if np.linalg.norm(a) < 0.1:
        a = np.cross(up, [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    b = E @ a
    b -= (b @ up) * up
    return float(np.degrees(math.atan2(np.cross(a, b) @ up, a @ b)))


def _check(est: np.ndarray, ref: np.ndarray) -> None:
    if est.shape != ref.shape or est.ndim != 3 or est.shape[1:] != (4, 4):
        raise ValueError(f"trajectories must be two (N, 4, 4) arrays, got {est.shape}, {ref.shape}")

"""Robust nonlinear refinement of the unified model's intrinsics and every board pose.

The unknowns: ``[fx, fy, cx, cy, skew, xi, k1, k2, p1, p2]`` (any subset held fixed) and per
image a rotation vector and a translation (m). The residuals: every corner's projection minus
its detection, px. Levenberg-Marquardt (Marquardt's diagonal damping) on the Huber cost of the
residuals' lengths (scale ``f_scale`` px: a few wrong corners do not pull the fit; iteratively
reweighted), with the analytic Jacobian: the camera kernel's d pixel / d intrinsics and d pixel /
d point (:func:`hal.camera_model.omni_project_jacobian`), the point's derivative by the pose
through ``d (R p) / d w = -R [p]x J_r(w)`` (``J_r`` the right Jacobian of SO(3)) and ``d (R p +
t) / d t = I``. The Jacobian is sparse (an image's residuals depend on the intrinsics and its own
pose only), so each step solves the normal equations by the Schur complement of the poses: a
10 x 10 system plus one 6 x 6 per image, milliseconds for 20 images (``scipy``'s
``least_squares`` took 20-40 s on this machine for the same problem: a dense SVD per step, or
hundreds of inexact LSMR steps). The standard deviations: the diagonal of ``sigma^2 S^-1`` at the
optimum (``S`` the Schur complement: the intrinsics' block of the inverse normal matrix),
``sigma^2`` the weighted residuals' variance (``sum w r^2 / (m - n)``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from hal.camera_kernels import OMNI_JACOBIAN_PARAMS
from hal.camera_model import omni_project_jacobian

#: the Huber cost's scale, px: residuals beyond it count linearly
F_SCALE = 1.0
#: stop when a step lowers the cost by less than this share (or moves no intrinsic by more)
TOLERANCE = 1e-10
MAX_ITERATIONS = 100


def _skew(p: np.ndarray) -> np.ndarray:
    """(N, 3, 3) cross-product matrices of ``p`` (N, 3)."""
    z = np.zeros(len(p))
    return np.stack(
        [
            np.stack([z, -p[:, 2], p[:, 1]], axis=1),
            np.stack([p[:, 2], z, -p[:, 0]], axis=1),
            np.stack([-p[:, 1], p[:, 0], z], axis=1),
        ],
        axis=1,
    )


def right_jacobian(w: np.ndarray) -> np.ndarray:
    """(n, 3, 3) right Jacobians of SO(3) at the rotation vectors ``w`` (n, 3), rad:
    ``J_r = I - (1 - cos t) / t^2 [w]x + (t - sin t) / t^3 [w]x^2``."""
    w = np.asarray(w, dtype=np.float64).reshape(-1, 3)
    th = np.linalg.norm(w, axis=1)
    W = _skew(w)
    small = th < 1e-8
    t = np.where(small, 1.0, th)
    a = np.where(small, 0.5, (1 - np.cos(t)) / t**2)
    b = np.where(small, 1.0 / 6.0, (t - np.sin(t)) / t**3)
    return np.eye(3)[None] - a[:, None, None] * W + b[:, None, None] * (W @ W)


@dataclass
class OmniFit:
    """The refined unified model.

    Attributes
    ----------
    intrinsics : (10,) float64
        ``[fx, fy, cx, cy, skew, xi, k1, k2, p1, p2]``.
    std : (10,) float64
        Their standard deviations (0 where held fixed).
    poses : list of (R (3, 3), t (3,))
        Each image's board pose, ``p_cam = R p_board + t``.
    residuals : list of (N, 2) float64
        Per image, projection minus detection, px.
    rms : list of float
        Per image, the RMS of the residuals' lengths, px.
    rms_all : float
        Over every corner.
    iterations : int
        Levenberg-Marquardt steps taken.
    """

    intrinsics: np.ndarray
    std: np.ndarray
    poses: list[tuple[np.ndarray, np.ndarray]]
    residuals: list[np.ndarray]
    rms: list[float]
    rms_all: float
    iterations: int = 0
    names: tuple[str, ...] = field(default=OMNI_JACOBIAN_PARAMS)


def project_board(intrinsics, board: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(N, 2) pixels of ``board`` (N, 3) at pose ``(R, t)`` through ``intrinsics`` (10,)."""
    return omni_project_jacobian(board @ R.T + t, intrinsics)[0]


def huber_weights(lengths: np.ndarray, f_scale: float) -> np.ndarray:
    """IRLS weights of the Huber cost on residual lengths (px): 1 inside ``f_scale``, then
    ``f_scale / length``."""
    return np.minimum(1.0, f_scale / np.maximum(lengths, 1e-300))


def huber_cost(lengths: np.ndarray, f_scale: float) -> float:
    """The Huber cost of residual lengths (px^2): ``e^2 / 2`` inside ``f_scale``, linear beyond."""
    e = np.abs(lengths)
    inner = e <= f_scale
    return float(np.sum(np.where(inner, 0.5 * e * e, f_scale * (e - 0.5 * f_scale))))


def _normal(jk, jp, res, wts):
    """The weighted normal equations' blocks: ``A`` (nf, nf) of the intrinsics, ``B`` (n, 6, 6)
    of each pose, ``C`` (n, nf, 6) between them, and the gradients ``gk`` (nf,), ``gp`` (n, 6)."""
    n_img = jk.shape[0]
    w2 = np.repeat(wts, 2, axis=1)[:, :, None]  # (n, 2P, 1): both coordinates of a corner
    rows = 2 * jk.shape[1]
    Jk = jk.reshape(n_img, rows, jk.shape[-1])
    Jp = jp.reshape(n_img, rows, 6)
    r = res.reshape(n_img, -1, 1)
    Jkt = Jk.transpose(0, 2, 1)
    Jpt = Jp.transpose(0, 2, 1)
    A = np.sum(Jkt @ (w2 * Jk), axis=0)
    C = Jkt @ (w2 * Jp)
    B = Jpt @ (w2 * Jp)
    gk = np.sum(Jkt @ (w2 * r), axis=0)[:, 0]
    gp = (Jpt @ (w2 * r))[:, :, 0]
    return A, B, C, gk, gp


def refine_omni(
    board: np.ndarray,
    corner_sets: list[np.ndarray],
    intrinsics: np.ndarray,
    poses: list[tuple[np.ndarray, np.ndarray]],
    *,
    fixed: tuple[str, ...] = (),
    f_scale: float = F_SCALE,
    max_iterations: int = MAX_ITERATIONS,
) -> OmniFit:
    """Refine ``intrinsics`` (10,) and ``poses`` on the corners of every image.

    Parameters
    ----------
    board : (N, 3) float64
        The board's points, m.
    corner_sets : list of (N, 2) float64
        The detected corners of each image, px.
    intrinsics : (10,)
        The start, :data:`hal.camera_kernels.OMNI_JACOBIAN_PARAMS` order.
    poses : list of (R, t)
        The start of each image's pose.
    fixed
        Names of intrinsics held at their start (e.g. ``("skew",)``).
    f_scale
        The Huber cost's scale, px.
    max_iterations
        Levenberg-Marquardt steps allowed.

    Raises
    ------
    ValueError
        An unknown name in ``fixed``, or no image.
    """
    names = OMNI_JACOBIAN_PARAMS
    bad = [f for f in fixed if f not in names]
    if bad:
        raise ValueError(f"refine: unknown intrinsics {bad}, expected some of {names}")
    if not corner_sets:
        raise ValueError("refine: no image with corners")
    free = np.array([n not in fixed for n in names])
    nf = int(free.sum())
    n_img = len(corner_sets)
    obs = np.stack(corner_sets)  # (n_img, n_pts, 2)
    k = np.asarray(intrinsics, dtype=np.float64).copy()
    pose = np.stack([np.concatenate([cv2.Rodrigues(R)[0].ravel(), t]) for R, t in poses])
    skew_board = _skew(board)

    n_pts = board.shape[0]

    def evaluate(k: np.ndarray, pose: np.ndarray, want_jac: bool):
        Rs = np.stack([cv2.Rodrigues(pose[i, :3])[0] for i in range(n_img)])
        X = np.einsum("ikl,pl->ipk", Rs, board) + pose[:, None, 3:]
        pix, d_k, d_p, ok = omni_project_jacobian(X.reshape(-1, 3), k)
        pix = pix.reshape(obs.shape)
        ok = ok.reshape(n_img, n_pts)
        # a point with no projection: a large residual, no gradient (it is down-weighted)
        res = np.where(ok[..., None], pix - obs, 1e3)
        if not want_jac:
            return res, None, None
        jk = d_k[:, :, free].reshape(obs.shape + (nf,))
        d_p = d_p.reshape(n_img, n_pts, 2, 3)
        # d X / d w = -R [p]x J_r(w), per image and point
        Jr = right_jacobian(pose[:, :3])
        dXdw = -(Rs[:, None] @ skew_board[None]) @ Jr[:, None]
        jp = np.empty(obs.shape + (6,))
        jp[..., :3] = d_p @ dXdw
        jp[..., 3:] = d_p
        return res, jk, jp

    res, jk, jp = evaluate(k, pose, True)
    cost = huber_cost(np.linalg.norm(res, axis=2), f_scale)
    lam = 1e-3
    steps = 0
    for _ in range(max_iterations):
        A, B, C, gk, gp = _normal(jk, jp, res, huber_weights(np.linalg.norm(res, axis=2), f_scale))
        improved = False
        while lam < 1e12:
            Ad = A + lam * np.diag(np.diag(A))
            Bd = B + lam * (np.diagonal(B, axis1=1, axis2=2)[:, :, None] * np.eye(6))
            Binv = np.linalg.inv(Bd)
            CB = C @ Binv
            S = Ad - np.sum(CB @ C.transpose(0, 2, 1), axis=0)
            rhs = -gk + np.sum(CB @ gp[:, :, None], axis=0)[:, 0]
            # Jacobi scaling: focal (hundreds of px) and distortion (hundredths) in one system
            dsc = 1.0 / np.sqrt(np.maximum(np.diag(S), 1e-300))
            try:
                dk = dsc * np.linalg.solve(S * dsc[:, None] * dsc[None, :], dsc * rhs)
            except np.linalg.LinAlgError:
                lam *= 10
                continue
            dp = (Binv @ (-gp - C.transpose(0, 2, 1) @ dk)[:, :, None])[:, :, 0]
            k_new = k.copy()
            k_new[free] += dk
            pose_new = pose + dp
            res_new, jk_new, jp_new = evaluate(k_new, pose_new, True)
            cost_new = huber_cost(np.linalg.norm(res_new, axis=2), f_scale)
            if cost_new < cost:
                improved = True
                break
            lam *= 4.0
        if not improved:
            break  # no step lowers the cost: the minimum
        # the largest change: relative for the intrinsics, rad and m for the poses
        step = max(
            float(np.max(np.abs(dk) / np.maximum(np.abs(k[free]), 1e-3), initial=0.0)),
            float(np.max(np.abs(dp))),
        )
        k, pose, res, jk, jp = k_new, pose_new, res_new, jk_new, jp_new
        steps += 1
        done = cost - cost_new <= TOLERANCE * cost or step < TOLERANCE
        cost = cost_new
        lam = max(lam / 3.0, 1e-9)
        if done:
            break
    # the intrinsics' covariance: sigma^2 times the inverse Schur complement (no damping)
    wts = huber_weights(np.linalg.norm(res, axis=2), f_scale)
    A, B, C, _, _ = _normal(jk, jp, res, wts)
    S = A - np.sum(C @ np.linalg.pinv(B) @ C.transpose(0, 2, 1), axis=0)
    dof = max(res.size - nf - 6 * n_img, 1)
    sigma2 = float(np.sum(wts[..., None] * res**2)) / dof
    std = np.zeros(10)
    std[free] = np.sqrt(np.maximum(np.diag(np.linalg.pinv(S)), 0.0) * sigma2)
    poses_out = [(cv2.Rodrigues(pose[i, :3])[0], pose[i, 3:].copy()) for i in range(n_img)]
    lengths = np.linalg.norm(res, axis=2)
    return OmniFit(
        intrinsics=k,
        std=std,
        poses=poses_out,
        residuals=[res[i] for i in range(n_img)],
        rms=[float(np.sqrt(np.mean(lengths[i] ** 2))) for i in range(n_img)],
        rms_all=float(np.sqrt(np.mean(lengths**2))),
        iterations=steps,
    )

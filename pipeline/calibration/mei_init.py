"""The initial estimate of the unified model (Mei and Rives, ICRA 2007, section IV).

With ``xi = 1`` and no distortion the model is a parabola: a pixel ``p`` at ``(u, v)`` from the
centre (``rho^2 = u^2 + v^2``) lifts to the ray ``(u, v, gamma / 2 - rho^2 / (2 gamma))``, gamma
the generalised focal. The centre comes from the mirror ring. A 3-D line lies on a plane through
the centre, normal ``n``: ``n1 u + n2 v + a + b rho^2 = 0`` with ``a = n3 gamma / 2``, ``b = -n3 /
(2 gamma)``, so ``gamma^2 = -a / b`` from the null vector of the line image's points. The
board's rows and columns are such lines (Mei's toolbox asks the user to click one): each gives
a candidate, and the candidate whose board poses (a homography from the board to the lifted
rays, per image) reproject best wins. Then ``fx = fy = gamma``.
"""

from __future__ import annotations

import cv2
import numpy as np

#: a line image is used when its points bend: |b| rho_max^2 above this share of |a| + |n . p|
MIN_CURVATURE = 0.02
#: candidates of gamma evaluated by their reprojection (quantiles of the line estimates)
CANDIDATES = 15


def lift_parabolic(pixels: np.ndarray, gamma: float, center) -> np.ndarray:
    """(N, 3) unit rays of ``pixels`` (N, 2) for ``xi = 1``, focal ``gamma``, no distortion."""
    u = pixels[:, 0] - center[0]
    v = pixels[:, 1] - center[1]
    rays = np.stack([u, v, gamma / 2 - (u * u + v * v) / (2 * gamma)], axis=1)
    return rays / np.linalg.norm(rays, axis=1, keepdims=True)


def line_gamma(points: np.ndarray, center) -> float | None:
    """gamma^2 of one line image ``points`` (K, 2), K >= 4; None when the points do not bend
    enough (a radial line, or a line seen straight) or the estimate is not positive."""
    u = points[:, 0] - center[0]
    v = points[:, 1] - center[1]
    scale = float(np.sqrt(np.mean(u * u + v * v)))
    if not scale > 0:
        return None
    us, vs = u / scale, v / scale
    A = np.stack([us, vs, np.ones_like(us), us * us + vs * vs], axis=1)
    _, sv, vt = np.linalg.svd(A)
    n1, n2, a, b = vt[-1]
    # curvature against the line's own terms, else noise decides
    if abs(b) * float(np.max(us * us + vs * vs)) < MIN_CURVATURE * (abs(a) + np.hypot(n1, n2)):
        return None
    g2 = -a / b  # in units of scale^2
    return float(g2) * scale * scale if g2 > 0 else None


def pose_from_rays(board: np.ndarray, rays: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Board pose ``(R, t)`` (``ray ~ R p + t``) from its points ``board`` (N, 3, z = 0) and
    their unit rays (N, 3): the homography of the plane (DLT on normalised points), then the
    nearest rotation; the board in front of the rays."""
    xy = board[:, :2]
    mu = xy.mean(axis=0)
    s = float(np.sqrt(np.mean(np.sum((xy - mu) ** 2, axis=1)))) or 1.0
    q = np.column_stack([(xy - mu) / s, np.ones(len(xy))])
    # ray x (H p) = 0: three rows per point (two independent)
    x, y, z = rays[:, 0:1], rays[:, 1:2], rays[:, 2:3]
    zero = np.zeros_like(q)
    rows = np.concatenate(
        [
            np.hstack([zero, -z * q, y * q]),
            np.hstack([z * q, zero, -x * q]),
            np.hstack([-y * q, x * q, zero]),
        ]
    )
    _, _, vt = np.linalg.svd(rows, full_matrices=False)
    H = vt[-1].reshape(3, 3)
    # undo the normalisation: p_norm = N p with N = [[1/s, 0, -mu/s], [0, 1/s, ...], [0, 0, 1]]
    N = np.array([[1 / s, 0, -mu[0] / s], [0, 1 / s, -mu[1] / s], [0, 0, 1.0]])
    H = H @ N
    lam = 2.0 / (np.linalg.norm(H[:, 0]) + np.linalg.norm(H[:, 1]))
    H = H * lam
    ph = np.column_stack([xy, np.ones(len(xy))])
    if np.mean(np.einsum("ij,ij->i", rays, ph @ H.T)) < 0:
        H = -H
    r1, r2 = H[:, 0], H[:, 1]
    M = np.column_stack([r1, r2, np.cross(r1, r2)])
    U, _, Vt = np.linalg.svd(M)
    R = U @ Vt
    if np.linalg.det(R) < 0:
        R = U @ np.diag([1, 1, -1]) @ Vt
    return R, H[:, 2].copy()


def _reprojection(board, corners, gamma, center, R, t) -> np.ndarray:
    """Pixel errors (N,) of the parabolic model projecting the board at ``(R, t)``."""
    X = board @ R.T + t
    n = np.linalg.norm(X, axis=1)
    den = X[:, 2] + n
    with np.errstate(divide="ignore", invalid="ignore"):
        u = gamma * X[:, 0] / den + center[0]
        v = gamma * X[:, 1] / den + center[1]
    err = np.hypot(u - corners[:, 0], v - corners[:, 1])
    return np.where(np.isfinite(err), err, 1e6)


def initial_estimate(
    board: np.ndarray,
    corner_sets: list[np.ndarray],
    pattern: tuple[int, int],
    center,
) -> tuple[float, list[tuple[np.ndarray, np.ndarray]]]:
    """``(gamma, poses)``: Mei and Rives' initial generalised focal and the board poses.

    Parameters
    ----------
    board : (cols * rows, 3) float64
        The board's points, m.
    corner_sets : list of (cols * rows, 2) float64
        The corners of each image, px.
    pattern : (cols, rows)
    center : (cx, cy)
        The mirror ring's centre, px.

    Raises
    ------
    ValueError
        No row or column of any image bends enough to give gamma.
    """
    cols, rows = pattern
    cands: list[float] = []
    for c in corner_sets:
        grid = c.reshape(rows, cols, 2)
        lines = [grid[j] for j in range(rows)] + [grid[:, i] for i in range(cols)]
        for line in lines:
            if len(line) >= 4:
                g2 = line_gamma(line, center)
                if g2 is not None:
                    cands.append(float(np.sqrt(g2)))
    if not cands:
        raise ValueError("calib camera: no row or column of the boards bends: cannot start gamma")
    trial = np.unique(np.quantile(cands, np.linspace(0.1, 0.9, CANDIDATES)))
    best = None
    for gamma in trial:
        poses = [pose_from_rays(board, lift_parabolic(c, gamma, center)) for c in corner_sets]
        err = np.concatenate(
            [
                _reprojection(board, c, gamma, center, R, t)
                for c, (R, t) in zip(corner_sets, poses, strict=True)
            ]
        )
        score = float(np.median(err))
        if best is None or score < best[0]:
            best = (score, float(gamma), poses)
    return best[1], best[2]


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """(3,) rotation vector of ``R`` (rad)."""
    r, _ = cv2.Rodrigues(np.asarray(R, dtype=np.float64))
    return r.reshape(3)

"""Relative pose of two views from matched bearing vectors, and its metric scale from the floor.

Works on unit bearings (any central camera: pinhole, unified sphere, OCam), so the essential
matrix lives on the sphere and rays beyond 90 degrees off the optical axis (a catadioptric image)
need no special case. A motion is ``X2 = R @ X1 + t`` (camera-2 coordinates of a point from its
camera-1 coordinates); ``E = [t]x R``.

Models:

- ``essential``: 8-point MSAC on bearings (vision only) or, given a rotation prior (the gyro),
  2-point MSAC on the translation direction with the rotation held; then Gauss-Newton on the
  rotation and the translation direction over the inliers (Huber weights, residual = angle of
  ``f2`` off the epipolar plane), which also gives the 5x5 information matrix;
- ``rotation``: the baseline is too small to see: the rotation fitted to the essential inliers
  (Kabsch) explains the pairs as well by Torr's GRIC, so the motion is a pure rotation (``t = 0``);
- ``none``: too few matches or inliers.

Scale (:func:`floor_scale`): floor points lie below the horizon at a known depth along their ray
once the camera's height and the down direction are known (``depth = h / (down . f1)``); each
matched point below the horizon votes for the scale of the unit translation that makes it sit on
the floor. Floor points all vote for one value, while walls, furniture and people each vote for
another (nearer than the floor, so larger), so the largest consensus in log-scale is the floor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipeline.geometry import cross, exp_so3, log_so3, skew
from pipeline.kernels.relpose import (
    _essential_residuals,
    _kabsch,
    _ransac_essential,
    _ransac_translation,
    _refine_essential,
)
from pipeline.tunables import check_ranges, tunable


@dataclass(frozen=True)
class RelPoseConfig:
    """Tunables of :func:`relative_pose` (angles in rad; the odometry sets them from pixels).

    Attributes
    ----------
    threshold
        Inlier threshold on the weighted residuals: rad with unit weights, pixels with weights
        in pixels per radian (the odometry's).
    iterations
        Cap of RANSAC iterations (8-point hypotheses; the 2-point translation uses as many).
    confidence
        Probability of having drawn one all-inlier sample before the adaptive stop.
    min_inliers
        Fewer inliers than this: model ``none``.
    refine_iterations
        Gauss-Newton iterations of the refinement.
    seed
        Seed of the RANSAC sampling (reproducible runs).
    """

    threshold: float = 0.01
    iterations: int = 300
    confidence: float = 0.999
    min_inliers: int = 12
    refine_iterations: int = 5
    seed: int = 0


@dataclass(frozen=True)
class RelPose:
    """A relative motion ``X2 = R @ X1 + t`` (``t`` unit, or zero for ``rotation``/``none``).

    Attributes
    ----------
    model
        ``essential``, ``rotation`` or ``none``.
    R
        (3, 3) float64.
    t
        (3,) float64, unit for ``essential``.
    inliers
        (N,) bool over the input pairs.
    information
        (5, 5) float64 information (inverse covariance) of the left rotation perturbation
        ``R <- exp(d) R`` (first 3) and the translation direction in :attr:`t_basis` (last 2);
        ``rotation`` models fill the first 3x3 only. Zero for ``none``.
    t_basis
        (3, 2) float64 orthonormal basis of the tangent plane of ``t``.
    sigma
        Robust spread of the inlier residuals, rad.
    parallax
        Median inlier parallax after de-rotation (residual unit).
    """

    model: str
    R: np.ndarray
    t: np.ndarray
    inliers: np.ndarray
    information: np.ndarray
    t_basis: np.ndarray
    sigma: float
    parallax: float

    @property
    def n_inliers(self) -> int:
        return int(np.count_nonzero(self.inliers))


def _check_bearings(f1: np.ndarray, f2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    f1 = np.ascontiguousarray(f1, dtype=np.float64)
    f2 = np.ascontiguousarray(f2, dtype=np.float64)
    if f1.ndim != 2 or f1.shape[1] != 3 or f1.shape != f2.shape:
        raise ValueError(f"bearings must be two (N, 3) arrays, got {f1.shape} and {f2.shape}")
    if not (np.all(np.isfinite(f1)) and np.all(np.isfinite(f2))):
        raise ValueError("bearings must be finite (drop the NaN rows of unliftable pixels first)")
    return f1, f2


def tangent_basis(t: np.ndarray) -> np.ndarray:
    """(3, 2) orthonormal basis of the plane orthogonal to unit ``t``."""
    a = np.array([1.0, 0.0, 0.0]) if abs(t[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    b1 = cross(t, a)
    b1 /= np.linalg.norm(b1)
    return np.stack([b1, cross(t, b1)], axis=1)


def triangulate_depths(
    f1: np.ndarray, f2: np.ndarray, R: np.ndarray, t: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Depths ``(l1, l2)`` (N,) along ``f1`` and ``f2`` with ``l2 f2 ~ l1 R f1 + t`` (least
    squares of the two rays, midpoint method), in the unit of ``t``."""
    g = f1 @ R.T
    gf = np.einsum("ij,ij->i", g, f2)
    tg = g @ t
    tf = f2 @ t
    den = 1.0 - gf * gf
    den = np.where(np.abs(den) < 1e-12, np.nan, den)
    # normal equations of min |l1 g + t - l2 f|^2
    l1 = (gf * tf - tg) / den
    l2 = (tf - gf * tg) / den
    return l1, l2


def decompose_essential(
    E: np.ndarray, f1: np.ndarray, f2: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The ``(R, t)`` of the four factorisations of ``E`` that puts most pairs in front of both
    cameras (cheirality)."""
    U, _, Vt = np.linalg.svd(E)
    if np.linalg.det(U) < 0:
        U = -U
    if np.linalg.det(Vt) < 0:
        Vt = -Vt
    W = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    best, best_n = None, -1
    for R in (U @ W @ Vt, U @ W.T @ Vt):
        for t in (U[:, 2], -U[:, 2]):
            n = count_in_front(f1, f2, R, t)
            if n > best_n:
                best, best_n = (R, t.copy()), n
    return best


def count_in_front(f1: np.ndarray, f2: np.ndarray, R: np.ndarray, t: np.ndarray) -> int:
    """Pairs whose triangulated point lies in front of both views (positive depths)."""
    l1, l2 = triangulate_depths(f1, f2, R, t)
    return int(np.count_nonzero((l1 > 0) & (l2 > 0)))


def refine_essential(
    f1: np.ndarray,
    f2: np.ndarray,
    w: np.ndarray,
    R: np.ndarray,
    t: np.ndarray,
    config: RelPoseConfig,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """Gauss-Newton on ``(R, t/|t|)`` over inlier pairs ``f1, f2`` (N, 3) with weights ``w``.

    Residual: ``w f2 . (t x R f1) / |t x R f1|``, the sine of the angle of ``f2`` off the
    epipolar plane, weighted; Huber weights at the RANSAC threshold; the normal equations
    solved by Cholesky (numba kernel :func:`pipeline.kernels.relpose._refine_essential`, every
    iteration without the GIL).

    Returns
    -------
    R (3, 3), t (3,) unit, information (5, 5) (1/rad^2), t_basis (3, 2), sigma (residual unit)
    """
    f1, f2 = _check_bearings(f1, f2)
    w = np.ascontiguousarray(w, dtype=np.float64)
    if w.shape != (len(f1),):
        raise ValueError(f"weights must have shape ({len(f1)},), got {w.shape}")
    R_out, t_out = np.empty((3, 3)), np.empty(3)
    info, B = np.empty((5, 5)), np.empty((3, 2))
    sigma = _refine_essential(
        f1,
        f2,
        w,
        np.ascontiguousarray(R, dtype=np.float64),
        np.ascontiguousarray(t, dtype=np.float64),
        float(config.threshold),
        int(config.refine_iterations),
        R_out,
        t_out,
        info,
        B,
    )
    return R_out, t_out, info, B, float(sigma)


def refine_rotation(
    f1: np.ndarray, f2: np.ndarray, w: np.ndarray, R: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float]:
    """Closed-form rotation of inlier pairs (Kabsch, then again without the pairs beyond 3
    median residuals: one stray pair moves a least-squares rotation by its error / N) and its
    3x3 information (1/rad^2) for residuals weighted by ``w``; ``R`` is only the fallback for
    fewer than 2 pairs.

    Returns ``(R, information, sigma)`` (sigma per coordinate, in the weighted unit)."""
    if len(f1) < 2:
        return R, np.zeros((3, 3)), math.inf
    idx = np.arange(len(f1), dtype=np.int64)
    for _ in range(2):
        R = _kabsch(f1, f2, idx, len(idx))
        r = np.linalg.norm(cross(f2, f1 @ R.T), axis=1) * w
        keep = np.flatnonzero(r <= 3.0 * np.median(r) + 1e-12)
        if len(keep) < 2 or len(keep) == len(idx):
            break
        idx = keep.astype(np.int64)
    g = f1[idx] @ R.T
    ww = w[idx] ** 2
    r = np.linalg.norm(cross(f2[idx], g), axis=1) * w[idx]
    # a 2-D residual: its per-coordinate sigma from the Rayleigh median (1.1774 sigma)
    sigma = max(float(np.median(r)) / 1.1774, 1e-9)
    # d(f2 x exp(d) g)/dd ~ -[f]x[g]x, whose J'J is I - g g' for f ~ g
    H = np.sum(ww) * np.eye(3) - (g * ww[:, None]).T @ g
    return R, H / sigma**2, sigma


def gric(residuals: np.ndarray, sigma: float, d: int, k: int, r: int = 4) -> float:
    """Torr's geometric robust information criterion of a model of manifold dimension ``d`` and
    ``k`` parameters on ``r``-dimensional data (two image points: r = 4), residuals in the unit
    of ``sigma``; the lower, the better."""
    n = len(residuals)
    e2 = (residuals / sigma) ** 2
    return float(np.sum(np.minimum(e2, 2.0 * (r - d))) + math.log(r) * d * n + math.log(r * n) * k)


def relative_pose(
    f1: np.ndarray,
    f2: np.ndarray,
    config: RelPoseConfig | None = None,
    R_prior: np.ndarray | None = None,
    weights: np.ndarray | None = None,
) -> RelPose:
    """Robust relative pose of matched bearings.

    Parameters
    ----------
    f1, f2
        (N, 3) float64 unit bearings of the matched points in views 1 and 2 (finite).
    config
        Tunables (defaults: :class:`RelPoseConfig`).
    R_prior
        (3, 3) rotation prior (the integrated gyro): RANSAC then draws only the translation
        direction (2 points instead of 8). The returned rotation is vision's own (refined);
        fusing it with the prior is the caller's (it knows the prior's covariance).
    weights
        (N,) residual weights, e.g. pixels per radian at each point (then the thresholds are in
        pixels); None: 1 (thresholds in radians).

    Returns
    -------
    RelPose
        The model is chosen by GRIC (Torr 1998) between the refined essential matrix and the
        rotation fitted to its inliers: a rotation wins when it explains the pairs as well,
        since its two fewer degrees of freedom per pair cost less (a pure rotation, or a
        baseline too small to see).
    """
    cfg = config or RelPoseConfig()
    f1, f2 = _check_bearings(f1, f2)
    n = len(f1)
    w = np.ones(n) if weights is None else np.ascontiguousarray(weights, dtype=np.float64)
    if w.shape != (n,) or not np.all(np.isfinite(w) & (w > 0)):
        raise ValueError(f"weights must be {n} positive finite numbers")
    none = RelPose(
        "none",
        np.eye(3) if R_prior is None else np.asarray(R_prior, dtype=np.float64),
        np.zeros(3),
        np.zeros(n, dtype=bool),
        np.zeros((5, 5)),
        np.zeros((3, 2)),
        math.inf,
        0.0,
    )
    if n < max(cfg.min_inliers, 8):
        return none
    if R_prior is None:
        E, inl = _ransac_essential(
            f1, f2, w, cfg.threshold, cfg.iterations, cfg.confidence, cfg.seed
        )
        if np.count_nonzero(inl) < cfg.min_inliers:
            return none
        R, t = decompose_essential(E, f1[inl], f2[inl])
    else:
        R = np.ascontiguousarray(R_prior, dtype=np.float64)
        t, inl = _ransac_translation(
            f1, f2, w, R, cfg.threshold, cfg.iterations, cfg.confidence, cfg.seed
        )
        if np.count_nonzero(inl) < cfg.min_inliers:
            return none
        if count_in_front(f1[inl], f2[inl], R, -t) > count_in_front(f1[inl], f2[inl], R, t):
            t = -t
    R, t, info, B, sigma = refine_essential(f1[inl], f2[inl], w[inl], R, t, cfg)
    res_e = np.empty(n)
    _essential_residuals(f1, f2, w, np.ascontiguousarray(skew(t) @ R), res_e)
    inl_e = res_e < cfg.threshold
    if np.count_nonzero(inl_e) >= cfg.min_inliers:
        inl = inl_e
    # the rotation-only alternative, fitted to the same inliers
    R_rot, info_rot, sigma_rot = refine_rotation(f1[inl], f2[inl], w[inl], R)
    res_r = np.linalg.norm(cross(f2, f1 @ R_rot.T), axis=1) * w
    parallax = float(np.median(res_r[inl]))
    s = max(1.4826 * float(np.median(res_e[inl])), 1e-9)
    # compared on the essential inliers: the outliers of both models would only add the same
    # cap per pair for the two, weighted against the rotation by its larger cap
    if gric(res_r[inl], s, 2, 3) < gric(res_e[inl], s, 3, 5):
        inl_r = res_r < cfg.threshold
        if np.count_nonzero(inl_r) < cfg.min_inliers:
            return none
        R_rot, info_rot, sigma_rot = refine_rotation(f1[inl_r], f2[inl_r], w[inl_r], R_rot)
        info_r = np.zeros((5, 5))
        info_r[:3, :3] = info_rot
        return RelPose(
            "rotation", R_rot, np.zeros(3), inl_r, info_r, np.zeros((3, 2)), sigma_rot, parallax
        )
    return RelPose("essential", R, t, inl, info, B, sigma, parallax)


def fuse_rotation_prior(
    pose: RelPose, R_prior: np.ndarray, cov_prior: np.ndarray, information_scale: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Combine vision's pose with a rotation prior of covariance ``cov_prior`` (3, 3) (left
    perturbation, rad^2): one Gauss-Newton step of ``|x|_H^2 + |x_rot - d_prior|_P^2`` around
    vision's estimate (``d_prior = log(R_prior R_vision')``), ``H`` vision's information
    times ``information_scale`` (below 1 where it is known to be overconfident).

    Returns
    -------
    R (3, 3), t (3,) (unit, or zero for a rotation-only pose)
    """
    d = log_so3(R_prior @ pose.R.T)
    P_inv = np.linalg.inv(cov_prior)
    if pose.model == "rotation":
        H = pose.information[:3, :3] * information_scale
        x = np.linalg.solve(H + P_inv, P_inv @ d)
        return exp_so3(x) @ pose.R, pose.t
    H = pose.information * information_scale
    H[:3, :3] += P_inv
    rhs = np.zeros(5)
    rhs[:3] = P_inv @ d
    x = np.linalg.solve(H, rhs)
    t = pose.t + pose.t_basis @ x[3:]
    return exp_so3(x[:3]) @ pose.R, t / np.linalg.norm(t)


def condition_on_rotation(pose: RelPose, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vision's pose with its rotation replaced by ``R`` (3, 3) (a trusted one, e.g. the gyro's
    when vision's failed the test against it): the translation direction moves as vision's
    information couples it to the rotation (the limit of :func:`fuse_rotation_prior` for a
    prior of zero covariance: ``x_t = -H_tt^-1 H_tr d``).

    Returns
    -------
    R (3, 3), t (3,) (unit, or zero for a rotation-only or ``none`` pose)
    """
    R = np.asarray(R, dtype=np.float64)
    if pose.model != "essential":
        return R, pose.t
    d = log_so3(R @ pose.R.T)
    H = pose.information
    try:
        x_t = -np.linalg.solve(H[3:, 3:], H[3:, :3] @ d)
    except np.linalg.LinAlgError:
        return R, pose.t
    t = pose.t + pose.t_basis @ x_t
    return R, t / np.linalg.norm(t)


@dataclass(frozen=True)
class FloorConfig:
    """Tunables of the floor scale (:func:`floor_votes`, :func:`lowest_consensus`; the
    odometry's ``[odometry.floor]``); chosen on the simulator's walks (a 1.75 m camera, 10 fps).

    Attributes
    ----------
    min_depression
        Rays less than this below the horizon are not floor candidates, rad (5 deg: nearer the
        horizon a degree of tilt error moves the floor point by metres).
    max_depression
        Rays more than this below the horizon are not candidates, rad (80 deg: right under the
        wearer is the wearer's own body; lower it if the body or a cane shows in the image).
    min_lever
        A point votes only if the translation of the pair's median vote moves it by at least
        this much, in the unit of the weights (pixels for the odometry; 1.5 px): its vote's
        relative error is its matching error divided by this lever.
    tolerance
        Half-width of the consensus window of the votes, in log-scale (0.25: +-25 %, about the
        spread of true floor points' votes at a one-frame baseline in simulated walks).
    min_points
        Fewer votes in the consensus: no scale (5).
    share
        The floor's window must hold this share (0..1) of the most populated window's votes
        (0.5: a few stray low votes do not make a floor).
    window_s
        The odometry pools the speed votes of this many seconds (1.5 s: the floor points of one
        frame pair are a handful; a walker's speed changes slowly).
    """

    min_depression: float = tunable(math.radians(5.0), ge=0, lt=math.pi / 2)
    max_depression: float = tunable(math.radians(80.0), gt=0, le=math.pi / 2)
    min_lever: float = tunable(1.5, ge=0)
    tolerance: float = tunable(0.25, gt=0)
    min_points: int = tunable(5, ge=1)
    share: float = tunable(0.5, ge=0, le=1)
    window_s: float = tunable(1.5, gt=0)

    def __post_init__(self) -> None:
        check_ranges(self)
        if not self.min_depression < self.max_depression:
            raise ValueError(
                f"min_depression = {self.min_depression}: expected < max_depression "
                f"({self.max_depression})"
            )


@dataclass(frozen=True)
class FloorScale:
    """Scale of the unit translation from floor points.

    Attributes
    ----------
    scale
        Metric length of the translation (the unit of the camera height), or NaN if not found.
    floor
        (N,) bool: the pairs taken as floor points.
    candidates
        Number of pairs that voted.
    """

    scale: float
    floor: np.ndarray
    candidates: int


@dataclass(frozen=True)
class FloorVotes:
    """What each pair below the horizon says the translation's length is, if it is floor.

    Attributes
    ----------
    index
        (M,) int64 indices of the voting pairs.
    scale
        (M,) float64 their votes (> 0).
    lever
        (M,) float64 pixels (weight unit) the translation of the pair's median vote moves each
        point by.
    a, b
        (M, 3) float64 ``f2 x R X`` and ``f2 x t`` (the least-squares terms).
    """

    index: np.ndarray
    scale: np.ndarray
    lever: np.ndarray
    a: np.ndarray
    b: np.ndarray


def floor_votes(
    f1: np.ndarray,
    f2: np.ndarray,
    R: np.ndarray,
    t: np.ndarray,
    down1: np.ndarray,
    height: float,
    config: FloorConfig | None = None,
    weights: np.ndarray | None = None,
) -> FloorVotes:
    """Votes for the length of ``t`` (unit) from the pairs below the horizon.

    Each candidate ``i`` (a ray between ``min_depression`` and ``max_depression`` below the
    horizon) has the floor point ``X_i = height / (down1 . f1_i) f1_i``; its vote is the ``s``
    that minimises ``|f2_i x (R X_i + s t)|``: ``s_i = -(a_i . b_i) / |b_i|^2`` with
    ``a_i = f2_i x R X_i``, ``b_i = f2_i x t``. Votes that are not positive, or whose lever (at
    the pair's median positive vote) is under ``min_lever``, are dropped.

    Parameters
    ----------
    f1, f2
        (N, 3) float64 inlier bearings in views 1 and 2.
    R, t
        The motion ``X2 = R X1 + s t`` (``t`` unit).
    down1
        (3,) unit down direction (gravity) in camera 1.
    height
        Camera height above the floor (the votes come out in its unit).
    config
        Tunables.
    weights
        (N,) pixels per radian at each pair (the lever is then in pixels); None: 1.
    """
    cfg = config or FloorConfig()
    n = len(f1)
    w = np.ones(n) if weights is None else np.asarray(weights, dtype=np.float64)
    empty = FloorVotes(
        np.zeros(0, np.int64), np.zeros(0), np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3))
    )
    if n == 0 or not np.any(t):
        return empty
    cos_down = f1 @ down1  # sin of the depression below the horizon
    cand = (cos_down > math.sin(cfg.min_depression)) & (cos_down < math.sin(cfg.max_depression))
    idx = np.flatnonzero(cand)
    if len(idx) == 0:
        return empty
    X = (height / cos_down[idx])[:, None] * f1[idx]
    RX = X @ R.T
    a = cross(f2[idx], RX)
    b = cross(f2[idx], t[None, :])
    bb = np.einsum("ij,ij->i", b, b)
    s = -np.einsum("ij,ij->i", a, b) / np.maximum(bb, 1e-300)
    pos = s > 0
    if not np.any(pos):
        return empty
    # each point's lever at one scale common to the pair (the median positive vote), not at
    # its own vote: a lever taken at the point's own vote keeps the votes that noise made
    # large and drops those it made small, so slow walking (small, noisy votes) came out fast
    s_ref = float(np.median(s[pos]))
    lever = w[idx] * np.sqrt(bb) * s_ref / np.linalg.norm(RX, axis=1)
    keep = pos & (lever >= cfg.min_lever)
    return FloorVotes(idx[keep], s[keep], lever[keep], a[keep], b[keep])


def lowest_consensus(
    values: np.ndarray, tolerance: float, min_points: int, share: float = 0.5
) -> np.ndarray | None:
    """The members of the lowest window of ``+-tolerance`` in log-value that holds at least
    ``min_points`` values and ``share`` as many as the most populated window.

    Nothing below the horizon is farther than the floor (walls, furniture and people are
    nearer, and vote for a larger scale), so the floor is the lowest consistent group of votes;
    the share keeps a few stray low votes from making a group. Votes are counted, not weighted
    by their lever: weighting favours the near walls, whose votes move most.

    Returns
    -------
    (M,) bool mask over ``values``, or None if no window has ``min_points``.
    """
    m = len(values)
    if m < min_points:
        return None
    order = np.argsort(values)
    ls = np.log(values[order])
    hi = np.searchsorted(ls, ls + 2.0 * tolerance, side="right")
    count = hi - np.arange(m)
    ok = (count >= min_points) & (count >= share * count.max())
    if not np.any(ok):
        return None
    k = int(np.flatnonzero(ok)[0])
    members = np.zeros(m, dtype=bool)
    members[order[k : hi[k]]] = True
    return members


def floor_scale(
    f1: np.ndarray,
    f2: np.ndarray,
    R: np.ndarray,
    t: np.ndarray,
    down1: np.ndarray,
    height: float,
    config: FloorConfig | None = None,
    weights: np.ndarray | None = None,
) -> FloorScale:
    """Length of the translation ``t`` (unit) that puts the floor ``height`` below camera 1,
    from one view pair: :func:`floor_votes`, their :func:`lowest_consensus`, then the
    least-squares ``s`` over the consensus (``sum |a_i + s b_i|^2``).
    Arguments as :func:`floor_votes`."""
    cfg = config or FloorConfig()
    n = len(f1)
    v = floor_votes(f1, f2, R, t, down1, height, cfg, weights)
    members = lowest_consensus(v.scale, cfg.tolerance, cfg.min_points, cfg.share)
    if members is None:
        return FloorScale(math.nan, np.zeros(n, dtype=bool), len(v.index))
    a, b = v.a[members], v.b[members]
    scale = float(-np.sum(np.einsum("ij,ij->i", a, b)) / np.sum(np.einsum("ij,ij->i", b, b)))
    floor = np.zeros(n, dtype=bool)
    floor[v.index[members]] = True
    return FloorScale(scale, floor, len(v.index))


def warm_up() -> None:
    """Compile (or load from the numba cache) the rotation-known translation RANSAC, the path a
    frame takes when the gyro's rotation is held (an odometry's warm-up on still frames does not
    reach it), so that the first such frame of a walk does not wait for it."""
    rng = np.random.default_rng(0)
    f1 = rng.normal(size=(16, 3))
    f1 /= np.linalg.norm(f1, axis=1, keepdims=True)
    _ransac_translation(f1, f1.copy(), np.ones(16), np.eye(3), 1e-3, 8, 0.99, 1)

"""Vanishing points of a Manhattan scene from line normals, and the lines' classes.

The LIS paper's RANSAC classification (seed 001), on the sphere: lines parallel to
a direction ``v`` have plane normals perpendicular to ``v``, so two such lines give ``v = n1 x n2``.

1. **Vertical** (VP1): hypotheses ``v = n_i x n_j`` from random pairs of lines (drawn with
   probability proportional to their pixel counts: long lines have the best normals), kept only if
   ``v`` lies within ``prior_deg`` of the vertical prior; a line votes for ``v`` with its pixel
   count if ``|v . n| < sin(tol)``, ``tol = max(inlier_deg, 2 endpoint_px / K)`` for a line of
   ``K`` pixels (moving its end points by ``endpoint_px`` sideways tilts its plane by that much:
   short lines get a wider tolerance, 4.6 degrees at 25 pixels). The most voted hypothesis is
   refined (the unit vector minimising ``sum w (v . n)^2`` over its voters) and its voters are
   re-collected. The prior is
   gravity in the camera frame when the helmet's IMU gives it (``gravity_cam``, within
   ``gravity_prior_deg``: the head tilts, the accelerometer knows by how much), else the camera's
   upright vertical (:attr:`pipeline.lines.LineSet.upright`, within ``upright_prior_deg``: wide
   enough for the head's usual pitch and roll).
2. **First horizontal** (VP2): the same on the remaining lines, hypotheses within
   ``horizon_deg`` of the plane perpendicular to the vertical.
3. **Second horizontal** (VP3): the same again, hypotheses also within ``orthogonal_deg`` of
   perpendicular to VP2 (a Manhattan world's third direction).
4. The rest are non-aligned.

Thresholds (``VanishingConfig``): ``inlier_deg`` = 2 degrees, between the Zaragoza code's
0.08 (4.6 deg, for classification of long panorama lines) and Bazin's 0.05 rad (2.9 deg), tighter
because 20-pixel lines of a 640x480 frame are also kept and a loose threshold lets clutter vote.
A VP needs ``min_votes`` pixels of support, else it is missing (NaN); a missing vertical falls back
to the prior itself (``VanishingPoints.vertical_from_prior``), so the LIS histograms can still
separate vertical lines. Signs: the vertical points along the prior; a horizontal VP has its
largest-magnitude component positive.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipeline.geometry import cross
from pipeline.lines import LineSet
from pipeline.tunables import check_ranges, tunable


@dataclass(frozen=True)
class VanishingConfig:
    """Tunables of :func:`classify_lines` (angles in degrees; ``[place.vanishing]`` of the
    configuration). Chosen on the simulator's 640x480 frames (module docstring: ``inlier_deg``
    between the Zaragoza code's and Bazin's); the priors cover a head's usual pitch and roll:
    widen ``upright_prior_deg`` for a helmet worn tilted without an IMU.
    """

    #: a line votes for v if |v . n| < sin(max(inlier_deg, tilt)), deg (2)
    inlier_deg: float = tunable(2.0, gt=0, lt=90)
    #: tilt = 2 endpoint_px / pixels rad: a short line's normal error, px (1)
    endpoint_px: float = tunable(1.0, ge=0)
    #: vertical hypotheses within this of the IMU's gravity, deg (10: the IMU knows the tilt)
    gravity_prior_deg: float = tunable(10.0, gt=0, lt=90)
    #: ... or of the upright camera vertical (no IMU), deg (25: a head's usual pitch and roll)
    upright_prior_deg: float = tunable(25.0, gt=0, lt=90)
    #: horizontal hypotheses within this of perpendicular to vertical, deg (10)
    horizon_deg: float = tunable(10.0, gt=0, lt=90)
    #: VP3 hypotheses within this of perpendicular to VP2, deg (10)
    orthogonal_deg: float = tunable(10.0, gt=0, lt=90)
    iterations: int = tunable(128, ge=1)  #: RANSAC pairs per vanishing point (128)
    #: pixels of support a vanishing point needs (40: two 20-pixel lines)
    min_votes: int = tunable(40, ge=1)
    #: two normals closer than this make no hypothesis, deg (2: their cross product is noise)
    min_pair_deg: float = tunable(2.0, ge=0, lt=90)
    seed: int = 0  #: RANSAC seed (the same lines give the same vanishing points)

    def __post_init__(self) -> None:
        check_ranges(self)


@dataclass(frozen=True)
class VanishingPoints:
    """The three Manhattan directions of a frame, camera frame, unit vectors.

    Attributes
    ----------
    vertical : (3,) float64
        VP1 (the prior itself when no pair of lines supports a vertical: see
        ``vertical_from_prior``).
    horizontal : (2, 3) float64
        VP2, VP3; NaN rows where missing.
    vertical_from_prior : bool
        True when ``vertical`` is the prior, not an estimate from lines.
    """

    vertical: np.ndarray
    horizontal: np.ndarray
    vertical_from_prior: bool = False

    def to_dict(self) -> dict:
        """``{"vertical": [x, y, z], "horizontal": [[x, y, z] | null, ...]}``."""

        def vec(v):
            return None if not np.all(np.isfinite(v)) else [float(x) for x in v]

        return {"vertical": vec(self.vertical), "horizontal": [vec(h) for h in self.horizontal]}


#: line labels of :func:`classify_lines`
NONE, VERTICAL, HORIZONTAL_1, HORIZONTAL_2 = 0, 1, 2, 3
LABEL_NAMES = ("none", "vertical", "horizontal", "horizontal")


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _refine(normals: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Unit v minimising sum w (v . n)^2."""
    M = (normals * w[:, None]).T @ normals
    vals, vecs = np.linalg.eigh(M)
    return vecs[:, 0]


def _ransac_vp(
    normals: np.ndarray,
    weights: np.ndarray,
    pool: np.ndarray,
    accept,
    cfg: VanishingConfig,
    rng: np.random.Generator,
) -> tuple[np.ndarray | None, np.ndarray]:
    """Best direction from pairs of lines in ``pool``; returns (v or None, voters mask (L,))."""
    L = normals.shape[0]
    none = np.zeros(L, bool)
    if pool.size < 2:
        return None, none
    p = weights[pool] / weights[pool].sum()
    pairs = rng.choice(pool, size=(cfg.iterations, 2), p=p)
    H = cross(normals[pairs[:, 0]], normals[pairs[:, 1]])
    ln = np.linalg.norm(H, axis=1)
    ok = ln > math.sin(math.radians(cfg.min_pair_deg))
    H = H[ok] / ln[ok, None]
    if H.shape[0] == 0:
        return None, none
    H = H[accept(H)]
    if H.shape[0] == 0:
        return None, none
    sin_in = _tolerances(weights, cfg)
    in_pool = np.zeros(L, bool)
    in_pool[pool] = True
    votes = (np.abs(H @ normals.T) < sin_in[None, :]) & in_pool[None, :]
    score = votes.astype(np.float64) @ weights
    best = int(np.argmax(score))
    if score[best] < cfg.min_votes:
        return None, none
    v = H[best]
    for rnd in range(2):  # refine, re-collect the voters
        voters = votes[best] if rnd == 0 else (np.abs(normals @ v) < sin_in) & in_pool
        if voters.sum() < 2:
            break
        v_new = _refine(normals[voters], weights[voters])
        if not accept(v_new[None, :])[0]:
            break
        v = v_new
    voters = (np.abs(normals @ v) < sin_in) & in_pool
    if weights[voters].sum() < cfg.min_votes:
        return None, none
    return v, voters


def _tolerances(lengths: np.ndarray, cfg: VanishingConfig) -> np.ndarray:
    """Per-line ``sin(tol)`` (module docstring)."""
    tilt = 2.0 * cfg.endpoint_px / np.maximum(lengths, 1.0)
    return np.sin(np.maximum(math.radians(cfg.inlier_deg), np.minimum(tilt, 0.5)))


def _sign_largest_positive(v: np.ndarray) -> np.ndarray:
    return v if v[np.argmax(np.abs(v))] >= 0 else -v


def classify_lines(
    lines: LineSet, gravity_cam=None, config: VanishingConfig = VanishingConfig()
) -> tuple[VanishingPoints, np.ndarray]:
    """Vanishing points and a class for every line (see the module docstring).

    Parameters
    ----------
    lines
        From :func:`pipeline.lines.extract_lines`.
    gravity_cam : (3,) float, optional
        The vertical in the camera frame (e.g. the IMU's gravity turned by the extrinsics); either
        sign. None: the camera's upright vertical ``lines.upright``.
    config
        Thresholds.

    Returns
    -------
    vps : VanishingPoints
    labels : (L,) int8
        0 none, 1 vertical, 2 first horizontal, 3 second horizontal.

    Raises
    ------
    ValueError
        ``gravity_cam`` is not a finite non-zero 3-vector.
    """
    if gravity_cam is None:
        prior = _unit(np.asarray(lines.upright, dtype=np.float64))
        prior_deg = config.upright_prior_deg
    else:
        g = np.asarray(gravity_cam, dtype=np.float64).reshape(-1)
        if g.shape != (3,) or not np.all(np.isfinite(g)) or np.linalg.norm(g) < 1e-9:
            raise ValueError(f"gravity_cam: expected a finite non-zero (3,) vector, got {g}")
        prior = _unit(g)
        prior_deg = config.gravity_prior_deg
    L = len(lines)
    labels = np.zeros(L, np.int8)
    nan3 = np.full(3, np.nan)
    if L == 0:
        return VanishingPoints(prior.copy(), np.full((2, 3), np.nan), True), labels
    rng = np.random.default_rng(config.seed)
    N = lines.normals
    w = lines.lengths.astype(np.float64)
    cos_prior = math.cos(math.radians(prior_deg))
    all_lines = np.arange(L)

    v1, vert = _ransac_vp(N, w, all_lines, lambda H: np.abs(H @ prior) > cos_prior, config, rng)
    from_prior = v1 is None
    if from_prior:
        v1 = prior.copy()
        vert = np.abs(N @ v1) < _tolerances(w, config)
    if v1 @ prior < 0:
        v1 = -v1
    labels[vert] = VERTICAL

    sin_h = math.sin(math.radians(config.horizon_deg))
    rest = np.flatnonzero(labels == NONE)
    v2, h1 = _ransac_vp(N, w, rest, lambda H: np.abs(H @ v1) < sin_h, config, rng)
    v3 = None
    if v2 is not None:
        v2 = _sign_largest_positive(v2)
        labels[h1] = HORIZONTAL_1
        sin_o = math.sin(math.radians(config.orthogonal_deg))
        rest = np.flatnonzero(labels == NONE)
        v3, h2 = _ransac_vp(
            N,
            w,
            rest,
            lambda H: (np.abs(H @ v1) < sin_h) & (np.abs(H @ v2) < sin_o),
            config,
            rng,
        )
        if v3 is not None:
            v3 = _sign_largest_positive(v3)
            labels[h2] = HORIZONTAL_2
    horizontal = np.stack([v2 if v2 is not None else nan3, v3 if v3 is not None else nan3])
    return VanishingPoints(v1, horizontal, from_prior), labels


__all__ = [
    "HORIZONTAL_1",
    "HORIZONTAL_2",
    "LABEL_NAMES",
    "NONE",
    "VERTICAL",
    "VanishingConfig",
    "VanishingPoints",
    "classify_lines",
]

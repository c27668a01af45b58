"""Proximity-weighted MI/CC matching of interest points between two close frames (seed 000).

The method of the proximity-weighted matching paper (seed 000: Harris points, 9x9 windows compared
by MI or CC, a proximity criterion, a reverse check and a second chance), with the choices the
paper leaves open:

- **Windows**: ``window`` x ``window`` (9x9 = 81 samples) gray levels around each whole-pixel point.
- **MI**: each window is quantised on its own range, ``(g - min) * bins // (max - min + 1)``,
  into ``bins`` labels (default 8: 4 and 6 were no better on simulated pairs; 16 would give 256
  joint cells for 81 samples, mostly empty, and 4x the pair cost; min-max per window keeps
  low-contrast walls informative and MI is invariant to the remap anyway).
  ``MI = H(X) + H(Y) - H(X, Y)`` in nats from the counts.
- **CC**: Pearson's correlation of the 81 gray levels; a flat window has CC 0 with anything.
- **Proximity**: ``criterion = similarity / sqrt(max(d, d_min))`` with ``d`` the pixel distance
  from P (or from where the gyro predicts P: ``predicted``) to Q. ``d_min = 1`` px is the guard for
  d = 0: whole-pixel points cannot tell 0 from 1 px, so both get weight 1.
- **Threshold**: on the *similarity* of the best candidate, not on the criterion, so that it
  means "these windows look alike" with and without proximity. For MI it is on the normalised
  MI, ``MI / sqrt(H(X) H(Y))`` in [0, 1]: an absolute MI threshold can never be met by a
  low-entropy window (a two-level edge corner has MI <= log 2 even with a perfect copy), so it
  would reject the corners richest in geometry. Defaults (:data:`DEFAULT_THRESHOLD`, for the
  points of the default, Gaussian Harris detector): NMI 0.25, CC 0.5. For the points of the box
  Harris detector (``HarrisConfig(integration="box")``, :data:`BOX_THRESHOLD`): NMI 0.3 (chosen
  on 6 simulated pairs per cell of buildings 1 and 3, NMI 0.15-0.5 tried, after absolute MI
  0.3-1.2 nats on building 0), CC 0.6 (0.4-0.9 tried on building 0, 0.5-0.7 confirmed on
  building 1); the Gaussian detector's points are found again more often, so a point has a
  correspondent more often and the bar is lower. Each value was best or within 0.03 of best
  for perspective and catadioptric images, with and without noise, so one threshold per
  measure serves both image types.
  ``scores`` stay the plain MI (nats) / CC.
- **Reverse check**: the candidate Q's own best point in frame 1 by the same criterion must be P.
- **Second chance**: only when the reverse check fails (not when the best is below threshold).
  The confidence of P is ``(c1 - c2) / c1`` with c1, c2 P's best and runner-up criterion values.
  A *low* confidence (a tie or near-tie, below ``confidence_gate``) means the runner-up R is as
  plausible as Q: then R gets its reverse check (and the threshold) and P-R is kept if R's best is
  P. A confident P whose reverse check failed has no correspondent. Gate 0.05: on simulated
  pairs the second chance changed the good correspondence rate by +0.1 to -0.7 points (gates
  0.05-0.4 tried, 0.05 the least harmful); it is kept on as the paper's method, and
  ``omnihelm eval matching`` reports the rate without it beside.
- **Radius gate** (optional, off by default): pairs farther than ``radius`` px from P (or its
  prediction) are never candidates; a hard gate, unlike the paper's soft proximity, and cheaper.

Rotation-compensated proximity (ours): :func:`predict_points` lifts P with the camera model,
rotates it by the gyro's rotation between the frames and projects it; d is then measured from
there, so a quick head turn does not push the true correspondent far from "the same pixel".
"""

from __future__ import annotations

import math
import typing
from dataclasses import dataclass
from typing import Literal

import numpy as np

from pipeline.kernels import matching as _k
from pipeline.tunables import check_ranges, tunable

Measure = Literal["mi", "cc"]
MEASURES: tuple[str, ...] = typing.get_args(Measure)
#: default thresholds (normalised MI, CC), for the points of the default Gaussian Harris
#: detector (:class:`pipeline.features.HarrisConfig`): its points are found again more often, so
#: fewer have no correspondent and a lower bar pays (NMI 0.15-0.3 and CC 0.4-0.6 scanned, 8
#: pairs a cell, buildings 0 and 1: NMI 0.25 within 2 points of the best of each cell, CC 0.5
#: within 0.5 without noise and 1.7-3.1 below CC 0.4 with sigma 25; the box detector's 0.3 / 0.6
#: lose 5.6-8 (MI) and 3.7-4.5 (CC) points with sigma 25)
DEFAULT_THRESHOLD = {"mi": 0.25, "cc": 0.5}
#: thresholds for the points of the box Harris detector (``HarrisConfig(integration="box")``),
#: set with ``omnihelm eval matching``
BOX_THRESHOLD = {"mi": 0.3, "cc": 0.6}


@dataclass(frozen=True)
class MatchConfig:
    """Every tunable of the matcher (the odometry's: the ``[matching]`` section). The defaults
    are the seed's (MI with proximity, 9x9 windows, 8 bins) checked with ``omnihelm eval
    matching`` on the simulator's frames; the odometry's own threshold is
    :data:`BOX_THRESHOLD` (its detector's).

    Attributes
    ----------
    measure
        ``"mi"`` (mutual information) or ``"cc"`` (correlation coefficient).
    proximity
        Divide the similarity by ``sqrt(d)`` (MID / CCD); False: the plain similarity.
    threshold
        Minimum similarity of a candidate (normalised MI 0..1, CC -1..1); None:
        :data:`DEFAULT_THRESHOLD` of the measure. Set it with the measure and the detector.
    bins
        Gray-level labels per window for MI (2..16; 8: the seed's, 81 pixels per window).
    second_chance
        Try the runner-up when the reverse check fails and the confidence is low.
    confidence_gate
        The runner-up is tried only when ``(c1 - c2) / c1 < confidence_gate`` (0..1; 0.05).
    radius
        Hard search radius, px (None: no gate; the odometry sets it per frame from its
        ``search_radius_deg``, in this camera's pixels).
    d_min
        Guard of the proximity distance, px (d below it counts as d_min; 1 px: a point found
        where predicted is not infinitely favoured).
    parallel
        Spread the pair loop of an ungated search over the cores (numba threads). Off by
        default: on the helmet each frame's matching gets one core, a 400 x 400 search is
        about 10 ms of one thread, too little to pay the hand-off, and on a busy machine a
        parallel kernel waits for its slowest thread (the bench of ``omnihelm eval matching
        --bench`` reports both). A search with the radius gate always runs on one thread.
    window
        Side of the square window, px (odd; 9: the paper's 9x9).
    """

    measure: Measure = "mi"
    proximity: bool = True
    threshold: float | None = tunable(None, ge=-1, le=1)
    bins: int = tunable(8, ge=2, le=16)
    second_chance: bool = True
    confidence_gate: float = tunable(0.05, ge=0, le=1)
    radius: float | None = tunable(None, gt=0)
    d_min: float = tunable(1.0, gt=0)
    window: int = tunable(9, ge=1, odd=True)
    parallel: bool = False

    def __post_init__(self) -> None:
        check_ranges(self)
        if self.measure not in MEASURES:
            raise ValueError(f"measure must be one of {', '.join(MEASURES)}, got {self.measure!r}")

    @property
    def similarity_threshold(self) -> float:
        """The threshold in use (``threshold`` or the measure's default)."""
        return DEFAULT_THRESHOLD[self.measure] if self.threshold is None else float(self.threshold)


@dataclass(frozen=True)
class Windows:
    """What the matcher needs of one frame's points, computed once per frame.

    Attributes
    ----------
    points : (N, 2) float64
        ``[u, v]`` whole pixels.
    labels : (N, window^2) uint8 or None
        Quantised windows (MI).
    masks : (N, bins, words) uint64 or None
        Bit masks of the samples of each present label, packed first (MI;
        :func:`pipeline.kernels.matching._label_masks`).
    n_used : (N,) int64 or None
        Number of labels present in each window (MI).
    entropy : (N,) float64 or None
        Marginal entropy of each window, nats (MI).
    normalized : (N, window^2) float64 or None
        Zero-mean unit-norm windows (CC).
    """

    points: np.ndarray
    labels: np.ndarray | None = None
    masks: np.ndarray | None = None
    n_used: np.ndarray | None = None
    entropy: np.ndarray | None = None
    normalized: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.points.shape[0])


@dataclass(frozen=True)
class MatchResult:
    """Correspondences between the points of two frames.

    Attributes
    ----------
    pairs : (M, 2) int64
        ``[i, j]``: point i of frame 1 corresponds to point j of frame 2; each i and each j at
        most once.
    scores : (M,) float64
        Similarity of each pair (MI nats or CC).
    criterion : (M,) float64
        The criterion that chose it (the score, divided by sqrt(d) with proximity).
    second_chance : (M,) bool
        True where the pair came from the second chance.
    n1, n2 : int
        Number of points in frame 1 and frame 2.
    """

    pairs: np.ndarray
    scores: np.ndarray
    criterion: np.ndarray
    second_chance: np.ndarray
    n1: int = 0
    n2: int = 0

    def assignment(self) -> np.ndarray:
        """(n1,) int64: the j of each point of frame 1, -1 where it has none."""
        out = np.full(self.n1, -1, dtype=np.int64)
        out[self.pairs[:, 0]] = self.pairs[:, 1]
        return out


def _check_image(image: np.ndarray, name: str) -> np.ndarray:
    if not isinstance(image, np.ndarray) or image.ndim != 2 or image.dtype != np.uint8:
        raise ValueError(f"{name} must be a 2-D uint8 array (a gray image)")
    return np.ascontiguousarray(image)


def _check_points(points: np.ndarray, shape: tuple[int, int], half: int, name: str) -> np.ndarray:
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"{name} must have shape (N, 2), got {pts.shape}")
    if not np.isfinite(pts).all():
        raise ValueError(f"{name} must be finite pixel positions")
    pts = np.round(pts)
    h, w = shape
    u, v = pts[:, 0], pts[:, 1]
    inside = (u >= half) & (u <= w - 1 - half) & (v >= half) & (v <= h - 1 - half)
    if not inside.all():
        bad = int(np.flatnonzero(~inside)[0])
        raise ValueError(
            f"{name}[{bad}] = {pts[bad].tolist()}: its {2 * half + 1}x{2 * half + 1} window "
            f"must lie inside the {w}x{h} image"
        )
    return np.ascontiguousarray(pts)


class Matcher:
    """The matcher of :mod:`pipeline.matching`: stateless apart from its configuration.

    Parameters
    ----------
    config
        Tunables (:class:`MatchConfig`).
    """

    def __init__(self, config: MatchConfig = MatchConfig()) -> None:
        self.config = config

    def __repr__(self) -> str:
        return f"Matcher({self.config!r})"

    def describe(self, image: np.ndarray, points: np.ndarray) -> Windows:
        """The per-point part of the work for one frame (reusable when this frame is matched
        again, e.g. as frame 1 of the next pair).

        Parameters
        ----------
        image : (H, W) uint8
        points : (N, 2) float64
            ``[u, v]``, rounded to whole pixels; every window must lie inside the image.

        Raises
        ------
        ValueError
            Not a gray uint8 image, points not (N, 2) or a window out of the image.
        """
        cfg = self.config
        half = cfg.window // 2
        img = _check_image(image, "image")
        pts = _check_points(points, img.shape, half, "points")
        ipts = pts.astype(np.int64)
        m = cfg.window * cfg.window
        if cfg.measure == "mi":
            labels = np.empty((len(pts), m), dtype=np.uint8)
            entropy = np.empty(len(pts), dtype=np.float64)
            _k._quantize_windows(img, ipts, half, cfg.bins, labels, entropy)
            masks = np.empty((len(pts), cfg.bins, (m + 63) // 64), dtype=np.uint64)
            n_used = np.empty(len(pts), dtype=np.int64)
            _k._label_masks(labels, cfg.bins, masks, n_used)
            return Windows(pts, labels, masks, n_used, entropy)
        normalized = np.empty((len(pts), m), dtype=np.float64)
        _k._normalize_windows(img, ipts, half, normalized)
        return Windows(pts, normalized=normalized)

    def similarity(self, w1: Windows, w2: Windows, reference: np.ndarray | None = None):
        """The similarity matrix (N1, N2) float64 of two frames' windows; pairs outside the
        radius gate (measured from ``reference``, default the points of frame 1) are -inf."""
        cfg = self.config
        ref = w1.points if reference is None else reference
        r2 = math.inf if cfg.radius is None else float(cfg.radius) ** 2
        sim = np.empty((len(w1), len(w2)), dtype=np.float64)
        if len(w1) == 0 or len(w2) == 0:
            return sim
        parallel = cfg.parallel and cfg.radius is None
        if cfg.measure == "mi":
            if w1.labels is None or w2.labels is None:
                raise ValueError("windows were described for CC, the matcher measures MI")
            m = cfg.window * cfg.window
            kernel = _k._mi_scores if parallel else _k._mi_scores_serial
            a = (w1.masks, w1.n_used, w1.entropy)
            b = (w2.masks, w2.n_used, w2.entropy)
            kernel(*a, *b, m, ref, w2.points, r2, sim)
        else:
            if w1.normalized is None or w2.normalized is None:
                raise ValueError("windows were described for MI, the matcher measures CC")
            kernel = _k._cc_scores if parallel else _k._cc_scores_serial
            kernel(w1.normalized, w2.normalized, ref, w2.points, r2, sim)
        return sim

    def match_windows(
        self, w1: Windows, w2: Windows, predicted: np.ndarray | None = None
    ) -> MatchResult:
        """Match two frames' described points; ``predicted`` as in :meth:`match`."""
        cfg = self.config
        ref = w1.points
        if predicted is not None:
            pred = np.asarray(predicted, dtype=np.float64)
            if pred.shape != w1.points.shape:
                raise ValueError(f"predicted must have shape {w1.points.shape}, got {pred.shape}")
            ok = np.isfinite(pred).all(axis=1)
            ref = np.where(ok[:, None], pred, w1.points)
        ref = np.ascontiguousarray(ref)
        sim = self.similarity(w1, w2, ref)
        n1, n2 = sim.shape
        crit = np.empty_like(sim)
        pairs = np.empty((n1, 2), dtype=np.int64)
        scores = np.empty(n1, dtype=np.float64)
        crits = np.empty(n1, dtype=np.float64)
        second = np.empty(n1, dtype=np.bool_)
        m = 0
        if n1 and n2:
            _k._criterion(sim, ref, w2.points, cfg.proximity, float(cfg.d_min), crit)
            mi = cfg.measure == "mi"
            h1 = w1.entropy if mi else np.zeros(n1)
            h2 = w2.entropy if mi else np.zeros(n2)
            m = _k._match(
                sim,
                crit,
                h1,
                h2,
                mi,
                cfg.similarity_threshold,
                cfg.second_chance,
                float(cfg.confidence_gate),
                pairs,
                scores,
                crits,
                second,
            )
        return MatchResult(
            pairs[:m].copy(), scores[:m].copy(), crits[:m].copy(), second[:m].copy(), n1, n2
        )

    def match(
        self,
        image1: np.ndarray,
        points1: np.ndarray,
        image2: np.ndarray,
        points2: np.ndarray,
        predicted: np.ndarray | None = None,
    ) -> MatchResult:
        """Match the points of frame 1 to those of frame 2.

        Parameters
        ----------
        image1, image2 : (H, W) uint8
            The two gray frames (same size).
        points1, points2 : (N1, 2), (N2, 2) float64
            ``[u, v]`` interest points (whole pixels; :func:`pipeline.features.detect`).
        predicted : (N1, 2) float64 or None
            Where each point of frame 1 is predicted in frame 2 (:func:`predict_points`); the
            proximity distance (and the radius gate) is measured from there. NaN rows: no
            prediction, the same pixel is used.

        Returns
        -------
        MatchResult

        Raises
        ------
        ValueError
            Bad images (not gray uint8, two sizes) or points (shape, window out of the image).
        """
        img1 = _check_image(image1, "image1")
        img2 = _check_image(image2, "image2")
        if img1.shape != img2.shape:
            raise ValueError(
                f"image1 is {img1.shape[1]}x{img1.shape[0]} and image2 {img2.shape[1]}x"
                f"{img2.shape[0]}: the two frames must have the same size"
            )
        return self.match_windows(
            self.describe(img1, points1), self.describe(img2, points2), predicted
        )


def predict_points(points: np.ndarray, R_21: np.ndarray, model) -> np.ndarray:
    """Where points of frame 1 land in frame 2 after a pure rotation of the camera.

    Parameters
    ----------
    points : (N, 2) float64
        ``[u, v]`` in frame 1, px.
    R_21 : (3, 3) float64
        Rotation from camera frame 1 to camera frame 2 (``x_2 = R_21 x_1``), e.g. the gyro's
        integrated rotation expressed in the camera frame.
    model : hal.camera_model.CameraModel
        The camera (the same for both frames).

    Returns
    -------
    (N, 2) float64
        Predicted ``[u, v]`` in frame 2; NaN rows where a point has no ray or its rotated ray
        falls outside the field of view or the image.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    R = np.asarray(R_21, dtype=np.float64)
    if R.shape != (3, 3):
        raise ValueError(f"R_21 must be a 3x3 rotation, got shape {R.shape}")
    if len(pts) == 0:
        return np.zeros((0, 2), dtype=np.float64)
    bearings = model.lift(pts)
    ok = np.isfinite(bearings).all(axis=1)
    out = np.full_like(pts, np.nan)
    if ok.any():
        pixels, valid = model.project(bearings[ok] @ R.T)
        sub = np.full((int(ok.sum()), 2), np.nan)
        sub[valid] = pixels[valid]
        out[ok] = sub
    return out

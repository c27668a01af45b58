"""The matching experiment of seed 000, and the peers on the same pairs.

Pairs of frames with ground truth (:class:`Pair`): simulated consecutive helmet frames (the sim's
range maps), simulated fast head turns (60-120 deg/s about the vertical), and the real RGB-D frames
of ``shared/data/rgbd`` (depth + poses).

Ground truth. A point P of frame 1 with a known 3D point (range / depth at its pixel) *lands* in
frame 2 where that 3D point projects, if it is in view there and visible (frame 2's range / depth
around the landing agrees with the point's distance: :func:`_visible`). The true correspondents
of P are the interest points of frame 2 within :data:`GT_RADIUS` (2 px) of the landing. A point
without a known 3D point (no range: sky, a depth hole) or whose visibility cannot be checked (a
depth hole in frame 2) is left out of the scores.

Scores, per method and pair set (summed over the pairs):

- **good correspondence rate** (the paper's): the share of scored points of frame 1 whose match is
  a true correspondent, or that got no match and have no true correspondent;
- **precision**: the share of the matches of scored points that are true correspondents;
- matches per pair and ms per pair (interest points of both frames + matching, on this machine);
- where the errors are, as shares of the scored points: ``no_truth`` (no true correspondent was
  detected), ``false_match`` (of those, matched anyway), ``refused`` (a true correspondent, but
  no match).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np

from pipeline.features import HarrisConfig, detect, valid_region
from pipeline.matching import BOX_THRESHOLD, MatchConfig, Matcher, predict_points

#: a true correspondent lies within this many px of the landing (the issue's 2 px)
GT_RADIUS = 2.0
#: visible in frame 2 iff |range2 - |X_2|| <= rel * |X_2| + abs (m)
VISIBLE_TOLERANCE = (0.03, 0.02)
#: residual gyro error of the rotation prediction, deg/s (after the odometry's bias estimate;
#: the MPU-6050's white noise, 0.005 deg/s/sqrt(Hz), is negligible over one frame)
GYRO_ERROR_DPS = 1.0
#: the optional hard search radius reported beside the paper's soft criterion, px
RADIUS_GATE = 16.0
#: fresh processes timed for the warm start (median)
WARM_RUNS = 5
#: head-turn rates of the fast pairs, deg/s
HEADTURN_RATES = (60.0, 120.0)
#: the paper's good correspondence rates (Tables 1-2) and improvements with noise (Tables 3-4)
PAPER = {
    ("pinhole", 0.0, "mi"): (0.779, 0.903),
    ("pinhole", 0.0, "cc"): (0.805, 0.920),
    ("omni", 0.0, "mi"): (0.526, 0.776),
    ("omni", 0.0, "cc"): (0.663, 0.739),
}
PAPER_NOISE_GAIN = {("pinhole", "mi"): 0.321, ("pinhole", "cc"): 0.200,
                    ("omni", "mi"): 0.585, ("omni", "cc"): 0.300}  # fmt: skip


@dataclass
class Pair:
    """Two frames and their ground truth.

    Attributes
    ----------
    image1, image2 : (H, W) uint8
    model : hal.camera_model.CameraModel
    mask : (H, W) bool or None
        Pixels of the scene (the mirror ring), None: the whole image.
    landing : callable
        ``landing(points (N, 2)) -> ((N, 2) float64, (N,) bool)``: where each point's 3D point lands
        in frame 2 (NaN: nowhere / not visible) and whether the point is scored at all.
    R_21 : (3, 3) float64
        True rotation camera 1 -> camera 2.
    dt : float
        Time between the frames, s.
    """

    image1: np.ndarray
    image2: np.ndarray
    model: object
    mask: np.ndarray | None
    landing: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
    R_21: np.ndarray
    dt: float = 1.0 / 30.0


def _visible(range2: np.ndarray, px: np.ndarray, expect: np.ndarray):
    """Whether 3D points at distance ``expect`` (K,) m landing at sub-pixel ``px`` (K, 2) are
    the surface frame 2 sees there; and whether frame 2 knows its range there at all.

    The range map is sampled at pixel centres and the landing falls between four of them: the
    point is visible if one of the four agrees within :data:`VISIBLE_TOLERANCE`, or if
    ``expect`` lies between their ranges (a surface seen at a grazing angle, where the range
    changes by more than the tolerance from one pixel to the next). Testing the nearest pixel
    alone called points at occlusion edges and on grazing walls hidden while frame 2 saw them
    (their KLT track ended within 0.4 px of the landing, beside a Harris point).
    """
    h, w = range2.shape
    x0 = np.clip(np.floor(px[:, 0]).astype(np.int64), 0, w - 1)
    y0 = np.clip(np.floor(px[:, 1]).astype(np.int64), 0, h - 1)
    x1 = np.minimum(x0 + 1, w - 1)
    y1 = np.minimum(y0 + 1, h - 1)
    four = np.stack([range2[y0, x0], range2[y0, x1], range2[y1, x0], range2[y1, x1]], axis=1)
    four = four.astype(np.float64)
    ok = np.isfinite(four) & (four > 0)
    known = ok.any(axis=1)
    rel, ab = VISIBLE_TOLERANCE
    tol = (rel * expect + ab)[:, None]
    agree = (ok & (np.abs(four - expect[:, None]) <= tol)).any(axis=1)
    lo = np.where(ok, four, np.inf).min(axis=1)
    hi = np.where(ok, four, -np.inf).max(axis=1)
    between = known & (lo <= expect) & (expect <= hi)
    return agree | between, known


def _range_landing(range1, range2, model, R_21, t_21, depth_is_z: bool):
    """A ``landing`` function from per-pixel range (or z depth) maps, in m."""
    h, w = range1.shape

    def landing(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        out = np.full_like(pts, np.nan)
        ij = np.round(pts).astype(np.int64)
        inside = (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
        r1 = np.full(len(pts), np.nan)
        r1[inside] = range1[ij[inside, 1], ij[inside, 0]]
        bearings = model.lift(pts)
        scored = np.isfinite(r1) & (r1 > 0) & np.isfinite(bearings).all(axis=1)
        if not scored.any():
            return out, scored
        b = bearings[scored]
        dist = r1[scored] / b[:, 2] if depth_is_z else r1[scored]
        X2 = (b * dist[:, None]) @ R_21.T + t_21
        px, valid = model.project(X2)
        land = np.full((len(b), 2), np.nan)
        keep = np.zeros(len(b), dtype=bool)
        ok_idx = np.flatnonzero(valid)
        if len(ok_idx):
            expect = X2[ok_idx, 2] if depth_is_z else np.linalg.norm(X2[ok_idx], axis=1)
            vis, known = _visible(range2, px[ok_idx], expect)
            land[ok_idx[vis]] = px[ok_idx[vis]]
            keep[ok_idx] = True
            if depth_is_z:  # a depth hole in frame 2: visibility unknown, not scored
                keep[ok_idx[~known]] = False
        keep[~valid] = True  # out of view of frame 2: surely no correspondent
        idx = np.flatnonzero(scored)
        out[idx] = land
        scored[idx[~keep]] = False
        return out, scored

    return landing


def _relative(R_wc1, t_wc1, R_wc2, t_wc2):
    R_21 = R_wc2.T @ R_wc1
    t_21 = R_wc2.T @ (t_wc1 - t_wc2)
    return R_21, t_21


def _rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def sim_pairs(
    camera: str,
    noise: float,
    n_pairs: int,
    *,
    building: int = 0,
    headturn: bool = False,
    size: tuple[int, int] = (640, 480),
) -> Iterator[Pair]:
    """Simulated consecutive frame pairs (the sim's ``pairs`` walk, 1/30 s apart).

    ``headturn=True``: frame 2 is also turned about the world vertical by ``rate * dt`` with a
    rate uniform in :data:`HEADTURN_RATES` deg/s, either way (seeded), a quick look to the side.
    """
    from pipeline.frontend import CameraTables
    from sim.session import SimOptions, get_session

    session = get_session(SimOptions(building=building, walk="pairs", frames=2 * n_pairs))
    view = session.view(camera=camera, size=size)
    camera = CameraTables.from_calibration(view.calibration)
    model, mask = camera.model, camera.mask  # the odometry's model and interest-point mask
    rng = np.random.default_rng([building, 7, int(headturn)])
    for k in range(n_pairs):
        R1, t1 = view.camera_pose(2 * k)
        R2, t2 = view.camera_pose(2 * k + 1)
        dt = float(session.walk.frame_t[2 * k + 1] - session.walk.frame_t[2 * k])
        if headturn:
            rate = math.radians(rng.uniform(*HEADTURN_RATES)) * rng.choice([-1.0, 1.0])
            R2 = _rot_z(rate * dt) @ R2
        nrng = [np.random.default_rng([building, 11, k, i]) for i in (0, 1)]
        f1 = view.renderer.render(R1, t1, noise_sigma=noise, rng=nrng[0], lines=False)
        f2 = view.renderer.render(R2, t2, noise_sigma=noise, rng=nrng[1], lines=False)
        R_21, t_21 = _relative(R1, t1, R2, t2)
        landing = _range_landing(f1.range, f2.range, model, R_21, t_21, depth_is_z=False)
        yield Pair(f1.image, f2.image, model, mask, landing, R_21, dt)


#: intrinsics of shared/data/rgbd (its README) and its depth scale
RGBD_INTRINSICS = (518.0, 519.0, 325.5, 253.5)
RGBD_DEPTH_SCALE = 1000.0


def _quat_matrix(qx, qy, qz, qw) -> np.ndarray:
    n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    x, y, z, w = qx / n, qy / n, qz / n, qw / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def rgbd_pairs(root: Path) -> Iterator[Pair]:
    """The consecutive frames of ``shared/data/rgbd`` (1-2, 2-3, 3-4, 4-5), gray, with depth."""
    from hal.calibration import Calibration

    root = Path(root)
    poses = [
        [float(x) for x in line.split()]
        for line in (root / "pose.txt").read_text().splitlines()
        if line.strip()
    ]
    fx, fy, cx, cy = RGBD_INTRINSICS
    calib = Calibration("pinhole", (640, 480), (cx, cy), focal=(fx, fy), xi=0.0)
    model = calib.camera_model()
    frames = []
    for k in range(1, len(poses) + 1):
        color = cv2.imread(str(root / "color" / f"{k}.png"), cv2.IMREAD_COLOR)
        depth = cv2.imread(str(root / "depth" / f"{k}.pgm"), cv2.IMREAD_UNCHANGED)
        if color is None or depth is None:
            raise ValueError(f"{root}: frame {k} (color/{k}.png, depth/{k}.pgm) is unreadable")
        gray = cv2.cvtColor(color, cv2.COLOR_BGR2GRAY)
        p = poses[k - 1]
        frames.append((gray, depth.astype(np.float64) / RGBD_DEPTH_SCALE,
                       _quat_matrix(*p[3:7]), np.array(p[:3])))  # fmt: skip
    for a, b in zip(frames[:-1], frames[1:], strict=True):
        R_21, t_21 = _relative(a[2], a[3], b[2], b[3])
        landing = _range_landing(a[1], b[1], model, R_21, t_21, depth_is_z=True)
        yield Pair(a[0], b[0], model, None, landing, R_21, 1.0)


# ------------------------------------------------------------------------------------ scoring
@dataclass
class Score:
    """Counts summed over pairs; see the module docstring."""

    scored: int = 0
    good: int = 0
    no_truth: int = 0
    false_match: int = 0
    refused: int = 0
    matches: int = 0
    correct: int = 0
    pairs: int = 0
    seconds: list[float] = field(default_factory=list)

    def add(self, assign: np.ndarray, landing: np.ndarray, scored: np.ndarray, points2, secs):
        """One pair: ``assign`` (N1,) j or -1 per point of frame 1."""
        self.pairs += 1
        self.seconds.append(secs)
        p2 = np.asarray(points2, dtype=np.float64).reshape(-1, 2)
        n1 = len(assign)
        has_true = np.zeros(n1, dtype=bool)
        is_true = np.zeros(n1, dtype=bool)
        land_ok = np.isfinite(landing).all(axis=1)
        if len(p2) and land_ok.any():
            li = np.flatnonzero(land_ok)
            d = np.linalg.norm(landing[li, None, :] - p2[None, :, :], axis=2)
            near = d <= GT_RADIUS
            has_true[li] = near.any(axis=1)
            matched = assign[li] >= 0
            is_true[li[matched]] = near[matched.nonzero()[0], assign[li[matched]]]
        s = scored
        matched = assign >= 0
        self.scored += int(s.sum())
        self.good += int((s & matched & is_true).sum() + (s & ~matched & ~has_true).sum())
        self.matches += int((s & matched).sum())
        self.correct += int((s & matched & is_true).sum())
        self.no_truth += int((s & ~has_true).sum())
        self.false_match += int((s & ~has_true & matched).sum())
        self.refused += int((s & has_true & ~matched).sum())

    def summary(self) -> dict:
        ms = 1e3 * float(np.median(self.seconds)) if self.seconds else math.nan
        return {
            "pairs": self.pairs,
            "points": self.scored,
            "good_rate": self.good / self.scored if self.scored else math.nan,
            "precision": self.correct / self.matches if self.matches else math.nan,
            "matches_per_pair": self.matches / self.pairs if self.pairs else math.nan,
            "ms_per_pair": ms,
            # shares of the scored points: no true correspondent; of those, matched anyway;
            # a true correspondent but no match
            "no_truth": self.no_truth / self.scored if self.scored else math.nan,
            "false_match": self.false_match / self.scored if self.scored else math.nan,
            "refused": self.refused / self.scored if self.scored else math.nan,
        }


# ------------------------------------------------------------------------------------ methods
#: a method: (pair, harris config) -> (points1, points2, assignment (N1,) j or -1)
Method = Callable[[Pair, HarrisConfig], tuple[np.ndarray, np.ndarray, np.ndarray]]


def ours(
    config: MatchConfig,
    rotation: bool = False,
    gyro_error_dps: float = GYRO_ERROR_DPS,
    detector: str | None = None,
):
    """Harris + :class:`Matcher`; ``rotation``: rotation-compensated proximity with the true
    rotation perturbed by ``gyro_error_dps`` x dt about a random (seeded) axis; ``detector``:
    the Harris ``integration`` to use instead of the experiment's (``"box"``: the alternative
    the experiment compares against, with :func:`box_config`)."""
    matcher = Matcher(config)
    rng = np.random.default_rng(3)

    def run(pair: Pair, harris: HarrisConfig):
        if detector is not None:
            harris = replace(harris, integration=detector)
        p1 = detect(pair.image1, pair.mask, harris)
        p2 = detect(pair.image2, pair.mask, harris)
        predicted = None
        if rotation:
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis)
            err = cv2.Rodrigues(axis * math.radians(gyro_error_dps) * pair.dt)[0]
            predicted = predict_points(p1, err @ pair.R_21, pair.model)
        return p1, p2, matcher.match(pair.image1, p1, pair.image2, p2, predicted).assignment()

    return run


def _mask_u8(pair: Pair, window: int = 9) -> np.ndarray:
    return valid_region(pair.image1.shape, pair.mask, window).astype(np.uint8)


def _kp_points(kps) -> np.ndarray:
    return np.array([k.pt for k in kps], dtype=np.float64).reshape(-1, 2)


def _binary_or_float(des1, des2, norm, ratio: float | None):
    n1 = 0 if des1 is None else len(des1)
    assign = np.full(n1, -1, dtype=np.int64)
    if des1 is None or des2 is None or len(des1) == 0 or len(des2) == 0:
        return assign
    if ratio is None:
        for m in cv2.BFMatcher(norm, crossCheck=True).match(des1, des2):
            assign[m.queryIdx] = m.trainIdx
        return assign
    if len(des2) < 2:
        return assign
    for pair in cv2.BFMatcher(norm).knnMatch(des1, des2, k=2):
        if len(pair) == 2 and pair[0].distance < ratio * pair[1].distance:
            assign[pair[0].queryIdx] = pair[0].trainIdx
    return assign


def orb(ratio: float | None = None, features: int = 1000) -> Method:
    """OpenCV ORB (``features`` keypoints) + brute-force Hamming: cross-check (``ratio`` None)
    or Lowe's ratio test."""
    return _opencv_method(cv2.ORB_create(nfeatures=features), cv2.NORM_HAMMING, ratio)


def sift(ratio: float = 0.75) -> Method:
    """OpenCV SIFT + brute-force L2 + Lowe's ratio test."""
    return _opencv_method(cv2.SIFT_create(), cv2.NORM_L2, ratio)


def _opencv_method(det, norm: int, ratio: float | None) -> Method:
    """An OpenCV detector-descriptor ``det`` in the mirror ring, matched by brute force under
    ``norm``: cross-check (``ratio`` None) or Lowe's ratio test."""

    def run(pair: Pair, harris: HarrisConfig):
        m = _mask_u8(pair)
        k1, d1 = det.detectAndCompute(pair.image1, m)
        k2, d2 = det.detectAndCompute(pair.image2, m)
        return _kp_points(k1), _kp_points(k2), _binary_or_float(d1, d2, norm, ratio)

    return run


def klt(fb_max: float = 1.0) -> Method:
    """Pyramidal Lucas-Kanade tracking of the Harris points of frame 1 (21x21, 3 levels), kept
    when the forward-backward error is <= ``fb_max`` px; a track's match is the Harris point of
    frame 2 nearest to where it ended, if within :data:`GT_RADIUS` (else none)."""

    def run(pair: Pair, harris: HarrisConfig):
        p1 = detect(pair.image1, pair.mask, harris)
        p2 = detect(pair.image2, pair.mask, harris)
        assign = np.full(len(p1), -1, dtype=np.int64)
        if len(p1) == 0 or len(p2) == 0:
            return p1, p2, assign
        a = p1.astype(np.float32).reshape(-1, 1, 2)
        lk = {"winSize": (21, 21), "maxLevel": 3}
        b, st, _ = cv2.calcOpticalFlowPyrLK(pair.image1, pair.image2, a, None, **lk)
        back, st2, _ = cv2.calcOpticalFlowPyrLK(pair.image2, pair.image1, b, None, **lk)
        fb = np.linalg.norm((back - a).reshape(-1, 2), axis=1)
        ok = (st.ravel() == 1) & (st2.ravel() == 1) & (fb <= fb_max)
        end = b.reshape(-1, 2).astype(np.float64)
        for i in np.flatnonzero(ok):
            d = np.linalg.norm(p2 - end[i], axis=1)
            j = int(np.argmin(d))
            if d[j] <= GT_RADIUS:
                assign[i] = j
        return p1, p2, assign

    return run


def evaluate(pairs: list[Pair], methods: dict[str, Method], harris: HarrisConfig) -> dict:
    """Run every method on every pair; ``{name: Score.summary()}``."""
    scores = {name: Score() for name in methods}
    for pair in pairs:
        for name, method in methods.items():
            t0 = time.perf_counter()
            p1, p2, assign = method(pair, harris)
            secs = time.perf_counter() - t0
            landing, scored = pair.landing(p1)
            scores[name].add(assign, landing, scored, p2, secs)
    return {name: s.summary() for name, s in scores.items()}


# ------------------------------------------------------------------------------ the experiment
CAMERAS = ("pinhole", "omni")
#: interest points per image in the paper's experiment (113 perspective, 196 omnidirectional);
#: the experiment uses the same counts (at 300 the rates are 2-6 points lower, see the README)
PAPER_POINTS = {"pinhole": 113, "omni": 196, "rgbd": 113}


def paper_harris(camera: str) -> HarrisConfig:
    """The (default, Gaussian) Harris detector with the paper's point count for ``camera``."""
    return HarrisConfig(max_points=PAPER_POINTS[camera])


def match_config(measure: str, **kwargs) -> MatchConfig:
    """:class:`MatchConfig` of the experiment: ``measure`` with the default thresholds (those of
    the default, Gaussian Harris points), other fields from kwargs."""
    return MatchConfig(measure=measure, **kwargs)


def box_config(measure: str) -> MatchConfig:
    """:class:`MatchConfig` of the "box" rows: ``measure`` with the thresholds of the box Harris
    points (:data:`pipeline.matching.BOX_THRESHOLD`)."""
    return MatchConfig(measure=measure, threshold=BOX_THRESHOLD[measure])


NOISES = (0.0, 25.0)


def peers() -> dict[str, Method]:
    """The peers of issue 8, fresh detectors each call."""
    return {
        "ORB+cross-check": orb(None),
        "ORB+ratio": orb(0.8),
        "SIFT+ratio": sift(0.75),
        "KLT": klt(),
    }


def paper_experiment(n_pairs: int, harris: HarrisConfig | None = None, building: int = 0):
    """Tables 1-4 of the paper on simulated pairs, with the peers on the same pairs; ``harris``
    None: the paper's point counts (:data:`PAPER_POINTS`).

    Returns
    -------
    list of dict
        One row per (camera, noise, method): camera, noise, method, and :meth:`Score.summary`.
    """
    rows = []
    for camera in CAMERAS:
        for noise in NOISES:
            pairs = list(sim_pairs(camera, noise, n_pairs, building=building))
            methods: dict[str, Method] = {}
            for measure in ("mi", "cc"):
                for prox in (False, True):
                    name = f"{measure.upper()}{'D' if prox else ''}"
                    methods[name] = ours(match_config(measure, proximity=prox))
            for measure in ("mi", "cc"):
                name = measure.upper() + "D"
                # the alternative detector (box 7x7 Harris, its thresholds 0.3 / 0.6)
                methods[f"{name} box"] = ours(box_config(measure), detector="box")
                methods[f"{name} no 2nd ch."] = ours(match_config(measure, second_chance=False))
                gated = match_config(measure, radius=RADIUS_GATE)
                methods[f"{name} r{RADIUS_GATE:g}"] = ours(gated)
            methods.update(peers())
            h = harris or paper_harris(camera)
            for name, summary in evaluate(pairs, methods, h).items():
                rows.append({"camera": camera, "noise": noise, "method": name, **summary})
    return rows


def headturn_experiment(n_pairs: int, harris: HarrisConfig | None = None, building: int = 0):
    """Fast head turns (60-120 deg/s): proximity from the same pixel vs from the gyro's
    prediction (rotation-compensated), with the peers; rows as :func:`paper_experiment`."""
    rows = []
    for camera in CAMERAS:
        pairs = list(sim_pairs(camera, 0.0, n_pairs, building=building, headturn=True))
        methods: dict[str, Method] = {}
        for measure in ("mi", "cc"):
            cfg = match_config(measure)
            methods[f"{measure.upper()}D"] = ours(cfg)
            methods[f"{measure.upper()}D+gyro"] = ours(cfg, rotation=True)
        methods.update(peers())
        h = harris or paper_harris(camera)
        for name, summary in evaluate(pairs, methods, h).items():
            rows.append({"camera": camera, "noise": 0.0, "method": name, **summary})
    return rows


def rgbd_experiment(root: Path, harris: HarrisConfig | None = None):
    """The real RGB-D frames (depth + pose = ground truth); rows as :func:`paper_experiment`."""
    pairs = list(rgbd_pairs(root))
    methods: dict[str, Method] = {}
    for measure in ("mi", "cc"):
        for prox in (False, True):
            methods[f"{measure.upper()}{'D' if prox else ''}"] = ours(
                match_config(measure, proximity=prox)
            )
        methods[f"{measure.upper()}D+gyro"] = ours(
            match_config(measure), rotation=True, gyro_error_dps=0.0
        )
        methods[f"{measure.upper()}D box"] = ours(box_config(measure), detector="box")
    methods.update(peers())
    return [
        {"camera": "rgbd", "noise": 0.0, "method": name, **summary}
        for name, summary in evaluate(pairs, methods, harris or paper_harris("rgbd")).items()
    ]


#: the outdoor catadioptric image of shared/data/catadioptric, its crop (the calibration's) and
#: its mirror ring (centre, r_min, r_max px, as in tests/unit/test_match_cli.py)
REAL_OMNI = ("outdoor_catadioptric_1920x1080.jpg", (slice(80, None), slice(310, 1540)),
             (609.7, 510.9), (220.0, 477.0))  # fmt: skip
#: the turns of the real catadioptric image about the mirror's axis, deg
REAL_TURNS = (1.0, 2.0, 4.0)


def real_omni_pairs(folder: Path) -> Iterator[tuple[float, Pair]]:
    """The real outdoor catadioptric image and itself turned about the mirror's centre by each
    of :data:`REAL_TURNS` (a turn of the head about the mirror's axis, exactly an image
    rotation for a central catadioptric camera): real texture, optics and noise, with an exact
    truth (the rotation). Frame 2 is resampled bilinearly, so it is a little smoother."""
    name, crop, center, radius = REAL_OMNI
    color = cv2.imread(str(Path(folder) / name), cv2.IMREAD_COLOR)
    if color is None:
        raise ValueError(f"{folder}/{name} is unreadable")
    gray = np.ascontiguousarray(cv2.cvtColor(color[crop], cv2.COLOR_BGR2GRAY))
    h, w = gray.shape
    v, u = np.mgrid[0:h, 0:w]
    r2 = (u - center[0]) ** 2 + (v - center[1]) ** 2
    mask = (r2 >= radius[0] ** 2) & (r2 <= radius[1] ** 2)
    for angle in REAL_TURNS:
        A = cv2.getRotationMatrix2D(center, angle, 1.0)
        turned = cv2.warpAffine(gray, A, (w, h), flags=cv2.INTER_LINEAR)

        def landing(points, A=A):
            pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
            return pts @ A[:, :2].T + A[:, 2], np.ones(len(pts), dtype=bool)

        yield angle, Pair(gray, turned, None, mask, landing, np.eye(3))


def real_omni_experiment(folder: Path) -> list[dict]:
    """:func:`real_omni_pairs`: MID / CCD (the default detector and thresholds), the box
    Harris with its thresholds, and the peers; one row per (turn, method), ``noise``
    holding the turn in degrees; 300 points."""
    rows = []
    for angle, pair in real_omni_pairs(folder):
        methods: dict[str, Method] = {}
        for measure in ("mi", "cc"):
            name = measure.upper() + "D"
            methods[name] = ours(match_config(measure))
            methods[f"{name} box"] = ours(box_config(measure), detector="box")
        methods.update(peers())
        for name, summary in evaluate([pair], methods, HarrisConfig()).items():
            rows.append({"camera": "real omni", "noise": angle, "method": name, **summary})
    return rows


def rgbd_truth_check(root: Path) -> list[dict]:
    """How exact the RGB-D ground truth is: per pair, the rotation between the frames and the
    median distance from the landing to the match of ORB + cross-check matches that are inliers
    of a RANSAC essential matrix (1 px); a truth good to 2 px gives medians well below 2 px."""
    orb_det = cv2.ORB_create(nfeatures=1000)
    bf = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True)
    fx, fy, cx, cy = RGBD_INTRINSICS
    out = []
    for pair in rgbd_pairs(root):
        k1, d1 = orb_det.detectAndCompute(pair.image1, None)
        k2, d2 = orb_det.detectAndCompute(pair.image2, None)
        ms = bf.match(d1, d2)
        a = np.array([k1[m.queryIdx].pt for m in ms], dtype=np.float64)
        b = np.array([k2[m.trainIdx].pt for m in ms], dtype=np.float64)
        _, inl = cv2.findEssentialMat(a, b, focal=fx, pp=(cx, cy), threshold=1.0)
        inl = inl.ravel().astype(bool)
        land, _ = pair.landing(a[inl])
        err = np.linalg.norm(land - b[inl], axis=1)
        err = err[np.isfinite(err)]
        angle = math.degrees(math.acos(np.clip((np.trace(pair.R_21) - 1) / 2, -1, 1)))
        out.append({
            "rotation_deg": angle,
            "inliers": int(inl.sum()),
            "with_truth": int(len(err)),
            "median_truth_error_px": float(np.median(err)) if len(err) else math.nan,
        })  # fmt: skip
    return out


# ------------------------------------------------------------------------------------- bench
def bench(repeats: int = 30, points: int = 400, radius: float = RADIUS_GATE) -> dict:
    """Median times of the MI matcher on one simulated catadioptric pair (``points`` x
    ``points``, both directions and the second chance, windows described in the timing), with
    the radius gate, and ORB + cross-check on the same pair for scale; wall and thread CPU time
    of the one-thread matcher (the default), wall time of the parallel kernel; then the warm
    start (numba cache present; median of :data:`WARM_RUNS` fresh processes) and a cold compile
    (empty cache) in a fresh process."""
    import os
    import subprocess
    import sys
    import tempfile

    pair = next(sim_pairs("omni", 0.0, 1))
    harris = HarrisConfig(max_points=points, min_distance=3.0)
    # the matcher's bench is at ``points`` x ``points``: the box detector's points (the Gaussian
    # one's quality floor keeps only about 140 on this noise-free pair)
    box = replace(harris, integration="box")
    p1 = detect(pair.image1, pair.mask, box)
    p2 = detect(pair.image2, pair.mask, box)
    out: dict = {"points": [len(p1), len(p2)], "repeats": repeats}

    def median_ms(fn, clock=time.perf_counter) -> float:
        fn()
        ts = []
        for _ in range(repeats):
            t0 = clock()
            fn()
            ts.append(clock() - t0)
        return 1e3 * float(np.median(ts))

    out["load_average"] = os.getloadavg()[0]
    # wall time (perf_counter) and this thread's CPU time (thread_time: what the one-thread
    # matcher costs whatever the machine's load); the parallel kernel only by wall time
    for name, cfg in (
        ("mi", MatchConfig(measure="mi")),
        ("mi_parallel", MatchConfig(measure="mi", parallel=True)),
        ("mi_radius", MatchConfig(measure="mi", radius=radius)),
        ("cc", MatchConfig(measure="cc")),
        ("cc_parallel", MatchConfig(measure="cc", parallel=True)),
        ("cc_radius", MatchConfig(measure="cc", radius=radius)),
    ):
        m = Matcher(cfg)
        fn = lambda m=m: m.match(pair.image1, p1, pair.image2, p2)  # noqa: E731
        out[f"{name}_ms"] = median_ms(fn)
        if not cfg.parallel:
            out[f"{name}_cpu_ms"] = median_ms(fn, clock=time.thread_time)
    out["radius_px"] = radius
    det = cv2.ORB_create(nfeatures=1000)
    bf = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True)

    def orb_pair():
        _, d1 = det.detectAndCompute(pair.image1, None)
        _, d2 = det.detectAndCompute(pair.image2, None)
        bf.match(d1, d2)

    out["orb_crosscheck_ms"] = median_ms(orb_pair)
    out["harris_ms"] = median_ms(lambda: detect(pair.image1, pair.mask, harris))
    out["harris_box_ms"] = median_ms(lambda: detect(pair.image1, pair.mask, box))
    script = (
        "import time; t0 = time.perf_counter()\n"
        "import numpy as np\n"
        "from pipeline.matching import Matcher\n"
        "rng = np.random.default_rng(0)\n"
        "img = rng.integers(0, 256, (64, 64), dtype=np.uint8)\n"
        "pts = np.array([[10.0, 10.0], [30.0, 20.0], [50.0, 40.0]])\n"
        "Matcher().match(img, pts, img, pts)\n"
        "print(time.perf_counter() - t0)\n"
    )
    root = str(Path(__file__).resolve().parents[2])
    env = dict(os.environ, PYTHONPATH=root + os.pathsep + os.environ.get("PYTHONPATH", ""))

    def start_s(run_env) -> float:
        run = subprocess.run([sys.executable, "-c", script], env=run_env, capture_output=True,
                             text=True)  # fmt: skip
        return float(run.stdout.split()[-1]) if run.returncode == 0 else math.nan

    start_s(env)  # fills numba's cache if it was empty: the warm runs below find it
    warm = [start_s(env) for _ in range(WARM_RUNS)]
    out["warm_start_s"] = float(np.median(warm))
    out["warm_start_runs_s"] = warm
    with tempfile.TemporaryDirectory() as cache:
        cold_env = dict(env, NUMBA_CACHE_DIR=cache)
        out["cold_start_s"] = start_s(cold_env)
    return out

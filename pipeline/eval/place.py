"""The LIS paper's place-recognition experiments on simulated walks (``omnihelm eval place``).

Rituerto, Murillo & Guerrero, "Line image signature for scene understanding with a wearable
vision system" (SenseCam 2013), section Experiments, redone on the simulated building:

- **Data** (Table 1): a training walk and a test walk "recorded months later": another route
  (another walk seed: other rooms, the other way up and down) on another visit (textures and
  lighting changed: ``sim`` ``visit``), same building. The sim's survey route is
  corridor-majority with the elevator rarest, as the paper's sequences; the shares reached are
  reported beside Table 1's (no frames are dropped to force them: the test walk stays a
  continuous stream for the temporal filter).
- **Classification** (Fig. 9, 10): every test frame gets the label of its nearest training frame
  (1-NN) for LIS with n = 2, 4, 8, 16 (L1 over its quadrant shifts), Gist (L2) and OmniGist
  (min over sector shifts).
  *precision* = share of test frames labelled right; *class precision* of a class = share of its
  test frames labelled right (the diagonal of the row-normalised confusion matrix, the paper's
  Fig. 9 rows); *average class precision* = their mean over the classes in the test walk.
  Confusion matrices count frames, rows = truth, columns = prediction.
- **Descriptor cost**: median ms per image on this machine, image to descriptor (LIS: Canny,
  lines and vanishing points included; the line extraction is shared by the four n).
- **Rotation** (Fig. 12): the sim's rotation walk (36 frames 10 degrees apart on one spot), each
  frame's distance to the first. The paper plots standard scores; as the issue asks, the scores
  here use the mean and standard deviation of a *between-place* population (distances between
  test frames of different places), so the three descriptors share one scale:
  ``normalised = d / mean_between``, ``z = (d - mean_between) / std_between``. Target: LIS's mean
  normalised distance <= half of Gist's and of OmniGist's.
- **Temporal filter**: the LIS classifier's filter (:class:`pipeline.place.TemporalFilter`) over
  the 1-NN labels of the test walk as a stream (5 frames/s, the frames' times drive it; see
  :func:`temporal_filter_labels`); the comparison table also shows it on the sparser comparison
  frames.
- **Head tilt and gravity**: a test walk with larger head pitch and roll; LIS of its frames with
  the upright vertical-VP prior against the IMU's gravity prior (accelerometer averaged over
  +-0.25 s), 1-NN against the training walk's model (made once, upright prior); the vertical
  VP's error against the true vertical.

Everything a run depends on is in :class:`PlaceEvalConfig`; :func:`run` returns a JSON-ready dict
that :mod:`pipeline.eval.place_report` prints as tables and draws.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from pipeline.baselines import gist, omnigist
from pipeline.calibration.rig_mask import with_rig_mask
from pipeline.eval.frames import WalkFrames, default_cache_dir, render_walk
from pipeline.geometry import angle_between
from pipeline.tasks import Mapper
from sim.session import SimOptions
from sim.walk import WalkConfig

log = logging.getLogger(__name__)

CLASSES = ("corridor", "room", "door", "stairs", "elevator")
#: Table 1 of the paper: % of frames per class (corridor, room, door/jamb, stairs, elevator)
PAPER_SHARES = {
    "train": dict(zip(CLASSES, (61.0, 19.0, 9.0, 9.0, 2.0), strict=True)),
    "test": dict(zip(CLASSES, (70.0, 12.0, 4.0, 10.0, 4.0), strict=True)),
}
#: the paper's Fig. 10 figures (precision, %) and descriptor sizes
PAPER_PRECISION = {"lis": (72.0, 78.0), "gist": 83.0, "omnigist": 88.0}
PAPER_SIZES = {"gist": 920, "omnigist": 3480}
#: the frame rate reported for a stream of a single frame
FILTER_FPS = 10.0


@dataclass(frozen=True)
class PlaceEvalConfig:
    """Every tunable of the experiment.

    Attributes
    ----------
    building
        Building seed (3: two storeys, every place category on the route).
    train_frames, tilt_frames
        Frames of the training and head-tilt walks, spread evenly over each route (about
        2 frames/s for 480 frames of a 4-minute route).
    test_frames, test_fps
        The test walk: a stream at ``test_fps`` frames/s from the route's start, at most
        ``test_frames`` frames (the whole 4.2-minute test route at 5 fps: 1267); ``test_fps``
        None spreads ``test_frames`` over the route. The temporal filter runs on this stream
        (it is made for a continuous stream; a sparse one hides short places such as doors).
    compare_every
        The descriptors are compared on every ``compare_every``-th stream frame (Gist and
        OmniGist are only computed there: OmniGist is the slowest part of the run).
    train_seed, test_seed
        Walk seeds: different rooms and ways between the storeys.
    train_visit, test_visit
        Visits of the building: the test's textures and lighting differ.
    size
        Image (width, height).
    ns
        LIS grid resolutions (4n sectors x n rings).
    lis_n
        The LIS resolution of the temporal-filter, rotation target and head-tilt experiments (8,
        the paper's best).
    tilt_pitch_deg, tilt_roll_deg
        Head pitch and roll amplitudes of the head-tilt walk, degrees (the normal walk: 2.5, 1.5;
        a wearer looking down at the floor or at steps: 20 and more).
    between_pairs
        Number of random test-frame pairs of different places for the between-place population.
    seed
        Seed of that sampling.
    cache_dir
        Frame cache (None: do not cache).
    """

    building: int = 3
    train_frames: int = 480
    test_frames: int = 1400
    test_fps: float | None = 5.0
    compare_every: int = 2
    tilt_frames: int = 160
    train_seed: int = 1
    test_seed: int = 2
    train_visit: int = 0
    test_visit: int = 1
    size: tuple[int, int] = (640, 480)
    ns: tuple[int, ...] = (2, 4, 8, 16)
    lis_n: int = 8
    tilt_pitch_deg: float = 20.0
    tilt_roll_deg: float = 12.0
    between_pairs: int = 3000
    seed: int = 0
    cache_dir: Path | None = field(default_factory=default_cache_dir)
    #: a rig mask file (``omnihelm calib mask`` on a simulated walk of ``size``) as the
    #: calibration's ``[mirror] rig_mask`` of every walk, or None
    rig_mask: str | None = None

    def __post_init__(self) -> None:
        for name in ("train_frames", "test_frames", "tilt_frames"):
            if getattr(self, name) < 10:
                raise ValueError(f"{name} must be >= 10, got {getattr(self, name)}")
        if self.test_fps is not None and not self.test_fps > 0:
            raise ValueError(f"test_fps must be > 0 (or None), got {self.test_fps}")
        if self.compare_every < 1 or self.test_frames // self.compare_every < 10:
            raise ValueError(
                f"compare_every must be >= 1 and leave >= 10 test frames, got {self.compare_every}"
            )
        if not self.ns or min(self.ns) < 1:
            raise ValueError(f"ns must be positive LIS resolutions, got {self.ns}")
        if self.lis_n not in self.ns:
            raise ValueError(f"lis_n {self.lis_n} must be one of ns {self.ns}")

    @classmethod
    def quick(cls, **kw) -> PlaceEvalConfig:
        """A small run for tests and smoke checks: a tenth of the frames, 320x240."""
        base = {
            "train_frames": 40,
            "test_frames": 32,
            "test_fps": None,
            "compare_every": 1,
            "tilt_frames": 16,
            "size": (320, 240),
            "between_pairs": 300,
        }
        base.update(kw)
        return cls(**base)


# ---------------------------------------------------------------- descriptors
@dataclass
class Described:
    """One descriptor's values on one walk.

    Attributes
    ----------
    name
        ``lis-n8``, ``gist``, ``omnigist``.
    values
        (N, D) float32.
    ms
        (N,) float64 time to describe each frame, ms.
    distances
        ``f(query (D,), train (N, D)) -> (N,)`` the descriptor's distance.
    """

    name: str
    values: np.ndarray
    ms: np.ndarray
    distances: Callable[[np.ndarray, np.ndarray], np.ndarray]

    @property
    def size(self) -> int:
        return int(self.values.shape[1])

    def subset(self, step: int) -> Described:
        """Every ``step``-th frame."""
        return Described(self.name, self.values[::step], self.ms[::step], self.distances)


def describe_baselines(frames: WalkFrames) -> list[Described]:
    """Gist and OmniGist of every frame (the Gist on the mirror ring's square)."""
    ring = frames.calibration.mirror
    gcfg, ocfg = gist.GistConfig(), omnigist.OmniGistConfig()
    out = []
    for name, fn, dist in (
        ("gist", lambda im: gist.describe(im, gcfg, ring), gist.distances),
        ("omnigist", lambda im: omnigist.describe(im, ring, ocfg), omnigist.distances),
    ):
        values, ms = [], []
        for im in frames.images:
            t0 = time.perf_counter()
            values.append(fn(im))
            ms.append((time.perf_counter() - t0) * 1e3)
        out.append(Described(name, np.stack(values), np.array(ms), dist))
    return out


def describe_lis(
    frames: WalkFrames, ns: tuple[int, ...], *, gravity: bool = False
) -> tuple[list[Described], np.ndarray]:
    """LIS of every frame for each n, from one line extraction per frame.

    Parameters
    ----------
    gravity
        Use the IMU's gravity (``frames.gravity_cam``) as the vertical-VP prior, else upright.

    Returns
    -------
    described
        One :class:`Described` per n; ``ms`` = lines + vanishing points + that n's histograms.
    vertical
        (N, 3) the vertical vanishing direction found in each frame (NaN rows where none).
    """
    from pipeline import lis, vanishing
    from pipeline.lines import BearingTable, LineConfig, extract_lines

    table = BearingTable.from_calibration(frames.calibration)
    line_cfg = LineConfig()
    configs = {n: lis.LisConfig.for_table(table, n) for n in ns}
    values = {n: [] for n in ns}
    ms = {n: [] for n in ns}
    vertical = np.full((len(frames), 3), np.nan)
    for i, im in enumerate(frames.images):
        t0 = time.perf_counter()
        lines = extract_lines(im, table, line_cfg)
        g = frames.gravity_cam[i] if gravity else None
        if g is not None and not np.all(np.isfinite(g)):
            g = None  # the head was accelerating: no gravity, the upright prior
        vps, labels = vanishing.classify_lines(lines, gravity_cam=g)
        common = time.perf_counter() - t0
        if not vps.vertical_from_prior:  # a prior is not a measurement
            vertical[i] = vps.vertical
        for n in ns:
            t1 = time.perf_counter()
            d = lis.describe(lines, labels, configs[n], vps, g)
            ms[n].append((common + time.perf_counter() - t1) * 1e3)
            values[n].append(np.asarray(d.values, dtype=np.float32))
    described = [
        Described(f"lis-n{n}", np.stack(values[n]), np.array(ms[n]), lis.distances) for n in ns
    ]
    return described, vertical


# ---------------------------------------------------------------- classification and scores
def nearest_labels(test: Described, train: Described, train_labels: np.ndarray):
    """1-NN: the label and distance of each test frame's nearest training frame."""
    labels = np.empty(len(test.values), dtype=object)
    dist = np.empty(len(test.values))
    for i, q in enumerate(test.values):
        d = train.distances(q, train.values)
        j = int(np.argmin(d))
        labels[i], dist[i] = train_labels[j], float(d[j])
    return labels.astype(str), dist


def confusion(truth: np.ndarray, pred: np.ndarray, classes=CLASSES) -> np.ndarray:
    """(C, C) int64 counts: rows the true class, columns the predicted one."""
    index = {c: k for k, c in enumerate(classes)}
    m = np.zeros((len(classes), len(classes)), dtype=np.int64)
    for t, p in zip(truth, pred, strict=True):
        m[index[t], index[p]] += 1
    return m


def scores(truth: np.ndarray, pred: np.ndarray, classes=CLASSES) -> dict:
    """precision, class precision (per class present in ``truth``), their mean, the confusion."""
    m = confusion(truth, pred, classes)
    rows = m.sum(axis=1)
    per_class = {c: float(m[k, k] / rows[k]) for k, c in enumerate(classes) if rows[k] > 0}
    return {
        "precision": float(np.trace(m) / max(1, m.sum())),
        "class_precision": per_class,
        "average_class_precision": float(np.mean(list(per_class.values()))),
        "confusion": m.tolist(),
    }


def shares(labels: np.ndarray, classes=CLASSES) -> dict[str, float]:
    """% of frames per class."""
    return {c: float(100.0 * np.mean(labels == c)) for c in classes}


def walk_classes(*walks: WalkFrames) -> tuple[str, ...]:
    """:data:`CLASSES` and, after them, any other place the walks visit (a building with an
    outdoor entrance: its survey walks it), so that every frame is scored."""
    seen = set().union(*(set(map(str, w.places)) for w in walks))
    return CLASSES + tuple(sorted(seen - set(CLASSES)))


def between_place_population(
    described: Described, labels: np.ndarray, pairs: int, seed: int
) -> tuple[float, float]:
    """Mean and standard deviation of the distance between frames of different places."""
    rng = np.random.default_rng(seed)
    n = len(labels)
    i = rng.integers(0, n, 4 * pairs)
    j = rng.integers(0, n, 4 * pairs)
    keep = labels[i] != labels[j]
    i, j = i[keep][:pairs], j[keep][:pairs]
    if len(i) == 0:
        raise ValueError("the test walk has a single place: no between-place population")
    d = np.array(
        [
            described.distances(described.values[a], described.values[b][None])[0]
            for a, b in zip(i, j, strict=True)
        ]
    )
    return float(d.mean()), float(d.std())


def rotation_curve(described: Described, mean_b: float, std_b: float) -> dict:
    """Distances of every rotation-walk frame to the first, raw and in between-place units."""
    d = described.distances(described.values[0], described.values).astype(np.float64)
    return {
        "distance": d.tolist(),
        "normalised": (d / mean_b).tolist(),
        "zscore": ((d - mean_b) / std_b).tolist(),
        "mean_normalised": float(np.mean(d[1:] / mean_b)),
        "between_mean": mean_b,
        "between_std": std_b,
    }


def temporal_filter_labels(labels: np.ndarray, t_s: np.ndarray, classes=CLASSES) -> np.ndarray:
    """The LIS classifier's temporal filter (:class:`pipeline.place.TemporalFilter`, default
    config: dwell times in seconds, fixed lag 0.5 s) run online over a 1-NN label stream of frames
    at times ``t_s``; each frame gets the label the filter reported for it (with the lag), the
    last ``lag_s`` of frames the labels of :meth:`~pipeline.place.TemporalFilter.finish`."""
    from pipeline.place import TemporalFilter

    filt = TemporalFilter(list(classes))
    out = np.empty(len(labels), dtype=object)
    for lab, t in zip(labels, t_s, strict=True):
        best, _ = filt.update(str(lab), int(round(float(t) * 1e9)))
        out[filt.frame] = best
    for i, best in filt.finish():
        out[i] = best
    return out.astype(str)


def _fps(t_s: np.ndarray) -> float:
    """Mean frame rate of frames at times ``t_s`` (FILTER_FPS for a single frame)."""
    if len(t_s) < 2 or not t_s[-1] > t_s[0]:
        return FILTER_FPS
    return float((len(t_s) - 1) / (t_s[-1] - t_s[0]))


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angles between unit rows, sign ignored (a vanishing direction has no sign), degrees."""
    return np.degrees(angle_between(a, b, axial=True))


# ---------------------------------------------------------------- the experiment
def _walk(cfg: PlaceEvalConfig, name: str, mapper: Mapper | None = None, **kw) -> WalkFrames:
    walk_config = kw.pop("walk_config", None)
    opts = SimOptions(building=cfg.building, size=tuple(cfg.size), imu="mpu6050-calibrated", **kw)
    frames = render_walk(name, opts, walk_config, cache_dir=cfg.cache_dir, mapper=mapper)
    frames.calibration = with_rig_mask(frames.calibration, cfg.rig_mask)
    return frames


def _method_row(name: str, size: int, ms: np.ndarray) -> dict:
    return {"name": name, "size": size, "ms_median": float(np.median(ms))}


def run(
    cfg: PlaceEvalConfig | None = None,
    progress: Callable[[str], None] | None = None,
    mapper: Mapper | None = None,
) -> dict:
    """Run every experiment; returns the report (JSON-ready, see the module docstring).
    ``mapper`` renders the walks' frames (:func:`pipeline.eval.frames.render_walk`; default
    here, ``omnihelm batch eval place``: on a cluster)."""
    cfg = cfg or PlaceEvalConfig()
    say = progress or (lambda msg: log.info("%s", msg))
    t_start = time.perf_counter()
    say("rendering the walks (cached after the first run)")
    train = _walk(
        cfg, "train", mapper, frames=cfg.train_frames, seed=cfg.train_seed, visit=cfg.train_visit
    )
    stream = _walk(
        cfg,
        "test",
        mapper,
        frames=cfg.test_frames,
        fps=cfg.test_fps,
        seed=cfg.test_seed,
        visit=cfg.test_visit,
    )
    test = stream.subset(cfg.compare_every)
    rot = _walk(cfg, "rotation", mapper, walk="rotation", seed=cfg.test_seed, visit=cfg.test_visit)
    tilt_walk = WalkConfig(pitch_amplitude=cfg.tilt_pitch_deg, roll_amplitude=cfg.tilt_roll_deg)
    tilt = _walk(
        cfg,
        "tilt",
        mapper,
        frames=cfg.tilt_frames,
        seed=cfg.test_seed,
        visit=cfg.test_visit,
        walk_config=tilt_walk,
    )
    t_render = time.perf_counter() - t_start

    say("describing the frames: LIS, Gist, OmniGist")
    lis_train = describe_lis(train, cfg.ns)[0]
    base_train = describe_baselines(train)
    d_train = lis_train + base_train
    lis_stream = describe_lis(stream, cfg.ns)[0]
    d_test = [d.subset(cfg.compare_every) for d in lis_stream] + describe_baselines(test)
    d_rot = describe_lis(rot, cfg.ns)[0] + describe_baselines(rot)

    say("1-NN classification and the temporal filter")
    classes = walk_classes(train, stream, rot, tilt)

    def scored(truth: np.ndarray, pred: np.ndarray, t_s: np.ndarray, row: dict) -> dict:
        row |= scores(truth, pred, classes)
        row["filtered"] = scores(truth, temporal_filter_labels(pred, t_s, classes), classes)
        return row

    methods = []
    for tr, te in zip(d_train, d_test, strict=True):
        pred, _ = nearest_labels(te, tr, train.places)
        ms = np.concatenate([tr.ms, te.ms])
        methods.append(scored(test.places, pred, test.t_s, _method_row(te.name, te.size, ms)))
    stream_rows = []
    for tr, te in zip(lis_train, lis_stream, strict=True):
        pred, _ = nearest_labels(te, tr, train.places)
        stream_rows.append(
            scored(stream.places, pred, stream.t_s, _method_row(te.name, te.size, te.ms))
        )

    say("rotation sweep")
    rotation = {"angles_deg": [10.0 * k for k in range(len(rot))], "place": str(rot.places[0])}
    curves = {}
    for te, ro in zip(d_test, d_rot, strict=True):
        mean_b, std_b = between_place_population(te, test.places, cfg.between_pairs, cfg.seed)
        curves[te.name] = rotation_curve(ro, mean_b, std_b)
    rotation["methods"] = curves
    lis_key = f"lis-n{cfg.lis_n}"
    lis_mean = curves[lis_key]["mean_normalised"]
    rotation["target"] = {
        "descriptor": lis_key,
        "lis": lis_mean,
        "gist": curves["gist"]["mean_normalised"],
        "omnigist": curves["omnigist"]["mean_normalised"],
        "reached": bool(
            lis_mean <= 0.5 * curves["gist"]["mean_normalised"]
            and lis_mean <= 0.5 * curves["omnigist"]["mean_normalised"]
        ),
    }

    say("head tilt: upright prior against the IMU's gravity")
    tilt_rows = []
    truth_up = tilt.up_cam_truth
    # one model, trained on the (nearly upright) training walk with the upright prior, as the
    # helmet's model file is made once; the prior under test is the one of the tilted frames
    tr = next(d for d in lis_train if d.name == lis_key)
    for prior in ("upright", "gravity"):
        (te,), vertical = describe_lis(tilt, (cfg.lis_n,), gravity=prior == "gravity")
        pred, _ = nearest_labels(te, tr, train.places)
        err = _angle_deg(vertical, truth_up)
        found = np.isfinite(err)
        row = scored(tilt.places, pred, tilt.t_s, _method_row(f"{lis_key}-{prior}", te.size, te.ms))
        row["vertical_vp_error_deg_median"] = float(np.median(err[found])) if found.any() else None
        row["vertical_vp_error_deg_p90"] = (
            float(np.percentile(err[found], 90)) if found.any() else None
        )
        row["vertical_vp_found"] = float(np.mean(found))
        tilt_rows.append(row)
    for tr, te in zip(base_train, describe_baselines(tilt), strict=True):
        pred, _ = nearest_labels(te, tr, train.places)
        tilt_rows.append(scored(tilt.places, pred, tilt.t_s, _method_row(te.name, te.size, te.ms)))
    tilt_tilt = np.degrees(
        np.arccos(np.clip(tilt.up_cam_truth @ np.array([0.0, 0.0, -1.0]), -1, 1))
    )

    by_name = {m["name"]: m for m in methods}
    stream_by_name = {m["name"]: m for m in stream_rows}
    stream_fps = _fps(stream.t_s)
    lis_row = by_name[lis_key]
    targets = [
        _target(f"precision {lis_key}, raw 1-NN", lis_row["precision"], ">=", 0.85),
        _target(
            f"precision {lis_key}, temporal filter ({stream_fps:.1f} fps stream)",
            stream_by_name[lis_key]["filtered"]["precision"],
            ">=",
            0.95,
        ),
        _target(
            "rotation: LIS mean / Gist mean",
            lis_mean / curves["gist"]["mean_normalised"],
            "<=",
            0.5,
        ),
        _target(
            "rotation: LIS mean / OmniGist mean",
            lis_mean / curves["omnigist"]["mean_normalised"],
            "<=",
            0.5,
        ),
        _target("LIS size / Gist size", lis_row["size"] / by_name["gist"]["size"], "<=", 0.25),
    ]
    return {
        "config": {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(cfg).items()},
        "classes": list(classes),
        "shares": {
            "train": shares(train.places, classes),
            "test": shares(test.places, classes),
            "paper_train": PAPER_SHARES["train"],
            "paper_test": PAPER_SHARES["test"],
            "frames": {
                "train": len(train),
                "test": len(test),
                "stream": len(stream),
                "tilt": len(tilt),
            },
        },
        "methods": methods,
        "compare_fps": _fps(test.t_s),
        "stream": {"fps": stream_fps, "frames": len(stream), "methods": stream_rows},
        "rotation": rotation,
        "tilt": {
            "head_tilt_deg_median": float(np.median(tilt_tilt)),
            "head_tilt_deg_p90": float(np.percentile(tilt_tilt, 90)),
            "methods": tilt_rows,
        },
        "targets": targets,
        "paper": {"precision_percent": PAPER_PRECISION, "sizes": PAPER_SIZES},
        "seconds": {"render": t_render, "total": time.perf_counter() - t_start},
    }


def _target(what: str, value: float, op: str, bound: float) -> dict:
    ok = value >= bound if op == ">=" else value <= bound
    return {"target": what, "value": float(value), "bound": f"{op} {bound:g}", "reached": bool(ok)}

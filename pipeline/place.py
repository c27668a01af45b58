"""Place classification: a model of training descriptors, 1-NN, a temporal filter, a frame stage.

- :class:`PlaceModel`: training descriptors (float32), their labels, the class names, the
  descriptor's name, n and metric, and the calibration it was made for; saved as ``.npz`` and
  loaded with ``allow_pickle=False`` (see :meth:`PlaceModel.save` for the keys).
- :func:`nearest`: the label of the nearest training descriptor (1-NN, as the paper), exact. For
  L1 the model keeps a uint8 copy of its descriptors (scaled by their maximum / 255) and each
  row's quantization error; one pass over the uint8 rows (a quarter of the memory) gives a lower
  bound of every row's distance, and the float distance is computed only for rows whose bound is
  below the best so far (:func:`pipeline.kernels.place._nearest_l1_quantized`).
- :class:`TemporalFilter`: a hidden Markov model over the place classes, run forward (the
  helmet sees a continuous walk). The hidden place stays with probability ``1 - p_switch`` per
  frame and otherwise moves to any other class alike; the 1-NN label is right with probability
  ``p_hit`` and otherwise any other class alike. The filtered label is the posterior's argmax;
  with the defaults (5 classes) a new place needs 3 frames in a row of its label before the
  filtered label follows, so one or two odd frames never flicker the output. A *place-change
  event* is a frame whose filtered label differs from the previous frame's (the first frame is
  one: the place becomes known).
- :class:`PlaceRecognizer`: image -> lines -> vanishing points -> LIS -> 1-NN -> filter, per frame,
  for the daemon; layout recovery runs on the lines and labels of the frames with ``changed``.
"""

from __future__ import annotations

import json
import os
import time
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline.baselines.omnigist import nearest as _nearest_sector_l2
from pipeline.descriptors import LisDescriber
from pipeline.kernels.place import _nearest_l1, _nearest_l1_quantized, _nearest_l2
from pipeline.lines import BearingTable, LineConfig, LineSet
from pipeline.lis import LisDescriptor, descriptor_size
from pipeline.vanishing import VanishingConfig, VanishingPoints

FORMAT = "omnihelm-place-model"
VERSION = 1
#: metric name -> exact 1-NN kernel ``(train (N, D) float32, query (D,) float32) -> (i, d)``;
#: ``"sector-l2"`` is OmniGist's sum of per-sector L2 distances minimised over the 4 circular
#: sector shifts (:func:`pipeline.baselines.omnigist.nearest`; D must be a multiple of 4)
METRICS = {"l1": _nearest_l1, "l2": _nearest_l2, "sector-l2": _nearest_sector_l2}
#: sectors of the ``"sector-l2"`` metric (OmniGist's default; the model file does not record it)
SECTOR_L2_SECTORS = 4


def quantize(x: np.ndarray, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """``(rint(x / scale) as uint8 clipped to 0..255, sum |x - scale * x8| over the last axis)``;
    the error sums are rounded up by 1e-6 relative plus 1e-9 so that bounds built on them stay
    bounds despite float rounding."""
    x = np.asarray(x, dtype=np.float64)
    x8 = np.clip(np.rint(x / scale), 0, 255).astype(np.uint8)
    err = np.abs(x - scale * x8.astype(np.float64)).sum(axis=-1)
    err = err * (1 + 1e-6) + 1e-9 + 1e-6 * np.abs(x).sum(axis=-1)
    return np.ascontiguousarray(x8), err


class ModelError(ValueError):
    """A place model file that cannot be used (unreadable, malformed, or for another camera)."""


@dataclass(frozen=True)
class PlaceModel:
    """Training descriptors and labels for 1-NN place classification.

    Attributes
    ----------
    descriptors : (N, D) float32
    labels : (N,) int16
        Index into ``classes`` of each descriptor.
    classes : tuple of str
        Class names.
    descriptor : str
        Descriptor name (:data:`pipeline.descriptors.DESCRIPTORS`).
    n : int
        The descriptor's n (LIS rings).
    metric : str
        ``"l1"``, ``"l2"`` or ``"sector-l2"`` (:data:`METRICS`).
    calibration : dict
        The calibration the descriptors were made with
        (:meth:`hal.calibration.Calibration.to_dict`).
    fingerprint : str
        :func:`pipeline.lines.calibration_fingerprint` of it.
    """

    descriptors: np.ndarray
    labels: np.ndarray
    classes: tuple[str, ...]
    descriptor: str
    n: int
    metric: str
    calibration: dict
    fingerprint: str

    def __post_init__(self) -> None:
        d = np.ascontiguousarray(self.descriptors, dtype=np.float32)
        object.__setattr__(self, "descriptors", d)
        object.__setattr__(self, "labels", np.ascontiguousarray(self.labels, dtype=np.int16))
        object.__setattr__(self, "classes", tuple(str(c) for c in self.classes))
        if d.ndim != 2 or d.shape[0] < 1 or d.shape[1] < 1:
            raise ModelError(f"model: descriptors must be (N, D) with N, D >= 1, got {d.shape}")
        if self.labels.shape != (d.shape[0],):
            raise ModelError(f"model: {d.shape[0]} descriptors but {self.labels.size} labels")
        if not self.classes or len(set(self.classes)) != len(self.classes):
            raise ModelError(f"model: class names must be unique and non-empty: {self.classes}")
        if self.labels.min() < 0 or self.labels.max() >= len(self.classes):
            raise ModelError(f"model: labels must index the {len(self.classes)} classes")
        if self.metric not in METRICS:
            raise ModelError(f"model: metric {self.metric!r}: expected one of {sorted(METRICS)}")
        if not np.all(np.isfinite(d)):
            raise ModelError("model: descriptors contain NaN or infinity")
        if self.metric == "sector-l2" and d.shape[1] % SECTOR_L2_SECTORS:
            raise ModelError(
                f"model: metric 'sector-l2' needs a multiple of {SECTOR_L2_SECTORS} values, "
                f"got {d.shape[1]}"
            )
        if self.descriptor == "lis" and d.shape[1] != descriptor_size(self.n):
            raise ModelError(
                f"model: LIS n={self.n} has {descriptor_size(self.n)} values, got {d.shape[1]}"
            )
        if self.metric == "l1" and d.min() >= 0.0:  # uint8 copy for the bounded 1-NN scan
            scale = max(float(d.max()), 1e-12) / 255.0
            d8, err = quantize(d, scale)
            object.__setattr__(self, "_quantized", (scale, d8, err))
        else:
            object.__setattr__(self, "_quantized", None)

    @property
    def size(self) -> int:
        """Descriptor length D."""
        return int(self.descriptors.shape[1])

    def __len__(self) -> int:
        return int(self.descriptors.shape[0])

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the model as ``.npz`` (uncompressed: it loads without a copy of each array).

        Keys: ``format`` ("omnihelm-place-model"), ``version`` (1), ``descriptors`` (N, D)
        float32, ``labels`` (N,) int16, ``classes`` (K,) str, ``descriptor`` str, ``n`` int,
        ``metric`` str, ``calibration`` (JSON text), ``fingerprint`` str. No object arrays, so
        ``np.load(..., allow_pickle=False)`` reads it. Written to a temporary file then renamed.
        """
        p = Path(path)
        tmp = p.with_name(f".{p.name}.tmp.npz")
        try:
            with open(tmp, "wb") as fh:
                np.savez(
                    fh,
                    format=np.array(FORMAT),
                    version=np.array(VERSION),
                    descriptors=self.descriptors,
                    labels=self.labels,
                    classes=np.array(self.classes, dtype=str),
                    descriptor=np.array(self.descriptor),
                    n=np.array(int(self.n)),
                    metric=np.array(self.metric),
                    calibration=np.array(json.dumps(self.calibration, sort_keys=True)),
                    fingerprint=np.array(self.fingerprint),
                )
            os.replace(tmp, p)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> PlaceModel:
        """Read a model written by :meth:`save`.

        Raises
        ------
        ModelError
            Unreadable, not a model file, a missing or malformed key, or another version. One
            line naming the file and what was expected.
        """
        p = Path(path)
        try:
            with np.load(p, allow_pickle=False) as z:
                keys = set(z.files)
                need = {"format", "version", "descriptors", "labels", "classes", "descriptor"}
                need |= {"n", "metric", "calibration", "fingerprint"}
                missing = sorted(need - keys)
                if missing:
                    raise ModelError(f"{p}: not an omnihelm place model: missing {missing}")
                if str(z["format"]) != FORMAT:
                    raise ModelError(f"{p}: format {str(z['format'])!r}: expected {FORMAT!r}")
                if int(z["version"]) != VERSION:
                    raise ModelError(f"{p}: model version {int(z['version'])}: expected {VERSION}")
                arrays = {k: z[k] for k in need}
        except ModelError:
            raise
        except (OSError, ValueError, zipfile.BadZipFile, EOFError, KeyError) as exc:
            raise ModelError(f"{p}: not a readable place model (.npz): {exc}") from None
        try:
            calibration = json.loads(str(arrays["calibration"]))
            if arrays["classes"].dtype.kind != "U":
                raise ValueError("classes are not strings")
            return cls(
                descriptors=arrays["descriptors"],
                labels=arrays["labels"],
                classes=tuple(arrays["classes"].tolist()),
                descriptor=str(arrays["descriptor"]),
                n=int(arrays["n"]),
                metric=str(arrays["metric"]),
                calibration=calibration,
                fingerprint=str(arrays["fingerprint"]),
            )
        except ModelError as exc:
            raise ModelError(f"{p}: {exc}") from None
        except (ValueError, TypeError) as exc:
            raise ModelError(f"{p}: malformed place model: {exc}") from None

    def check_compatible(
        self, *, descriptor: str, n: int, fingerprint: str, what: str = "model"
    ) -> None:
        """Raise :class:`ModelError` unless the model was made with this descriptor, n and
        calibration."""
        if descriptor != self.descriptor or int(n) != self.n:
            raise ModelError(
                f"{what}: made with descriptor {self.descriptor!r} n={self.n}, "
                f"not {descriptor!r} n={n}"
            )
        if fingerprint != self.fingerprint:
            size = self.calibration.get("size")
            raise ModelError(
                f"{what}: made for another calibration ({self.calibration.get('model')} "
                f"{size}, fingerprint {self.fingerprint}), not this one (fingerprint {fingerprint})"
            )


def nearest(model: PlaceModel, descriptor) -> tuple[str, float]:
    """1-NN: the class of the nearest training descriptor and its distance.

    Parameters
    ----------
    model
        The model.
    descriptor
        A :class:`~pipeline.lis.LisDescriptor` (or anything with ``values``) or a (D,) array.

    Returns
    -------
    label : str
    distance : float
        In the model's metric (ties: the first training descriptor).

    Raises
    ------
    ValueError
        The descriptor's length is not the model's.
    """
    i, d = nearest_index(model, descriptor)
    return model.classes[int(model.labels[i])], d


def nearest_index(model: PlaceModel, descriptor) -> tuple[int, float]:
    """Like :func:`nearest`, with the index of the training descriptor."""
    q = np.asarray(getattr(descriptor, "values", descriptor), dtype=np.float32).reshape(-1)
    if q.size != model.size:
        raise ValueError(f"descriptor has {q.size} values, the model's have {model.size}")
    if not np.all(np.isfinite(q)):
        raise ValueError("descriptor contains NaN or infinity")
    q = np.ascontiguousarray(q)
    if model._quantized is not None:
        scale, d8, err = model._quantized
        q8, q_err = quantize(q, scale)
        i, d = _nearest_l1_quantized(model.descriptors, d8, err, scale, q, q8, float(q_err))
    else:
        i, d = METRICS[model.metric](model.descriptors, q)
    return int(i), float(d)


@dataclass(frozen=True)
class FilterConfig:
    """The temporal filter's HMM (see the module docstring).

    ``p_switch`` = 0.02: a place lasts about 50 frames on average (5 s at 10 fps; a doorway is
    crossed in about 1 s, so a door/jamb visit still gets through after 3 frames); ``p_hit`` = 0.6:
    below the 1-NN precision expected on real data (the paper's 72-78 %), so the filter does not
    trust single frames too much.
    """

    p_switch: float = 0.02  #: per-frame probability that the place changes
    p_hit: float = 0.6  #: probability that the 1-NN label is the true place

    def __post_init__(self) -> None:
        if not (0.0 < self.p_switch < 1.0 and 0.0 < self.p_hit < 1.0):
            raise ValueError(f"p_switch and p_hit must be in (0, 1), got {self}")


class TemporalFilter:
    """Forward HMM filter over the place classes (module docstring).

    Parameters
    ----------
    classes
        Class names.
    config
        The HMM's probabilities.
    """

    def __init__(self, classes: Sequence[str], config: FilterConfig = FilterConfig()) -> None:
        self.classes = tuple(classes)
        if not self.classes:
            raise ValueError("TemporalFilter needs at least one class")
        self.config = config
        K = len(self.classes)
        self._index = {c: i for i, c in enumerate(self.classes)}
        if K == 1:
            self._T = np.ones((1, 1))
            self._miss = 0.0
        else:
            ps = config.p_switch
            self._T = np.full((K, K), ps / (K - 1))
            np.fill_diagonal(self._T, 1.0 - ps)
            self._miss = (1.0 - config.p_hit) / (K - 1)
        self.reset()

    def reset(self) -> None:
        """Forget the past: the next frame is a place change."""
        self.posterior = np.full(len(self.classes), 1.0 / len(self.classes))
        self.label: str | None = None

    def update(self, label: str) -> tuple[str, bool]:
        """One frame's 1-NN label -> (filtered label, changed).

        Raises
        ------
        ValueError
            ``label`` is not one of the classes.
        """
        if label not in self._index:
            raise ValueError(f"label {label!r} is not one of the model's classes {self.classes}")
        like = np.full(len(self.classes), self._miss)
        like[self._index[label]] = self.config.p_hit if len(self.classes) > 1 else 1.0
        post = (self.posterior @ self._T) * like
        self.posterior = post / post.sum()
        best = self.classes[int(np.argmax(self.posterior))]
        changed = best != self.label
        self.label = best
        return best, changed


@dataclass(frozen=True)
class PlaceConfig:
    """Tunables of :class:`PlaceRecognizer`: its stages' configs."""

    lines: LineConfig = LineConfig()
    vanishing: VanishingConfig = VanishingConfig()
    filter: FilterConfig = FilterConfig()


@dataclass(frozen=True)
class PlaceResult:
    """One frame through :class:`PlaceRecognizer`.

    Attributes
    ----------
    label : str
        Raw 1-NN class.
    distance : float
        Its L1 distance.
    filtered_label : str
        The temporal filter's class.
    changed : bool
        A place-change event (the filtered label changed; True on the first frame).
    lines, labels, vps, descriptor
        The frame's lines, their classes, vanishing points and LIS.
    timings : dict of str to float
        ``lines_ms``, ``vanishing_ms``, ``describe_ms``, ``nearest_ms``, ``total_ms``.
    """

    label: str
    distance: float
    filtered_label: str
    changed: bool
    lines: LineSet
    labels: np.ndarray
    vps: VanishingPoints
    descriptor: LisDescriptor
    timings: dict[str, float] = field(default_factory=dict)


class PlaceRecognizer:
    """The frame-by-frame place stage: image -> LIS -> 1-NN -> temporal filter.

    Parameters
    ----------
    model
        A LIS :class:`PlaceModel` made for ``table``'s calibration.
    table
        The camera's :class:`~pipeline.lines.BearingTable`.
    config
        Stage tunables.
    clock
        Seconds counter for the timings (injectable for tests).

    Raises
    ------
    ModelError
        The model is not a LIS model or was made for another calibration.
    """

    def __init__(
        self,
        model: PlaceModel,
        table: BearingTable,
        config: PlaceConfig = PlaceConfig(),
        *,
        clock=time.perf_counter,
    ) -> None:
        model.check_compatible(descriptor="lis", n=model.n, fingerprint=table.fingerprint)
        self.model = model
        self.table = table
        self.config = config
        self.clock = clock
        self.describer = LisDescriber(
            table, model.n, lines=config.lines, vanishing=config.vanishing, clock=clock
        )
        self.filter = TemporalFilter(model.classes, config.filter)

    def warm_up(self) -> None:
        """Compile every kernel (a blank frame through the stages, then a fresh filter): the
        daemon calls it before it reports ready, so the first frame has no compile stall."""
        w, h = self.table.size
        self.update(np.zeros((h, w), np.uint8))
        self.filter.reset()

    def update(self, image: np.ndarray, gravity_cam=None) -> PlaceResult:
        """Process one frame.

        Parameters
        ----------
        image : (H, W) uint8
            The frame (the calibration's size).
        gravity_cam : (3,) float, optional
            The vertical in the camera frame, if an IMU gives it.

        Raises
        ------
        ValueError
            Wrong image size or type, bad ``gravity_cam``.
        """
        t0 = self.clock()
        fr = self.describer.frame(image, gravity_cam)
        t1 = self.clock()
        label, distance = nearest(self.model, fr.descriptor)
        t2 = self.clock()
        filtered, changed = self.filter.update(label)
        timings = dict(fr.timings)
        timings["nearest_ms"] = 1e3 * (t2 - t1)
        timings["total_ms"] = 1e3 * (self.clock() - t0)
        return PlaceResult(
            label=label,
            distance=distance,
            filtered_label=filtered,
            changed=changed,
            lines=fr.lines,
            labels=fr.labels,
            vps=fr.vps,
            descriptor=fr.descriptor,
            timings=timings,
        )


def warm_up() -> None:
    """Compile the 1-NN kernels (the daemon calls it before reporting ready)."""
    train = np.zeros((2, 4), np.float32)
    q = np.zeros(4, np.float32)
    for kernel in METRICS.values():
        kernel(train, q)
    t8, err = quantize(train, 1.0)
    q8, q_err = quantize(q, 1.0)
    _nearest_l1_quantized(train, t8, err, 1.0, q, q8, float(q_err))


__all__ = [
    "METRICS",
    "FilterConfig",
    "ModelError",
    "PlaceConfig",
    "PlaceModel",
    "PlaceRecognizer",
    "PlaceResult",
    "TemporalFilter",
    "nearest",
    "nearest_index",
    "warm_up",
]

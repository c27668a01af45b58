"""Place classification: a model of training descriptors, 1-NN, a temporal filter, a frame stage.

- :class:`PlaceModel`: training descriptors (float32), their labels, the class names, the
  descriptor's name, n and metric, the calibration it was made for and the settings of the lines,
  vanishing points and LIS it was made with (a model used with others is refused, naming the
  setting); a LIS model also records its band of elevations and its camera's field of view, and
  classifies the frames of any camera that sees enough of the band, on the rings both cameras
  see (:meth:`PlaceModel.check_compatible`, :meth:`PlaceModel.for_camera`);
  saved as ``.npz`` and loaded with ``allow_pickle=False`` (see :meth:`PlaceModel.save`
  for the keys).
- :func:`nearest`: the label of the nearest training descriptor (1-NN, as the paper), exact. For
  L1 the model keeps a uint8 copy of its descriptors (scaled by their maximum / 255) and each
  row's quantization error; one pass over the uint8 rows (a quarter of the memory) gives a lower
  bound of every row's distance, and the float distance is computed only for rows whose bound is
  below the best so far (:func:`pipeline.kernels.place._nearest_l1_quantized`).
- :class:`TemporalFilter`: a hidden Markov model over the place classes with per-class dwell
  times in seconds and moves between neighbouring classes (a door sits between a corridor and a
  room), driven by the frames' times, smoothed with a short fixed lag (0.5 s) so that a door
  crossed in 1-2 s is not swallowed. A *place-change event* is a frame whose reported label
  differs from the previous frame's (the first frame is one: the place becomes known).
- :class:`PlaceRecognizer`: image -> lines -> vanishing points -> LIS -> 1-NN -> filter, per frame,
  for the daemon; layout recovery runs on the lines and labels of the frames with ``changed``.
"""

from __future__ import annotations

import dataclasses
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
from pipeline.lis import (
    LisConfig,
    LisDescriptor,
    check_field_of_view,
    descriptor_size,
    field_of_view,
    overlap_rings,
    quadrant_shifts,
    restrict_rings,
)
from pipeline.tunables import check_ranges, tunable
from pipeline.vanishing import VanishingConfig, VanishingPoints

FORMAT = "omnihelm-place-model"
#: 2: the model records the settings its descriptors were made with (``settings``); 3: the LIS
#: turned to its Manhattan reference and compared over its quadrant shifts (``quadrant-l1``)
VERSION = 4


def _nearest_quadrant_l1(train: np.ndarray, query: np.ndarray) -> tuple[int, float]:
    """1-NN of a LIS under :func:`pipeline.lis.distance`: the L1 scan for the query turned by
    0..3 quadrants, the smallest (ties: the smaller turn, then the first row)."""
    best_i, best = -1, np.inf
    for qk in quadrant_shifts(query):
        i, d = _nearest_l1(train, np.ascontiguousarray(qk, dtype=np.float32))
        if d < best:
            best_i, best = i, d
    return best_i, best


#: metric name -> exact 1-NN kernel ``(train (N, D) float32, query (D,) float32) -> (i, d)``;
#: ``"quadrant-l1"`` is the LIS's L1 minimised over its 4 quadrant shifts
#: (:func:`pipeline.lis.distance`; a LIS model's metric); ``"sector-l2"`` is OmniGist's sum of
#: per-sector L2 distances minimised over the 4 circular sector shifts
#: (:func:`pipeline.baselines.omnigist.nearest`; D must be a multiple of 4)
METRICS = {
    "l1": _nearest_l1,
    "quadrant-l1": _nearest_quadrant_l1,
    "l2": _nearest_l2,
    "sector-l2": _nearest_sector_l2,
}
#: the metrics scanned with the uint8 lower bound (:func:`pipeline.place.quantize`)
L1_METRICS = ("l1", "quadrant-l1")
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
        ``"l1"``, ``"quadrant-l1"`` (a LIS model's), ``"l2"`` or ``"sector-l2"``
        (:data:`METRICS`).
    calibration : dict
        The calibration the descriptors were made with
        (:meth:`hal.calibration.Calibration.to_dict`).
    fingerprint : str
        :meth:`hal.calibration.Calibration.fingerprint` of it.
    settings : dict of str to dict
        The settings the descriptors were made with, by configuration section
        (:meth:`PlaceConfig.model_settings`: ``lines``, ``place.vanishing``, ``place.lis``; empty
        for a descriptor that uses none of them); :meth:`check_settings` compares them.
    elevation_deg : (lo, hi) or None
        A LIS model's band of elevations, degrees (:attr:`pipeline.lis.LisConfig.elevation_deg`
        resolved): every camera bins its frames there.
    field_of_view : (lo, hi) or None
        The training camera's :func:`pipeline.lis.field_of_view`, degrees.

    A LIS model with ``elevation_deg`` classifies the frames of any camera that sees enough of
    the band (:meth:`check_compatible`), on the rings both cameras see (:meth:`for_camera`);
    one without (made in code) only its own
    calibration's. The other descriptors (image crops, not bearings) only their calibration's.

    Made with :meth:`from_describer` (the describer's labelled descriptors: every caller, so
    what a model records comes from one place); field by field only by :meth:`load` and by the
    tests of the fields' checks.
    """

    descriptors: np.ndarray
    labels: np.ndarray
    classes: tuple[str, ...]
    descriptor: str
    n: int
    metric: str
    calibration: dict
    fingerprint: str
    settings: dict = field(default_factory=dict)
    elevation_deg: tuple[float, float] | None = None
    field_of_view: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        for name in ("elevation_deg", "field_of_view"):
            band = getattr(self, name)
            if band is None:
                continue
            try:
                lo, hi = (float(x) for x in band)
            except (TypeError, ValueError):
                raise ModelError(f"model: {name} must be (lo, hi) degrees, got {band!r}") from None
            if not -90.0 <= lo < hi <= 90.0:
                raise ModelError(f"model: {name} must be -90 <= lo < hi <= 90, got {lo}, {hi}")
            object.__setattr__(self, name, (lo, hi))
        if self.elevation_deg is not None and self.descriptor != "lis":
            raise ModelError(f"model: elevation_deg is a LIS model's, not {self.descriptor!r}'s")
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
        if self.descriptor == "lis" and self.metric != "quadrant-l1":
            raise ModelError(
                f"model: a LIS compares with metric 'quadrant-l1' (its quadrant shifts), "
                f"not {self.metric!r}"
            )
        if self.metric in L1_METRICS and d.min() >= 0.0:  # uint8 copy for the bounded 1-NN scan
            scale = max(float(d.max()), 1e-12) / 255.0
            d8, err = quantize(d, scale)
            object.__setattr__(self, "_quantized", (scale, d8, err))
        else:
            object.__setattr__(self, "_quantized", None)

    @classmethod
    def from_describer(
        cls, describer, descriptors, names: Sequence[str], calibration
    ) -> PlaceModel:
        """The model of ``descriptors`` (N, D), made by ``describer`` from frames of
        ``calibration``'s camera (a :class:`hal.calibration.Calibration`), each labelled with its
        class name in ``names`` (N,).

        Everything else the model records is the describer's and the calibration's, so that it
        cannot differ between the callers (the trainer, the simulated helmet's default model,
        the evals): ``classes`` the sorted names (``labels`` index them); ``descriptor``, ``n``
        and ``metric`` the describer's ``name``, ``n`` and ``metric``; ``calibration`` and
        ``fingerprint`` the calibration's :meth:`~hal.calibration.Calibration.to_dict` and
        :meth:`~hal.calibration.Calibration.fingerprint`; for a
        :class:`~pipeline.descriptors.LisDescriber`, ``settings`` its lines', vanishing points'
        and grid's settings (:meth:`PlaceConfig.model_settings` of them, the grid as it was set:
        an ``elevation_deg`` of None, the camera's own field of view, stays None to compare with
        ``[place.lis]``), ``elevation_deg`` its band (resolved) and ``field_of_view`` its
        camera's; for the other describers (which use none of these settings) no settings and no
        band.

        Raises
        ------
        ModelError
            No descriptor, not one name per descriptor, descriptors not of the describer's size,
            a describer whose bearing table is of another calibration, or a field's own check
            (:class:`PlaceModel`).
        """
        values = np.asarray(descriptors, dtype=np.float32)
        names = [str(c) for c in names]
        if values.ndim != 2 or len(values) < 1:
            raise ModelError(f"model: descriptors must be (N, D) with N >= 1, got {values.shape}")
        if len(names) != len(values):
            raise ModelError(f"model: {len(values)} descriptors but {len(names)} class names")
        if values.shape[1] != int(describer.size):
            raise ModelError(
                f"model: a {describer.name} describer makes {describer.size} values, "
                f"the descriptors have {values.shape[1]}"
            )
        fingerprint = calibration.fingerprint()
        table = getattr(describer, "table", None)
        if table is not None and table.fingerprint and table.fingerprint != fingerprint:
            raise ModelError(
                f"model: the describer's camera (fingerprint {table.fingerprint}) is not the "
                f"calibration's (fingerprint {fingerprint})"
            )
        settings, bands = {}, {}
        if isinstance(describer, LisDescriber):
            made = PlaceConfig(
                lines=describer.line_config,
                vanishing=describer.vanishing_config,
                lis=describer.lis_setting,
            )
            settings = made.model_settings()
            bands = {
                "elevation_deg": describer.config.elevation_deg,
                "field_of_view": describer.field_of_view,
            }
        classes = sorted(set(names))
        index = {c: i for i, c in enumerate(classes)}
        return cls(
            descriptors=values,
            labels=np.array([index[c] for c in names], np.int16),
            classes=tuple(classes),
            descriptor=str(describer.name),
            n=int(describer.n),
            metric=str(describer.metric),
            calibration=calibration.to_dict(),
            fingerprint=fingerprint,
            settings=settings,
            **bands,
        )

    @property
    def size(self) -> int:
        """Descriptor length D."""
        return int(self.descriptors.shape[1])

    def __len__(self) -> int:
        return int(self.descriptors.shape[0])

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the model as ``.npz`` (uncompressed: it loads without a copy of each array).

        Keys: ``format`` ("omnihelm-place-model"), ``version`` (4), ``descriptors`` (N, D)
        float32, ``labels`` (N,) int16, ``classes`` (K,) str, ``descriptor`` str, ``n`` int,
        ``metric`` str, ``calibration`` (JSON text), ``fingerprint`` str, ``settings`` (JSON
        text), ``elevation_deg`` and ``field_of_view`` ((2,) float64 degrees, (0,) for None).
        No object arrays, so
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
                    settings=np.array(json.dumps(self.settings, sort_keys=True)),
                    elevation_deg=_band_array(self.elevation_deg),
                    field_of_view=_band_array(self.field_of_view),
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
            Unreadable, not a model file, a missing or malformed key, or another version (a
            version-1 model, which does not record its settings, is told to be made again). One
            line naming the file and what was expected.
        """
        p = Path(path)
        try:
            with np.load(p, allow_pickle=False) as z:
                keys = set(z.files)
                need = {"format", "version", "descriptors", "labels", "classes", "descriptor"}
                need |= {"n", "metric", "calibration", "fingerprint", "settings"}
                need |= {"elevation_deg", "field_of_view"}
                base = {"format", "version"}
                missing = sorted(base - keys)
                if missing:
                    raise ModelError(f"{p}: not an omnihelm place model: missing {missing}")
                if str(z["format"]) != FORMAT:
                    raise ModelError(f"{p}: format {str(z['format'])!r}: expected {FORMAT!r}")
                version = int(z["version"])
                if version == 1:
                    raise ModelError(
                        f"{p}: a version-1 place model, which does not record the settings of "
                        f"its lines, vanishing points and descriptor; make it again with "
                        f"omnihelm train (version {VERSION})"
                    )
                if version == 2:
                    raise ModelError(
                        f"{p}: a version-2 place model, whose LIS are turned to the arc of most "
                        f"vertical edges; this LIS turns to the room's horizontal vanishing "
                        f"points and compares over its quadrant shifts: make it again with "
                        f"omnihelm train (version {VERSION})"
                    )
                if version == 3:
                    raise ModelError(
                        f"{p}: a version-3 place model, whose LIS bins image radii of one "
                        f"camera; this LIS bins elevations of the bearings, for any camera: "
                        f"make it again with omnihelm train (version {VERSION})"
                    )
                if version != VERSION:
                    raise ModelError(f"{p}: model version {version}: expected {VERSION}")
                missing = sorted(need - keys)
                if missing:
                    raise ModelError(f"{p}: not an omnihelm place model: missing {missing}")
                arrays = {k: z[k] for k in need}
        except ModelError:
            raise
        except (OSError, ValueError, zipfile.BadZipFile, EOFError, KeyError) as exc:
            raise ModelError(f"{p}: not a readable place model (.npz): {exc}") from None
        try:
            calibration = json.loads(str(arrays["calibration"]))
            settings = json.loads(str(arrays["settings"]))
            if not isinstance(settings, dict) or not all(
                isinstance(v, dict) for v in settings.values()
            ):
                raise ValueError("settings are not tables of values")
            settings = _settings_as_made(settings)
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
                settings=settings,
                elevation_deg=_band_tuple(arrays["elevation_deg"]),
                field_of_view=_band_tuple(arrays["field_of_view"]),
            )
        except ModelError as exc:
            raise ModelError(f"{p}: {exc}") from None
        except (ValueError, TypeError) as exc:
            raise ModelError(f"{p}: malformed place model: {exc}") from None

    def check_compatible(
        self,
        *,
        descriptor: str,
        n: int,
        fingerprint: str,
        field_of_view: tuple[float, float] | None = None,
        what: str = "model",
    ) -> None:
        """Raise :class:`ModelError` unless the model can classify this camera's frames: made
        with this descriptor and n, and either a LIS band (``elevation_deg``) of which this
        camera's ``field_of_view`` (degrees, :func:`pipeline.lis.field_of_view`) and the
        model's own camera's both see enough (:func:`pipeline.lis.check_field_of_view`: rings
        spanning :data:`pipeline.lis.MIN_OVERLAP_DEG`; whatever the calibration: the model then
        classifies on the rings both see, :meth:`for_camera`), or this calibration
        (``fingerprint``)."""
        if descriptor != self.descriptor or int(n) != self.n:
            raise ModelError(
                f"{what}: made with descriptor {self.descriptor!r} n={self.n}, "
                f"not {descriptor!r} n={n}"
            )
        if self.elevation_deg is not None and field_of_view is not None:
            why = check_field_of_view(self.elevation_deg, self.n, field_of_view, self.field_of_view)
            if why is None:
                return
            raise ModelError(
                f"{what}: {why}: make a model through this camera (omnihelm train), or set "
                f"[place.lis] elevation_deg to a band both cameras see"
            )
        if fingerprint != self.fingerprint:
            size = self.calibration.get("size")
            raise ModelError(
                f"{what}: made for another calibration ({self.calibration.get('model')} "
                f"{size}, fingerprint {self.fingerprint}), not this one (fingerprint {fingerprint})"
            )

    def for_camera(self, field_of_view: tuple[float, float] | None) -> tuple[PlaceModel, tuple]:
        """``(model, rings)``: this model on the rings ``[k0, k1)`` of its band that its own
        camera and a camera of ``field_of_view`` (degrees) both see
        (:func:`pipeline.lis.overlap_rings`), its descriptors restricted to them and normalised
        over them (:func:`pipeline.lis.restrict_rings`), to compare with that camera's frames
        binned on the same rings (:class:`pipeline.descriptors.LisDescriber`'s ``rings``).
        Itself and ``(0, n)`` when both see every ring, or for a model without a band. Call
        :meth:`check_compatible` first (an overlap too small is not refused here)."""
        if self.elevation_deg is None:
            return self, (0, self.n)
        rings = overlap_rings(self.elevation_deg, self.n, self.field_of_view, field_of_view)
        if rings == (0, self.n) or rings[0] == rings[1]:
            return self, rings
        values = restrict_rings(self.descriptors, self.n, rings).astype(np.float32)
        return dataclasses.replace(self, descriptors=values), rings

    def check_settings(self, config: PlaceConfig, what: str = "model") -> None:
        """Raise :class:`ModelError` naming the first setting the model was made with that
        ``config`` (the stage's settings here) sets otherwise: the descriptors would not
        compare. Exact equality (what may differ and still match is not known yet)."""
        now = _plain(config.model_settings())
        for section, values in sorted(_plain(self.settings).items()):
            current = now.get(section, {})
            for key, value in sorted(values.items()):
                if key not in current or current[key] != value:
                    here = json.dumps(current[key]) if key in current else "not a setting"
                    raise ModelError(
                        f"{what}: made with [{section}] {key} = {json.dumps(value)}, but it is "
                        f"{here} here: set it back, or make the model again with these "
                        "settings (omnihelm train)"
                    )


#: settings added after models were saved without them, by section: the value every model that
#: does not record one was made with (``[place.lis] binning``: the hard bins of the paper until
#: the soft bins, docs/place.md), so that :meth:`PlaceModel.check_settings` refuses such a model
#: under the new default instead of reading it as made with it
SETTINGS_BEFORE: dict[str, dict] = {"place.lis": {"binning": "hard"}}


def _settings_as_made(settings: dict) -> dict:
    """``settings`` of a loaded model with :data:`SETTINGS_BEFORE` filled in where a section
    it records lacks the key (a new dict)."""
    out = {section: dict(values) for section, values in settings.items()}
    for section, defaults in SETTINGS_BEFORE.items():
        if section in out:
            for key, value in defaults.items():
                out[section].setdefault(key, value)
    return out


def _band_array(band: tuple[float, float] | None) -> np.ndarray:
    return np.zeros(0) if band is None else np.asarray(band, dtype=np.float64)


def _band_tuple(a: np.ndarray) -> tuple[float, float] | None:
    a = np.asarray(a, dtype=np.float64).reshape(-1)
    if a.size == 0:
        return None
    if a.size != 2:
        raise ValueError(f"a band is (lo, hi), got {a.size} values")
    return (float(a[0]), float(a[1]))


def _plain(doc: dict) -> dict:
    """``doc`` as its JSON text reads back (tuples as lists), to compare with a loaded model's."""
    return json.loads(json.dumps(doc, sort_keys=True))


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
        In the model's metric (ties: the first training descriptor; ``quadrant-l1``: the
        smaller turn first).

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
        turns = quadrant_shifts(q) if model.metric == "quadrant-l1" else q[None]
        i, d = -1, np.inf
        for qk in turns:  # ties: the smaller turn, then the first row (as the plain kernels)
            qk = np.ascontiguousarray(qk, dtype=np.float32)
            q8, q_err = quantize(qk, scale)
            ik, dk = _nearest_l1_quantized(model.descriptors, d8, err, scale, qk, q8, float(q_err))
            if dk < d:
                i, d = ik, dk
    else:
        i, d = METRICS[model.metric](model.descriptors, q)
    return int(i), float(d)


@dataclass(frozen=True)
class FilterConfig:
    """The temporal filter's hidden Markov model (see :class:`TemporalFilter`; ``[place.filter]``
    of the configuration); times in seconds, so one config serves any frame rate. Chosen for the
    simulator's buildings and their five classes; a model with other classes: list their dwell
    times and neighbours.

    Attributes
    ----------
    dwell_s
        ``(class, mean time spent in it per visit, s)`` pairs (TOML: ``[["door", 1.5], ...]`` or
        a table ``{door = 1.5, ...}``). A doorway is crossed in 1-2 s (the issue), hence 1.5 s;
        rooms 10 s, corridors 20 s, stairs and lifts 15 s (a flight of stairs or a lift ride).
        Classes not listed (a user's own model) get ``default_dwell_s``.
    default_dwell_s
        Mean dwell of an unlisted class, s (10).
    neighbours
        Unordered pairs of classes one can walk directly between: a door sits between a corridor
        and a room or a stairwell; corridors lead to stairs and lifts. Leaving a class, the next
        class is one of its neighbours (alike), or with relative weight ``leak`` any other (a
        door not seen, a map the defaults do not know). A class with no listed neighbour leads
        to every other class alike.
    leak
        Weight of a non-neighbour destination against a neighbour's 1 (0.05).
    p_hit
        Probability (0..1) that the 1-NN label is the true place (otherwise any other class
        alike): 0.7, below the 1-NN precision on the simulated walks (93 %), near the paper's
        real data (72-78 %), so that two odd frames in a row do not flip a long stay.
    lag_s
        Fixed lag of the smoother, s: the label reported at time ``t`` is the place at (at
        most) ``t - lag_s`` given the frames up to ``t``. 0 = the causal forward filter. 0.5 s
        lets a 1-2 s door visit be seen from its first frames, at half a second of delay.
    default_fps
        Frame rate assumed when :meth:`TemporalFilter.update` gets no time, frames/s (10: the
        simulated helmet's).
    """

    dwell_s: tuple[tuple[str, float], ...] = tunable(
        (
            ("corridor", 20.0),
            ("room", 10.0),
            ("door", 1.5),
            ("stairs", 15.0),
            ("elevator", 15.0),
        ),
        gt=0,
    )
    default_dwell_s: float = tunable(10.0, gt=0)
    neighbours: tuple[tuple[str, str], ...] = (
        ("door", "corridor"),
        ("door", "room"),
        ("door", "stairs"),
        ("corridor", "stairs"),
        ("corridor", "elevator"),
    )
    leak: float = tunable(0.05, ge=0)
    p_hit: float = tunable(0.7, gt=0, lt=1)
    lag_s: float = tunable(0.5, ge=0)
    default_fps: float = tunable(10.0, gt=0)

    def __post_init__(self) -> None:
        check_ranges(self)

    def generator(self, classes: Sequence[str]) -> np.ndarray:
        """The continuous-time transition rates ``Q`` (K, K), 1/s, of ``classes``: leave class
        ``i`` at rate ``1 / dwell_i``, towards ``j`` in proportion to the neighbour weights; rows
        sum to 0. ``expm(Q dt)`` is the transition matrix over ``dt`` seconds."""
        K = len(classes)
        dwell = dict(self.dwell_s)
        pairs = {frozenset(p) for p in self.neighbours}
        Q = np.zeros((K, K))
        for i, a in enumerate(classes):
            if K == 1:
                break
            w = np.array([1.0 if frozenset((a, b)) in pairs else self.leak for b in classes])
            w[i] = 0.0
            if not any(frozenset((a, b)) in pairs for b in classes if b != a) or w.sum() == 0:
                w = np.ones(K)
                w[i] = 0.0
            Q[i] = w / w.sum() / dwell.get(a, self.default_dwell_s)
            Q[i, i] = -Q[i].sum()
        return Q


def _expm(A: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring of a 12-term Taylor series (K <= ~20: a
    generator times a frame interval has a small norm, so two or three squarings)."""
    s = max(0, int(np.ceil(np.log2(max(float(np.abs(A).sum(axis=1).max()), 1e-300)))) + 1)
    A = A / 2.0**s
    E = np.eye(len(A))
    term = np.eye(len(A))
    for k in range(1, 13):
        term = term @ A / k
        E = E + term
    for _ in range(s):
        E = E @ E
    return E


class TemporalFilter:
    """Fixed-lag HMM smoother over the place classes, driven by the frames' times.

    The hidden place is a continuous-time Markov chain (:meth:`FilterConfig.generator`: per-class
    dwell times in seconds, moves between neighbouring classes), so the transition matrix over a
    frame interval ``dt`` is ``expm(Q dt)`` and the filter behaves the same at 5 or 30 fps or with
    dropped frames. Each frame's 1-NN label is an observation (right with probability ``p_hit``).
    The forward pass runs frame by frame; the label returned by :meth:`update` is the posterior
    argmax of the oldest frame at most ``lag_s`` old, smoothed with the frames after it (a
    backward pass over at most ``lag_s`` of frames), so the delay never exceeds ``lag_s`` (at
    5 fps and 0.5 s it is 0.4 s). A *place-change event* is an update whose label differs from
    the previous update's (the first update is one: the place becomes known).

    Attributes
    ----------
    posterior : (K,) float64
        The reported frame's class probabilities.
    label : str or None
        The last reported label.
    frame : int
        Index (from 0 since :meth:`reset`) of the frame the last label is for.

    Parameters
    ----------
    classes
        Class names.
    config
        The model (:class:`FilterConfig`).
    """

    def __init__(self, classes: Sequence[str], config: FilterConfig = FilterConfig()) -> None:
        self.classes = tuple(classes)
        if not self.classes:
            raise ValueError("TemporalFilter needs at least one class")
        self.config = config
        K = len(self.classes)
        self._index = {c: i for i, c in enumerate(self.classes)}
        self._Q = config.generator(self.classes)
        if K == 1:
            self._emit = np.ones((1, 1))
        else:  # _emit[o] = P(observed o | each hidden class)
            self._emit = np.full((K, K), (1.0 - config.p_hit) / (K - 1))
            np.fill_diagonal(self._emit, config.p_hit)
        self._cache: dict[int, np.ndarray] = {}
        self.reset()

    def reset(self) -> None:
        """Forget the past: the next frame is a place change."""
        K = len(self.classes)
        self.posterior = np.full(K, 1.0 / K)
        self.label: str | None = None
        self.frame = -1
        self._alpha = np.full(K, 1.0 / K)
        self._t: float | None = None
        self._count = 0
        # the frames not yet older than the lag, and the reported one: (t_s, obs, P_in, alpha)
        self._buffer: list[tuple[float, int, np.ndarray, np.ndarray]] = []
        self._first = 0  # frame index of self._buffer[0]

    def _transition(self, dt: float) -> np.ndarray:
        key = int(round(dt * 1e4))  # 0.1 ms steps: frame intervals repeat, so this caches well
        P = self._cache.get(key)
        if P is None:
            P = _expm(self._Q * (key * 1e-4))
            if len(self._cache) < 256:
                self._cache[key] = P
        return P

    def update(self, label: str, t_ns: int | None = None) -> tuple[str, bool]:
        """One frame's 1-NN label -> (smoothed label of the frame up to ``lag_s`` ago, changed).

        Parameters
        ----------
        label
            The frame's 1-NN class.
        t_ns
            The frame's time, ns (any epoch, non-decreasing); None: ``1 / default_fps`` after
            the previous frame.

        Raises
        ------
        ValueError
            ``label`` is not one of the classes, or ``t_ns`` goes back in time.
        """
        if label not in self._index:
            raise ValueError(f"label {label!r} is not one of the model's classes {self.classes}")
        if t_ns is None:
            t = 0.0 if self._t is None else self._t + 1.0 / self.config.default_fps
        else:
            t = float(t_ns) * 1e-9
            if self._t is not None and t < self._t:
                raise ValueError(
                    f"t_ns {t_ns} is before the previous frame's ({self._t * 1e9:.0f})"
                )
        obs = self._index[label]
        P = self._transition(0.0 if self._t is None else t - self._t)
        alpha = (self._alpha @ P) * self._emit[obs]
        self._alpha = alpha / alpha.sum()
        self._t = t
        self._buffer.append((t, obs, P, self._alpha))
        self._count += 1
        # the reported frame: the oldest at most lag_s old (never one before the last reported)
        target = max(0, self.frame - self._first)
        while (
            target < len(self._buffer) - 1
            and t - self._buffer[target][0] > self.config.lag_s + 1e-9
        ):
            target += 1
        self._buffer = self._buffer[target:]
        self._first += target
        return self._report(0)

    def _smoothed(self, k: int) -> np.ndarray:
        """Class posterior of buffered frame ``k`` given every buffered frame (backward pass)."""
        beta = np.ones(len(self.classes))
        for j in range(len(self._buffer) - 1, k, -1):
            _, obs, P, _ = self._buffer[j]
            beta = P @ (self._emit[obs] * beta)
            beta /= beta.sum()
        post = self._buffer[k][3] * beta
        return post / post.sum()

    def _report(self, k: int) -> tuple[str, bool]:
        self.posterior = self._smoothed(k)
        best = self.classes[int(np.argmax(self.posterior))]
        changed = best != self.label
        self.label = best
        self.frame = self._first + k
        return best, changed

    def finish(self) -> list[tuple[int, str]]:
        """At the end of a stream: ``(frame index, smoothed label)`` of the frames not reported
        yet (the last ``lag_s``), given every frame; :attr:`label` ends as the last frame's."""
        out = []
        for k in range(self.frame - self._first + 1, len(self._buffer)):
            out.append((self._first + k, self._report(k)[0]))
        return out


@dataclass(frozen=True)
class PlaceConfig:
    """Tunables of :class:`PlaceRecognizer`: its stages' configs (``[place]`` of the
    configuration; each part its own table).

    Attributes
    ----------
    lines
        Line extraction (:class:`pipeline.lines.LineConfig`), the ``[lines]`` section (layout
        recovery reuses the place stage's lines).
    vanishing
        Vanishing points and line classes (:class:`pipeline.vanishing.VanishingConfig`),
        ``[place.vanishing]``.
    lis
        The descriptor's grid (:class:`pipeline.lis.LisConfig`), ``[place.lis]``; its ``n``
        must be the place model's.
    filter
        The temporal filter (:class:`FilterConfig`), ``[place.filter]``.

    A place model records ``lines``, ``vanishing`` and ``lis`` (:meth:`model_settings`); the
    filter works on labels and may differ.
    """

    lines: LineConfig = LineConfig()
    vanishing: VanishingConfig = VanishingConfig()
    lis: LisConfig = LisConfig()
    filter: FilterConfig = FilterConfig()

    def model_settings(self) -> dict[str, dict]:
        """What a LIS place model's descriptors depend on, by configuration section:
        ``{"lines": ..., "place.vanishing": ..., "place.lis": ...}`` (each the dataclass's
        fields)."""
        return {
            "lines": dataclasses.asdict(self.lines),
            "place.vanishing": dataclasses.asdict(self.vanishing),
            "place.lis": dataclasses.asdict(self.lis),
        }

    def for_model(self, model: PlaceModel) -> PlaceConfig:
        """These settings with a LIS model's band of elevations (``[place.lis] elevation_deg``):
        every camera bins its frames where the model's were binned. Unchanged for a model
        without a band."""
        if model.elevation_deg is None:
            return self
        lis = dataclasses.replace(self.lis, elevation_deg=model.elevation_deg)
        return dataclasses.replace(self, lis=lis)

    def describer(
        self, table: BearingTable, *, rings: tuple[int, int] | None = None, clock=time.perf_counter
    ) -> LisDescriber:
        """The LIS describer of these settings for ``table``'s camera (``rings``: the rings a
        model and the camera both see, :meth:`PlaceModel.for_camera`; None: the camera's)."""
        return LisDescriber(
            table,
            self.lis.n,
            lines=self.lines,
            vanishing=self.vanishing,
            lis=self.lis,
            rings=rings,
            clock=clock,
        )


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
        The temporal filter's class: the place up to ``FilterConfig.lag_s`` (0.5 s) ago, smoothed.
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
        A LIS :class:`PlaceModel` made for ``table``'s calibration, or with a band of elevations
        of which ``table``'s field of view sees enough (:meth:`PlaceModel.check_compatible`);
        :attr:`model` is then the model on the rings both see (:meth:`PlaceModel.for_camera`),
        :attr:`rings` those rings.
    table
        The camera's :class:`~pipeline.lines.BearingTable`.
    config
        Stage tunables; the lines', vanishing points' and LIS's must be the model's.
    clock
        Seconds counter for the timings (injectable for tests).

    Raises
    ------
    ModelError
        The model is not a LIS model, needs elevations this camera does not see (or, without a
        band, was made for another calibration), or was made with other settings (the message
        names the first that differs).
    """

    def __init__(
        self,
        model: PlaceModel,
        table: BearingTable,
        config: PlaceConfig = PlaceConfig(),
        *,
        clock=time.perf_counter,
    ) -> None:
        fov = field_of_view(table)
        model.check_compatible(
            descriptor="lis", n=model.n, fingerprint=table.fingerprint, field_of_view=fov
        )
        model.check_settings(config)
        # a camera that sees part of the model's band: both on the rings both see
        model, self.rings = model.for_camera(fov)
        self.model = model
        self.table = table
        self.config = config
        self.clock = clock
        # the model's n and band: a model made in code records no settings, and check_settings
        # has held [place.lis] to the model's when it does; the band is the training camera's
        lis = config.for_model(model).lis
        self.describer = LisDescriber(
            table,
            model.n,
            lines=config.lines,
            vanishing=config.vanishing,
            lis=lis,
            rings=self.rings,
            clock=clock,
        )
        self.filter = TemporalFilter(model.classes, config.filter)

    def update(self, image: np.ndarray, gravity_cam=None, t_ns: int | None = None) -> PlaceResult:
        """Process one frame.

        Parameters
        ----------
        image : (H, W) uint8
            The frame (the calibration's size).
        gravity_cam : (3,) float, optional
            The vertical in the camera frame, if an IMU gives it.
        t_ns : int, optional
            The frame's time, ns, for the temporal filter (default: 10 fps after the previous).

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
        filtered, changed = self.filter.update(label, t_ns)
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
    train = np.zeros((2, 12), np.float32)  # 12: a LIS of n = 1, and 4 sectors of 3
    q = np.zeros(12, np.float32)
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

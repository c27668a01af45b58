"""LIS, the Line Image Signature (Rituerto, Murillo, Guerrero, SenseCam 2013; the seed paper).

The image between radii ``r_min`` and ``r_max`` about ``center`` is cut into ``4n`` angular sectors
x ``n`` rings (ring ``k`` spans ``r_min + k (r_max - r_min) / n`` up to the next, equal widths as
the paper's Fig. 6). Three histograms of ``4n * n`` bins count the edge pixels of the lines of each
kind in each bin: ``h_VVP`` (vertical-VP lines), ``h_HVP`` (both horizontal VPs, so the two cannot
be swapped) and ``h_nal`` (non-aligned), each bin as 100 x its edges / all edges of all lines
(equation (5); edges outside the grid count in the total, with the mirror-ring mask of
:class:`pipeline.lines.BearingTable` there are none).

Layout of ``values`` (``3 * 4n * n`` float64): ``[h_VVP, h_HVP, h_nal]``, each sector-major
(``bin = sector * n + ring``, ring 0 the innermost). Sectors run in increasing image angle
``atan2(v - cy, u - cx)`` from the *rotation reference* ``theta`` (``orientation_deg``).

**Rotation reference** (*choice*; the paper rolls the histograms so that the sector of most
vertical edges comes first). A Manhattan room has four horizontal directions 90 degrees apart,
and the frame's horizontal vanishing points give them: ``theta`` is their image azimuth modulo
90 degrees, ``atan2(d_y, d_x)`` of each horizontal VP ``d`` (camera frame; the image angle of a
direction for a camera whose z axis is the mirror's, as the unified and OCam models), the two
VPs averaged on the circle of ``4 theta`` weighted by their lines' pixels, in [0, 90). The
reference follows a turn of the wearer continuously (the VPs do) and is the same for every n.
Which of the four quadrants comes first cannot be chosen stably: any rule that picks one (the
quadrant of most vertical edges) swaps when two quadrants' counts swap: on 24 turned frames of
4 shared real rooms through the helmet's calibration it swapped once (L1 157 of 200, against a
median of 44), the vertical-edge arc alone 6 times. So the descriptors are compared over the
four quadrant shifts (:func:`distance`, as OmniGist compares its four sectors): the quadrant is
not chosen at all. Without a horizontal
VP the reference falls back to the start of the ``reference_deg`` (22.5 degree) arc that holds
the most vertical-line edge pixels, found on a 0.5-degree histogram of their angles (circular
sliding sum, the peak refined by a parabola); ``reference_deg = 0``: the paper's sector of most
vertical edges. No horizontal VP and no vertical edge: ``theta = 0``.

Distance: :func:`distance`, the L1 of equation (7) minimised over the four circular shifts of
``n`` sectors (90 degrees); :func:`l1` is the plain L1.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

import numpy as np

from pipeline.lines import BearingTable, LineSet
from pipeline.tunables import check_ranges, tunable
from pipeline.vanishing import HORIZONTAL_1, VanishingPoints

#: the n of the paper's experiments
PAPER_N = (2, 4, 8, 16)


@dataclass(frozen=True)
class LisConfig:
    """The polar grid of the descriptor (``[place.lis]`` of the configuration).

    Attributes
    ----------
    n
        Rings; sectors are ``4 n`` (the paper: 2, 4, 8, 16; best 8, and 8 on the simulator's
        walks, ``omnihelm eval place``).
    center : (cx, cy) or None
        Grid centre, pixels; None: the calibration's mirror ring's (:meth:`for_table`), or the
        image centre without a ring.
    r_min, r_max : float or None
        Grid radii, pixels; None: the mirror ring's (:meth:`for_table`), or 0 and half the
        shorter image side.
    reference_deg
        Width of the arc of most vertical edges that sets the rotation reference of a frame
        without a horizontal vanishing point, degrees (module docstring; 22.5: the rotation
        walk's distance 0.33 of the between-place distance against 0.57 for the paper's
        reference, when it was the only reference); 0: the paper's sector of most vertical edges.
    """

    n: int = 8
    center: tuple[float, float] | None = None
    r_min: float | None = tunable(None, ge=0)
    r_max: float | None = tunable(None, gt=0)
    reference_deg: float = tunable(22.5, ge=0, lt=360)

    def __post_init__(self) -> None:
        if not (isinstance(self.n, int | np.integer) and 1 <= self.n <= 64):
            raise ValueError(f"LIS n must be an integer in 1..64, got {self.n!r}")
        check_ranges(self)
        r0, r1 = self.r_min, self.r_max
        if r0 is not None and r1 is not None and not 0 <= r0 < r1:
            raise ValueError(f"LIS radii: expected 0 <= r_min < r_max, got {r0}, {r1}")

    @classmethod
    def for_table(cls, table: BearingTable, n: int = 8, **kw) -> LisConfig:
        """The grid on the table's mirror ring (none: the whole image about its centre); ``kw``:
        the other fields (a centre or radius given there is kept)."""
        if table.ring is None:
            return cls(n=n, **kw)
        cx, cy, r0, r1 = table.ring
        ring = {"center": (cx, cy), "r_min": r0, "r_max": r1}
        given = {k: v for k, v in kw.items() if v is not None}
        return cls(n=n, **(kw | ring | given))

    @property
    def size(self) -> int:
        """Length of the descriptor, ``3 * 4n * n``."""
        return descriptor_size(self.n)


def descriptor_size(n: int) -> int:
    """``3 * 4n * n`` (n=2: 48, 4: 192, 8: 768, 16: 3072)."""
    return 12 * n * n


@dataclass(frozen=True)
class LisDescriptor:
    """One frame's LIS.

    Attributes
    ----------
    values : (3 * 4n * n,) float64
        ``[h_VVP, h_HVP, h_nal]`` after the rotation reference (layout: module docstring).
    orientation_deg : float
        The rotation reference (where sector 0 starts), degrees in [0, 360).
    n : int
    """

    values: np.ndarray
    orientation_deg: float
    n: int


def _grid(lines: LineSet, config: LisConfig) -> tuple[float, float, float, float]:
    w, h = lines.image_size
    cx, cy = config.center if config.center is not None else ((w - 1) / 2.0, (h - 1) / 2.0)
    r0 = 0.0 if config.r_min is None else float(config.r_min)
    r1 = min(w, h) / 2.0 if config.r_max is None else float(config.r_max)
    return float(cx), float(cy), r0, r1


def describe(
    lines: LineSet,
    labels: np.ndarray,
    config: LisConfig = LisConfig(),
    vps: VanishingPoints | None = None,
) -> LisDescriptor:
    """The LIS of one frame's classified lines.

    Parameters
    ----------
    lines
        The frame's lines.
    labels : (L,) int8
        Their classes from :func:`pipeline.vanishing.classify_lines` (0 none, 1 vertical, 2 and 3
        horizontal).
    config
        The grid.
    vps
        The frame's vanishing points (the same call's): the horizontal ones set the rotation
        reference (module docstring). None, or no horizontal VP: the vertical-edge arc.

    Returns
    -------
    LisDescriptor
        All zeros (orientation 0) for a frame without lines.

    Raises
    ------
    ValueError
        ``labels`` does not have one entry per line.
    """
    n = int(config.n)
    labels = np.asarray(labels)
    if labels.shape != (len(lines),):
        raise ValueError(f"labels: expected shape ({len(lines)},), got {labels.shape}")
    S = 4 * n
    bins = S * n
    total = int(lines.offsets[-1])
    if total == 0:
        return LisDescriptor(np.zeros(3 * bins), 0.0, n)
    cx, cy, r0, r1 = _grid(lines, config)
    du = lines.pixels[:, 0] - cx
    dv = lines.pixels[:, 1] - cy
    r = np.hypot(du, dv)
    ang = np.arctan2(dv, du)  # (-pi, pi]
    ring = np.floor((r - r0) * (n / (r1 - r0))).astype(np.int64)
    # kind per point: 0 vertical, 1 horizontal (either), 2 non-aligned
    kind_of_label = np.array([2, 0, 1, 1], np.int64)
    kind = np.repeat(kind_of_label[labels.astype(np.int64)], np.diff(lines.offsets))
    inside = (ring >= 0) & (ring < n)
    theta = None if vps is None else manhattan_angle(vps, lines, labels)
    if theta is None and config.reference_deg > 0:
        theta = reference_angle(ang[(kind == 0) & inside], config.reference_deg)
    if theta is not None:
        sector = np.floor((ang - theta) * (S / (2.0 * math.pi))).astype(np.int64) % S
        idx = kind[inside] * bins + sector[inside] * n + ring[inside]
        hist = np.bincount(idx, minlength=3 * bins).astype(np.float64)
        return LisDescriptor(hist * (100.0 / total), math.degrees(theta) % 360.0, n)
    sector = np.floor(ang * (S / (2.0 * math.pi))).astype(np.int64) % S
    idx = kind[inside] * bins + sector[inside] * n + ring[inside]
    hist = np.bincount(idx, minlength=3 * bins).astype(np.float64).reshape(3, S, n)
    vertical_per_sector = hist[0].sum(axis=1)
    ref = int(np.argmax(vertical_per_sector)) if vertical_per_sector.any() else 0
    hist = np.roll(hist, -ref, axis=1)
    values = hist.reshape(-1) * (100.0 / total)
    return LisDescriptor(values, ref * 360.0 / S, n)


def manhattan_angle(vps: VanishingPoints, lines: LineSet, labels: np.ndarray) -> float | None:
    """The image azimuth of the room's horizontal directions modulo 90 degrees, radians in
    [0, pi / 2): ``atan2(d_y, d_x)`` of each found horizontal VP ``d``, averaged as ``4 theta``
    on the circle, weighted by the edge pixels of its lines (labels 2, 3). None without a
    horizontal VP (or when the two cancel exactly)."""
    z = 0j
    for k, d in enumerate(np.asarray(vps.horizontal, dtype=np.float64)):
        if not np.all(np.isfinite(d)) or math.hypot(d[0], d[1]) < 1e-9:
            continue
        w = float(lines.lengths[labels == HORIZONTAL_1 + k].sum())
        z += max(w, 1.0) * cmath.exp(4j * math.atan2(d[1], d[0]))
    if abs(z) < 1e-12:
        return None
    return (math.atan2(z.imag, z.real) / 4.0) % (math.pi / 2.0)


#: bins per degree of the rotation reference's angle histogram
REFERENCE_BINS_PER_DEG = 2


def reference_angle(angles: np.ndarray, width_deg: float) -> float:
    """Start angle, radians in [0, 2 pi), of the ``width_deg`` arc holding most of ``angles``
    (radians, any range): 0.5-degree histogram, circular sliding sum over the arc, its first
    maximum refined by a parabola through it and its neighbours. No angles: 0."""
    F = 360 * REFERENCE_BINS_PER_DEG
    if angles.size == 0:
        return 0.0
    fine = np.bincount(
        np.floor(angles * (F / (2.0 * math.pi))).astype(np.int64) % F, minlength=F
    ).astype(np.float64)
    w = max(1, int(round(width_deg * REFERENCE_BINS_PER_DEG)))
    c = np.concatenate([[0.0], np.cumsum(np.concatenate([fine, fine[: w - 1]]))])
    arc = c[w : w + F] - c[:F]  # arc[k]: the bins k .. k + w - 1
    k = int(np.argmax(arc))
    a, b, d = arc[k - 1], arc[k], arc[(k + 1) % F]
    den = a - 2.0 * b + d
    off = 0.5 * (a - d) / den if den < 0 else 0.0
    return ((k + off) * (2.0 * math.pi / F)) % (2.0 * math.pi)


def l1(a: np.ndarray, b: np.ndarray) -> float:
    """L1 distance of two descriptors (equation (7) of the paper).

    Raises
    ------
    ValueError
        Different lengths.
    """
    a = np.asarray(getattr(a, "values", a), dtype=np.float64)
    b = np.asarray(getattr(b, "values", b), dtype=np.float64)
    if a.shape != b.shape:
        raise ValueError(f"descriptors of different sizes: {a.shape} and {b.shape}")
    return float(np.abs(a - b).sum())


def quadrant_shifts(values: np.ndarray, n: int | None = None) -> np.ndarray:
    """(4, ..., D): ``values`` (..., D) turned by 0, 1, 2 and 3 quadrants (``k n`` sectors
    rolled in each of the three histograms). ``n`` None: from ``D = 12 n^2``.

    Raises
    ------
    ValueError
        ``D`` is not the size of a LIS (or of the given ``n``).
    """
    v = np.asarray(values)
    D = v.shape[-1]
    if n is None:
        n = math.isqrt(D // 12)
    if D != descriptor_size(int(n)):
        raise ValueError(f"a LIS has 12 n^2 values (n={n}: {descriptor_size(int(n))}), got {D}")
    n = int(n)
    grid = v.reshape(*v.shape[:-1], 3, 4 * n, n)
    return np.stack([np.roll(grid, -k * n, axis=-2).reshape(v.shape) for k in range(4)])


def distance(a, b) -> float:
    """The LIS distance: the L1 (equation (7)) of ``a`` against ``b`` turned by 0..3 quadrants,
    the smallest (module docstring). ``a``, ``b``: :class:`LisDescriptor` s or (D,) arrays.

    Raises
    ------
    ValueError
        Different lengths, or not the length of a LIS.
    """
    a = np.asarray(getattr(a, "values", a), dtype=np.float64)
    b = np.asarray(getattr(b, "values", b), dtype=np.float64)
    if a.shape != b.shape:
        raise ValueError(f"descriptors of different sizes: {a.shape} and {b.shape}")
    return float(np.abs(quadrant_shifts(b) - a).sum(axis=-1).min())


def distances(query, train) -> np.ndarray:
    """(N,) float64 :func:`distance` of ``query`` (D,) to every row of ``train`` (N, D)."""
    t = np.asarray(train, dtype=np.float64)
    q = np.asarray(getattr(query, "values", query), dtype=np.float64).reshape(-1)
    if t.ndim != 2 or t.shape[1] != q.size:
        raise ValueError(f"distances need (D,) and (N, D), got {q.shape} and {t.shape}")
    out = np.full(t.shape[0], np.inf)
    for qk in quadrant_shifts(q):
        np.minimum(out, np.abs(t - qk).sum(axis=1), out=out)
    return out


__all__ = [
    "PAPER_N",
    "LisConfig",
    "LisDescriptor",
    "describe",
    "descriptor_size",
    "distance",
    "distances",
    "l1",
    "manhattan_angle",
    "quadrant_shifts",
    "reference_angle",
]

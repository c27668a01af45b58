"""LIS, the Line Image Signature (Rituerto, Murillo, Guerrero, SenseCam 2013; the seed paper), on
the sphere of calibrated bearings.

The paper cuts the image between two radii about the mirror's centre into ``4n`` angular sectors
x ``n`` rings. A radius is a property of one camera (its mirror, its size, its resolution), so a
model made through one camera could not classify another's frames. Here the bins are those of
the *sphere of bearings* (:attr:`pipeline.lines.LineSet.bearings`, calibrated): ``4n`` sectors of
azimuth about the vertical x ``n`` rings of elevation above the horizontal plane, equal angular
widths between ``elevation_deg = (lo, hi)``. The vertical is the IMU's gravity in the camera
frame when it is known (so a tilted head bins as a level one), else the camera's upright
(:attr:`pipeline.lines.LineSet.upright`). *Choice*: not the vertical vanishing point refined by
the lines, which on a frame with few vertical lines moves by several degrees between the two
priors (10 degrees on a frame of boxes) and would move every bin with it. For a catadioptric camera
level on the head the rings are the paper's rings (a ring of the mirror is a cone of bearings
about its axis) and the sectors its sectors (the image angle about the centre is the bearing's
azimuth).

**The band** (``elevation_deg``): by default :data:`HORIZON_BAND_DEG`, -20..20 degrees about
the horizon, the band the helmets' mirrors share (*choice*, measured with :func:`field_of_view`,
the elevations a camera's valid pixels see at every azimuth): the simulated helmet sees
-39.7..23.3 (320x240) to -41.8..23.9 deg (1280x1024), the real Mei mirror of
``catadioptric/outdoor_mei.yaml`` on its crop -20.0..23.7, the simulator's pinhole -21.4..21.4;
catadioptric navigation cameras are built to see the horizon, where walls, doors and stairs meet
the eye (a cylindrical field of view: 360 degrees of azimuth, a limited height about the
horizon), and differ in how far they see above and below it. Symmetric about the horizon, so
that a tilted head loses the top and the bottom alike (a 10-degree tilt: the helmet sees
-31.6..14.0 about gravity, Mei's -13.3..15.3). A camera that does not see it (the lab's OCam crop
of ``indoor_lab_catadioptric_1920x1080.jpg`` looks down, -87.7..-32.4) is refused, saying so:
it is configured with a band it sees. ``elevation_deg`` None is the camera's own field of view,
resolved by :meth:`LisConfig.for_table` (a model for that camera alone). A place model records
the band its bins span and its camera's field of view, and another camera can use the model when
the rings of that band both cameras see span at least :data:`MIN_OVERLAP_DEG`
(:func:`check_field_of_view`): both descriptors are then compared on those rings alone, each
normalised over them (:func:`overlap_rings`, :func:`restrict_rings`), so a model made with the
default band through any helmet's mirror classifies the frames of any other, and of a mirror
that sees only part of the band.

Three histograms of ``4n * n`` bins count the edge pixels of the lines of each kind in each bin:
``h_VVP`` (vertical-VP lines), ``h_HVP`` (both horizontal VPs, so the two cannot be swapped) and
``h_nal`` (non-aligned), each bin as 100 x its edges / the edges of all lines *inside the band*
(the paper's equation (5) divides by all edges; inside the band, a camera that sees more of the
sphere than the band gives the same values as one that sees just the band).

**Soft bins** (``binning = "soft"``, an option; the default ``"hard"`` is the paper's, each
edge pixel counted in the one bin it falls in): each edge point's weight
is shared linearly between the two sectors whose centres are nearest (circular) and the two
rings whose centres are nearest, the spatial part of SIFT's trilinear interpolation (Lowe,
IJCV 2004, section 6.1; :func:`pipeline.kernels.lis._soft_histogram`). A hard bin moves a whole
count to the next bin when a line shifts by a fraction of a degree across a bin edge (image
noise, the image size, the lines' RANSAC seed, a turn of the head); a soft one moves it by that
fraction. The population is the same: the points inside the band, each adding exactly 1 (the
share a point between the band's edge and its edge ring's centre would give to a ring beyond
the band goes to the edge ring), so the normalisation over the band, the ring restriction of
two cameras (:func:`restrict_rings`) and the quadrant shifts are as with hard bins; a point
outside the band counts nothing, as before. A model records its binning (``[place.lis]
binning``); a model of the other binning is refused
(:meth:`pipeline.place.PlaceModel.check_settings`). *Choice* of the default, measured in one
run (docs/place.md "Soft bins"): soft bins give the simulator's raw 1-NN 94.5 -> 95.3 % and the
rotation ratio 0.421 -> 0.403 of Gist's, but its temporal filter 95.7 -> 94.6 % (the target is
95 %: what the wearer hears), so the paper's hard bins stay the default.

Layout of ``values`` (``3 * 4n * n`` float64): ``[h_VVP, h_HVP, h_nal]``, each sector-major
(``bin = sector * n + ring``, ring 0 the lowest elevation). Sectors run in increasing azimuth
``atan2(b . e2, b . e1)`` (:func:`sphere_axes`) from the *rotation reference* ``theta``
(``orientation_deg``).

**Rotation reference** (*choice*; the paper rolls the histograms so that the sector of most
vertical edges comes first). A Manhattan room has four horizontal directions 90 degrees apart,
and the lines of the frame's horizontal vanishing points give them: ``theta`` is their azimuth
modulo 90 degrees, each such line's own horizontal direction (about the vertical, or about the
frame's vertical VP when the two disagree and the lines agree better about it) averaged on the
circle of ``4 theta``, weighted by its edge pixels *inside the band* (:func:`manhattan_angle`:
the evidence two cameras that see the band share), in [0, 90). The reference follows a turn of
the wearer continuously (the lines do) and is the same for every n. Which of the four quadrants
comes first cannot be chosen stably: any rule that picks one (the quadrant of most vertical
edges) swaps when two quadrants' counts swap: on 24 turned frames of 4 shared real rooms through
the helmet's calibration it swapped once (L1 157 of 200, against a median of 44), the
vertical-edge arc alone 6 times. So the descriptors are compared over the four quadrant shifts
(:func:`distance`, as OmniGist compares its four sectors): the quadrant is not chosen at all.
Without a horizontal VP (or without one of its lines inside the band) the reference falls back
to the start of the ``reference_deg`` (22.5 degree) arc that holds the most vertical-line edge
pixels, found on a 0.5-degree histogram of their azimuths (circular sliding sum, the peak
refined by a parabola); ``reference_deg = 0``: the paper's sector of most vertical edges. No
horizontal VP and no vertical edge: ``theta = 0``.

Distance: :func:`distance`, the L1 of equation (7) minimised over the four circular shifts of
``n`` sectors (90 degrees); :func:`l1` is the plain L1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipeline.kernels.lis import _soft_histogram
from pipeline.lines import BearingTable, LineSet
from pipeline.tunables import check_ranges, tunable
from pipeline.vanishing import HORIZONTAL_1, VanishingPoints

#: the n of the paper's experiments
PAPER_N = (2, 4, 8, 16)
#: azimuth bins over which :func:`field_of_view` takes the band seen at every azimuth, degrees
FOV_AZIMUTH_STEP_DEG = 5.0
#: the default band of the LIS rings, degrees of elevation (module docstring: the band the
#: helmets' mirrors share, symmetric about the horizon)
HORIZON_BAND_DEG = (-20.0, 20.0)
#: a camera may miss this share of a ring's height and still use the ring (:func:`ring_span`;
#: *choice*: half a ring keeps most of the ring's edges)
FOV_RING_SLACK = 0.5
#: the least elevation, degrees, that the rings a model and a camera both see must span for the
#: model to classify the camera's frames (:func:`check_field_of_view`; the reasons and the
#: measurement in docs/place.md)
MIN_OVERLAP_DEG = 15.0
#: how :func:`describe` bins an edge point (:attr:`LisConfig.binning`; module docstring)
BINNINGS = ("hard", "soft")


@dataclass(frozen=True)
class LisConfig:
    """The grid of the descriptor on the sphere (``[place.lis]`` of the configuration).

    Attributes
    ----------
    n
        Rings of elevation; sectors of azimuth are ``4 n`` (the paper: 2, 4, 8, 16; best 8, and
        8 on the simulator's walks, ``omnihelm eval place``).
    elevation_deg : (lo, hi) or None
        The band the rings span, degrees of elevation above the horizontal plane (negative:
        below); default :data:`HORIZON_BAND_DEG` (-20..20, the band the helmets' mirrors share:
        a model made with it serves any of them); None (``""`` in TOML): the camera's own field
        of view (:func:`field_of_view`, resolved by :meth:`for_table`; :func:`describe` given
        None bins the whole sphere), for a camera that does not see the horizon band.
    reference_deg
        Width of the arc of most vertical edges that sets the rotation reference of a frame
        without a horizontal vanishing point, degrees (module docstring; 22.5: the rotation
        walk's distance 0.33 of the between-place distance against 0.57 for the paper's
        reference, when it was the only reference); 0: the paper's sector of most vertical edges.
    binning
        ``"hard"`` (default): the paper's, each point in the bin it falls in; ``"soft"``: each
        edge point shared bilinearly between its two nearest sectors and two nearest rings
        (SIFT's interpolation; module docstring, :data:`BINNINGS`).
    """

    n: int = 8
    elevation_deg: tuple[float, float] | None = HORIZON_BAND_DEG
    reference_deg: float = tunable(22.5, ge=0, lt=360)
    binning: str = "hard"

    def __post_init__(self) -> None:
        if not (isinstance(self.n, int | np.integer) and 1 <= self.n <= 64):
            raise ValueError(f"LIS n must be an integer in 1..64, got {self.n!r}")
        check_ranges(self)
        if self.binning not in BINNINGS:
            raise ValueError(
                f"LIS binning: expected one of {', '.join(BINNINGS)}, got {self.binning!r}"
            )
        band = self.elevation_deg
        if band is not None:
            try:
                lo, hi = (float(x) for x in band)
            except (TypeError, ValueError):
                raise ValueError(
                    f"LIS elevation_deg: expected (lo, hi) degrees, got {band!r}"
                ) from None
            if not -90.0 <= lo < hi <= 90.0:
                raise ValueError(
                    f"LIS elevation_deg: expected -90 <= lo < hi <= 90 degrees, got {lo}, {hi}"
                )
            object.__setattr__(self, "elevation_deg", (lo, hi))

    @classmethod
    def for_table(cls, table: BearingTable, n: int = 8, **kw) -> LisConfig:
        """The grid for ``table``'s camera: ``elevation_deg`` None becomes the camera's
        :func:`field_of_view` (not given: :data:`HORIZON_BAND_DEG`); ``kw``: the other fields."""
        if "elevation_deg" in kw and kw["elevation_deg"] is None:
            kw["elevation_deg"] = field_of_view(table)
        return cls(n=n, **kw)

    @property
    def size(self) -> int:
        """Length of the descriptor, ``3 * 4n * n``."""
        return descriptor_size(self.n)


def descriptor_size(n: int) -> int:
    """``3 * 4n * n`` (n=2: 48, 4: 192, 8: 768, 16: 3072)."""
    return 12 * n * n


def sphere_axes(down) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(d, e1, e2)``, three (3,) float64 unit vectors, camera frame: ``d`` the unit ``down``,
    ``e1`` the camera's x (its y if x is within 1 degree of ``d``) made perpendicular to ``d``,
    ``e2 = d x e1``. Azimuth is ``atan2(b . e2, b . e1)``: for a camera whose z is ``d`` the
    image angle ``atan2(v - cy, u - cx)`` of a catadioptric camera.

    Raises
    ------
    ValueError
        ``down`` is not a finite non-zero 3-vector.
    """
    d = np.asarray(down, dtype=np.float64).reshape(-1)
    norm = float(np.linalg.norm(d)) if d.size == 3 else 0.0
    if d.size != 3 or not np.isfinite(norm) or norm < 1e-12:
        raise ValueError(f"LIS vertical: expected a finite non-zero 3-vector, got {down!r}")
    d = d / norm
    ref = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < math.cos(math.radians(1.0)) else np.eye(3)[1]
    e1 = ref - (ref @ d) * d
    e1 /= np.linalg.norm(e1)
    e2 = np.array(
        [d[1] * e1[2] - d[2] * e1[1], d[2] * e1[0] - d[0] * e1[2], d[0] * e1[1] - d[1] * e1[0]]
    )
    return d, e1, e2


def elevation_azimuth(bearings: np.ndarray, down) -> tuple[np.ndarray, np.ndarray]:
    """Elevation above the plane perpendicular to ``down`` (positive: away from ``down``) and
    azimuth (:func:`sphere_axes`) of unit ``bearings`` (..., 3): two (...,) float64 arrays,
    radians, elevation in [-pi/2, pi/2], azimuth in (-pi, pi]."""
    d, e1, e2 = sphere_axes(down)
    b = np.asarray(bearings, dtype=np.float64)
    el = -np.arcsin(np.clip(b @ d, -1.0, 1.0))
    return el, np.arctan2(b @ e2, b @ e1)


def azimuth_bands(el: np.ndarray, az: np.ndarray, step_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Per bin of ``step_deg`` of azimuth (bin ``i`` from ``-pi + i * step``), the lowest and
    highest elevation of the directions ``(el, az)`` (radians, 1-D), each (K,) float64 with
    inf / -inf where a bin has none."""
    k = int(round(360.0 / step_deg))
    idx = np.floor((np.asarray(az) + math.pi) * (k / (2.0 * math.pi))).astype(np.int64) % k
    lo = np.full(k, np.inf)
    hi = np.full(k, -np.inf)
    np.minimum.at(lo, idx, el)
    np.maximum.at(hi, idx, el)
    return lo, hi


def field_of_view(table: BearingTable, down=None) -> tuple[float, float]:
    """The band of elevations, degrees ``(lo, hi)``, that ``table``'s valid pixels see at every
    azimuth (about ``down``, default the camera's upright :attr:`BearingTable.upright`): over
    :data:`FOV_AZIMUTH_STEP_DEG` bins of azimuth, the largest of the bins' lowest elevations and
    the smallest of their highest (bins without a valid pixel, e.g. beside a pinhole camera's
    view, are left out).

    Raises
    ------
    ValueError
        The table has no valid pixel, or no band is seen at every azimuth it sees.
    """
    b = table.bearings[table.valid]
    if b.shape[0] == 0:
        raise ValueError(f"{table!r}: no valid pixel, no field of view")
    el, az = elevation_azimuth(b, table.upright if down is None else down)
    lo, hi = azimuth_bands(el, az, FOV_AZIMUTH_STEP_DEG)
    seen = np.isfinite(lo)
    band = (math.degrees(float(lo[seen].max())), math.degrees(float(hi[seen].min())))
    if not band[0] < band[1]:
        raise ValueError(f"{table!r}: no band of elevations is seen at every azimuth")
    return band


def ring_span(
    elevation_deg: tuple[float, float], n: int, fov_deg: tuple[float, float] | None
) -> tuple[int, int]:
    """The rings ``[k0, k1)`` of the ``n`` rings over ``elevation_deg`` that a camera of field
    of view ``fov_deg`` (degrees, :func:`field_of_view`; None: all) sees: a ring counts when the
    camera misses at most :data:`FOV_RING_SLACK` of its height. The rings seen are contiguous
    (a field of view is one band); ``k0 == k1`` when none is."""
    lo, hi = (float(x) for x in elevation_deg)
    n = int(n)
    if fov_deg is None:
        return 0, n
    f0, f1 = (float(x) for x in fov_deg)
    w = (hi - lo) / n
    eps = 1e-9 * w
    k0 = max(0, math.ceil((f0 - lo) / w - FOV_RING_SLACK - eps))
    k1 = min(n, math.floor((f1 - lo) / w + FOV_RING_SLACK + eps))
    return (k0, k1) if k0 < k1 else (0, 0)


def overlap_rings(
    elevation_deg: tuple[float, float], n: int, *fovs: tuple[float, float] | None
) -> tuple[int, int]:
    """The rings ``[k0, k1)`` every field of view of ``fovs`` sees (:func:`ring_span`; None
    sees all): the bins a model made through one camera and the frames of another share."""
    k0, k1 = 0, int(n)
    for fov in fovs:
        a, b = ring_span(elevation_deg, n, fov)
        k0, k1 = max(k0, a), min(k1, b)
    return (k0, k1) if k0 < k1 else (0, 0)


def check_field_of_view(
    elevation_deg: tuple[float, float],
    n: int,
    fov_deg: tuple[float, float],
    model_fov_deg: tuple[float, float] | None = None,
) -> str | None:
    """Why a camera of field of view ``fov_deg`` (degrees, :func:`field_of_view`) cannot give
    the LIS of ``n`` rings over ``elevation_deg`` (made through a camera of ``model_fov_deg``,
    None: one that sees the band), one line; None when it can: the rings both see
    (:func:`overlap_rings`) span at least :data:`MIN_OVERLAP_DEG` of elevation, or every ring
    of the band (a band narrower than that)."""
    lo, hi = (float(x) for x in elevation_deg)
    f0, f1 = (float(x) for x in fov_deg)
    w = (hi - lo) / int(n)
    k0, k1 = overlap_rings(elevation_deg, n, fov_deg, model_fov_deg)
    if (k1 - k0) * w >= min(MIN_OVERLAP_DEG, hi - lo) - 1e-9:
        return None
    both = "none of the band" if k0 == k1 else f"{lo + k0 * w:.1f}..{lo + k1 * w:.1f} deg"
    made = ""
    if model_fov_deg is not None:
        m0, m1 = (float(x) for x in model_fov_deg)
        made = f", its own camera {m0:.1f}..{m1:.1f}"
    return (
        f"its LIS rings span elevations {lo:.1f}..{hi:.1f} deg ({n} rings of {w:.1f} deg"
        f"{made}), this camera sees {f0:.1f}..{f1:.1f} deg at every azimuth: the rings both "
        f"see span {both}, below the {MIN_OVERLAP_DEG:.0f} deg needed to classify"
    )


def restrict_rings(values: np.ndarray, n: int, rings: tuple[int, int]) -> np.ndarray:
    """``values`` (..., 3 * 4n * n) LIS on the rings ``[k0, k1)`` only: the other rings' bins
    set to 0 and each descriptor scaled to sum 100 again over the rings kept (0 stays 0), i.e.
    the edges of each kind in each bin over the edges inside the rings kept, as
    :func:`describe` normalises over the band. The L1 of two such descriptors is then a
    distance between two distributions on the same bins, 0..200 whatever the rings kept, so
    distances over different overlaps compare. float64, a new array."""
    v = np.array(values, dtype=np.float64)
    n = int(n)
    if v.shape[-1] != descriptor_size(n):
        raise ValueError(f"a LIS has 12 n^2 values (n={n}: {descriptor_size(n)}), got {v.shape}")
    k0, k1 = (int(k) for k in rings)
    if not 0 <= k0 < k1 <= n:
        raise ValueError(f"rings: expected 0 <= k0 < k1 <= {n}, got {k0}, {k1}")
    grid = v.reshape(*v.shape[:-1], 3, 4 * n, n)
    grid[..., :k0] = 0.0
    grid[..., k1:] = 0.0
    total = grid.sum(axis=(-3, -2, -1), keepdims=True)
    np.divide(grid * 100.0, total, out=grid, where=total > 0)
    return grid.reshape(v.shape)


@dataclass(frozen=True)
class LisDescriptor:
    """One frame's LIS.

    Attributes
    ----------
    values : (3 * 4n * n,) float64
        ``[h_VVP, h_HVP, h_nal]`` after the rotation reference (layout: module docstring).
    orientation_deg : float
        The rotation reference (where sector 0 starts), degrees of azimuth in [0, 360).
    n : int
    """

    values: np.ndarray
    orientation_deg: float
    n: int


def frame_down(lines: LineSet, gravity_cam=None) -> np.ndarray:
    """(3,) float64 the frame's down, camera frame: ``gravity_cam`` (either sign, turned to the
    camera's upright, unit) when given, else the camera's upright ``lines.upright``.

    Raises
    ------
    ValueError
        ``gravity_cam`` is not a finite non-zero 3-vector.
    """
    up = np.asarray(lines.upright, dtype=np.float64)
    if gravity_cam is None:
        return up
    d = sphere_axes(gravity_cam)[0]
    return d if d @ up >= 0 else -d


def describe(
    lines: LineSet,
    labels: np.ndarray,
    config: LisConfig = LisConfig(),
    vps: VanishingPoints | None = None,
    gravity_cam=None,
) -> LisDescriptor:
    """The LIS of one frame's classified lines.

    Parameters
    ----------
    lines
        The frame's lines (their ``bearings`` are binned).
    labels : (L,) int8
        Their classes from :func:`pipeline.vanishing.classify_lines` (0 none, 1 vertical, 2 and 3
        horizontal).
    config
        The grid (``elevation_deg`` None: the whole sphere, -90..90 degrees).
    vps
        The frame's vanishing points (the same call's): the lines of the horizontal ones set
        the rotation reference (:func:`manhattan_angle`, module docstring). None: the
        vertical-edge arc.
    gravity_cam : (3,) float, optional
        The vertical in the camera frame (the IMU's, either sign): elevation and azimuth are
        about it. None: the camera's upright.

    Returns
    -------
    LisDescriptor
        All zeros (orientation 0) for a frame without lines in the band.

    Raises
    ------
    ValueError
        ``labels`` does not have one entry per line, or a bad ``gravity_cam``.
    """
    n = int(config.n)
    labels = np.asarray(labels)
    if labels.shape != (len(lines),):
        raise ValueError(f"labels: expected shape ({len(lines)},), got {labels.shape}")
    S = 4 * n
    bins = S * n
    if int(lines.offsets[-1]) == 0:
        return LisDescriptor(np.zeros(3 * bins), 0.0, n)
    lo, hi = config.elevation_deg if config.elevation_deg is not None else (-90.0, 90.0)
    r0, r1 = math.radians(lo), math.radians(hi)
    down = frame_down(lines, gravity_cam)
    el, ang = elevation_azimuth(lines.bearings, down)
    ring = np.floor((el - r0) * (n / (r1 - r0))).astype(np.int64)
    ring[el == r1] = n - 1  # the band's top edge belongs to it (a band up to 90 degrees)
    # kind per point: 0 vertical, 1 horizontal (either), 2 non-aligned
    kind_of_label = np.array([2, 0, 1, 1], np.int64)
    kind = np.repeat(kind_of_label[labels.astype(np.int64)], np.diff(lines.offsets))
    inside = (ring >= 0) & (ring < n)
    total = int(inside.sum())
    if total == 0:
        return LisDescriptor(np.zeros(3 * bins), 0.0, n)
    theta = None if vps is None else manhattan_angle(vps, lines, labels, down, inside)
    if theta is None and config.reference_deg > 0:
        theta = reference_angle(ang[(kind == 0) & inside], config.reference_deg)
    if theta is not None:
        hist = _histogram(config.binning, el, ang, kind, inside, ring, r0, r1, n, theta)
        return LisDescriptor(hist * (100.0 / total), math.degrees(theta) % 360.0, n)
    hist = _histogram(config.binning, el, ang, kind, inside, ring, r0, r1, n, 0.0)
    hist = hist.reshape(3, S, n)
    vertical_per_sector = hist[0].sum(axis=1)
    ref = int(np.argmax(vertical_per_sector)) if vertical_per_sector.any() else 0
    hist = np.roll(hist, -ref, axis=1)
    values = hist.reshape(-1) * (100.0 / total)
    return LisDescriptor(values, ref * 360.0 / S, n)


def _histogram(
    binning: str,
    el: np.ndarray,
    ang: np.ndarray,
    kind: np.ndarray,
    inside: np.ndarray,
    ring: np.ndarray,
    r0: float,
    r1: float,
    n: int,
    theta: float,
) -> np.ndarray:
    """(3 * 4n * n,) float64 the edge counts of the points ``inside`` the band, sector 0 from
    ``theta`` (radians): ``"hard"`` each point's count in its bin (``ring`` its ring), ``"soft"``
    shared between the four nearest bins (:func:`pipeline.kernels.lis._soft_histogram`). Each
    point inside adds 1 either way."""
    S = 4 * n
    bins = S * n
    if binning == "soft":
        return _soft_histogram(
            np.ascontiguousarray(el, dtype=np.float64),
            np.ascontiguousarray(ang, dtype=np.float64),
            np.ascontiguousarray(kind, dtype=np.int64),
            np.ascontiguousarray(inside, dtype=np.bool_),
            float(r0),
            float(r1),
            int(n),
            float(theta),
        )
    sector = np.floor((ang - theta) * (S / (2.0 * math.pi))).astype(np.int64) % S
    idx = kind[inside] * bins + sector[inside] * n + ring[inside]
    return np.bincount(idx, minlength=3 * bins).astype(np.float64)


#: the frame's vertical vanishing point and ``down`` within this angle, degrees, are one vertical
#: to :func:`manhattan_angle` (*choice*: above the vertical VP's own error on a level head, 0.1-1.4
#: degrees on the simulator's rotation walk; below the tilted head's, docs/place.md); beyond it
#: the reference is about whichever of the two the lines agree about best
VERTICAL_AGREE_DEG = 2.0


def manhattan_angle(
    vps: VanishingPoints,
    lines: LineSet,
    labels: np.ndarray,
    down=None,
    inside: np.ndarray | None = None,
) -> float | None:
    """The azimuth (:func:`sphere_axes` of ``down``, default the camera's upright) of the
    room's horizontal directions modulo 90 degrees, radians in [0, pi / 2), from the lines of
    the found horizontal vanishing points of ``vps`` (labels 2, 3) *inside the band*: each
    line's own horizontal direction ``v x normal`` (a horizontal line's direction is
    perpendicular to its plane's normal and to the vertical ``v``), averaged as ``4 theta`` on
    the circle, weighted by its edge pixels inside the band (``inside`` (P,) bool per point;
    None: all). ``v`` is ``down``; when the frame's vertical vanishing point ``vps.vertical``
    is more than :data:`VERTICAL_AGREE_DEG` from it, ``v`` is whichever of the two the lines
    agree about best (the longer resultant of their ``4 theta``, per unit weight).

    *Choice*: the lines, not the vanishing points' fitted directions: on the real rooms one
    room's VPs lay 10 degrees from its lines' directions through Mei's mirror and not through
    the helmet's (about a sector), another's 20 degrees through a tilted head, and each room's
    own frame was then farther than another room's (docs/place.md); inside the band, so that
    two cameras turn a room's bins on the evidence both see. *Choice*, the vertical: a line
    near the horizon has its plane near the horizontal, so an error ``e`` of ``v`` turns its
    direction by about ``e / tan(elevation)`` (``|v x normal|`` is small) and scatters the
    lines' directions. On the simulator's head-tilt walk ``down`` is far off (the upright prior
    10.2 degrees at the median, the IMU's gravity of an accelerating head 5.2, 15 at p90) and
    the vertical VP, against which the lines were classified, 0.4; on a level head the upright
    is exact and the vertical VP 0.1-1.4 off (the rotation walk), and with an exact gravity a
    VP several degrees off is the wrong one (the cross-camera eval's tilted camera): so the VP
    replaces ``down`` only when they disagree and the lines agree better about it. The
    direction found is horizontal, so its azimuth about a ``down`` a few degrees off errs only
    to second order. None without a horizontal line in the band (or when they cancel
    exactly)."""
    d, e1, e2 = sphere_axes(lines.upright if down is None else down)
    labels = np.asarray(labels)
    found = [
        HORIZONTAL_1 + k
        for k, v in enumerate(np.asarray(vps.horizontal, dtype=np.float64))
        if np.all(np.isfinite(v))
    ]
    horizontal = np.flatnonzero(np.isin(labels, found))
    if horizontal.size == 0:
        return None
    counts = np.diff(lines.offsets)
    if inside is None:
        w = counts[horizontal].astype(np.float64)
    else:
        cum = np.concatenate([[0], np.cumsum(np.asarray(inside, dtype=np.int64))])
        w = (cum[lines.offsets[horizontal + 1]] - cum[lines.offsets[horizontal]]).astype(np.float64)
    normals = np.asarray(lines.normals, dtype=np.float64)[horizontal]

    def mean_direction(v: np.ndarray) -> tuple[float | None, float]:
        # the lines' 4 theta about v: (theta, resultant length / weight in [0, 1])
        h = np.cross(v, normals)
        x, y = h @ e1, h @ e2
        ok = (x * x + y * y > 1e-18) & (w > 0)
        if not ok.any():
            return None, 0.0
        z = complex(np.sum(w[ok] * np.exp(4j * np.arctan2(y[ok], x[ok]))))
        if abs(z) < 1e-12:
            return None, 0.0
        return (math.atan2(z.imag, z.real) / 4.0) % (math.pi / 2.0), abs(z) / float(w[ok].sum())

    theta, r = mean_direction(d)
    v = np.asarray(vps.vertical, dtype=np.float64)
    nv = float(np.linalg.norm(v)) if np.all(np.isfinite(v)) else 0.0
    if nv > 1e-12 and abs(float(v @ d)) / nv < math.cos(math.radians(VERTICAL_AGREE_DEG)):
        theta_v, r_v = mean_direction(v / nv)
        if r_v > r:  # the lines agree better about the vertical VP: down is the one off
            theta = theta_v
    return theta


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
    "BINNINGS",
    "FOV_AZIMUTH_STEP_DEG",
    "FOV_RING_SLACK",
    "HORIZON_BAND_DEG",
    "MIN_OVERLAP_DEG",
    "PAPER_N",
    "VERTICAL_AGREE_DEG",
    "LisConfig",
    "LisDescriptor",
    "azimuth_bands",
    "check_field_of_view",
    "describe",
    "descriptor_size",
    "distance",
    "distances",
    "elevation_azimuth",
    "field_of_view",
    "frame_down",
    "l1",
    "manhattan_angle",
    "quadrant_shifts",
    "overlap_rings",
    "reference_angle",
    "restrict_rings",
    "ring_span",
    "sphere_axes",
]

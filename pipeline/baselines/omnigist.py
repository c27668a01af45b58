"""OmniGist: Gist of an unwrapped catadioptric panorama in sectors, compared over sector rotations.

Follows Murillo, Singh, Kosecka & Guerrero, "Localization in urban environments using a panoramic
Gist descriptor", IEEE T-RO 29(1), 2013, and Murillo, Campos, Kosecka & Guerrero, "Gist
vocabularies in omnidirectional images for appearance based mapping and localization", OMNIVIS
2010 (the LIS paper's reference [12]). Only their abstracts could be read; what follows is the
method as they and the LIS paper describe it, with our choices marked.

1. **Unwrap** (:func:`unwrap`): the ring between the mirror's ``r_min`` and ``r_max`` is sampled
   on a polar grid (bilinear, ``cv2.remap``) into a 360-degree panorama, top row the outer rim,
   width the circumference at the mean radius ``pi (r_min + r_max)`` (rounded up to a multiple of
   the sector count), height ``r_max - r_min``. Column 0 starts at image-up (on the helmet:
   forward) and the azimuth grows clockwise in the image. *Choice*: the plain polar unwrap needs
   only the mirror ring, so it works for any catadioptric camera, calibrated or not; its rows are
   uniform in image radius rather than in elevation.
2. **Sectors**: the panorama is split into ``sectors`` (4) equal parts of 90 degrees
   (front / right / back / left, as T-RO), each resized (area averaging) to the Gist's square
   ``S x S``. *Choice*: no overlap between sectors; the 4:3-ish aspect of a sector is squashed to
   a square, as lear's Gist needs square inputs.
3. **Gist per sector** (:mod:`pipeline.baselines.gist`, gray, 4 scales x 8 orientations, 4x4
   grid): ``4 x 512`` = **2048 values**, sector-major. The LIS paper quotes 3480 for its OmniGist;
   that is most likely 3840 = 4 sectors x 960 (lear's colour Gist); ours is gray (the helmet's
   camera is monochrome).
4. **Distance** (:func:`distances`): ``d(P, Q) = min_k sum_i ||g_P,i - g_Q,(i+k) mod m||_2``, the
   sum of per-sector Euclidean distances minimised over the ``m`` circular sector shifts (a
   rotation of the wearer by a multiple of 90 degrees costs nothing; between, it does, which is
   the LIS paper's Fig. 12: minima at multiples of 90 degrees, maxima at odd multiples of 45).
   *Choice*: no finer rolled copies of the query and no vocabulary (OMNIVIS's k-means words); the
   full descriptor is matched, as in the LIS paper's comparison.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import cv2
import numpy as np

from pipeline.baselines import gist as gist_mod
from pipeline.baselines.gist import GistConfig


@dataclass(frozen=True)
class OmniGistConfig:
    """Every tunable of OmniGist.

    Attributes
    ----------
    sectors
        Number of equal azimuth sectors of the panorama (4: 90 degrees each).
    gist
        The Gist computed on each sector (default :class:`GistConfig`: 512 values).
    """

    sectors: int = 4
    gist: GistConfig = field(default_factory=GistConfig)

    def __post_init__(self) -> None:
        if not (1 <= self.sectors <= 64):
            raise ValueError(f"omnigist sectors must be 1..64, got {self.sectors}")

    @property
    def size(self) -> int:
        """Number of values: sectors x the Gist's (2048 by default)."""
        return self.sectors * self.gist.size


def _ring_of(ring_or_calibration):
    """A MirrorRing from a ring or a calibration that has one."""
    ring = getattr(ring_or_calibration, "mirror", ring_or_calibration)
    if ring is None or not hasattr(ring, "radius") or not hasattr(ring, "center"):
        raise ValueError(
            "omnigist needs the mirror ring (r_min, r_max): a calibration with a [mirror] "
            "section, or a MirrorRing"
        )
    return ring


def panorama_size(radius: tuple[float, float], sectors: int) -> tuple[int, int]:
    """``(width, height)`` of the unwrapped panorama of a ring of radii ``(r_min, r_max)``, px."""
    r_min, r_max = (float(r) for r in radius)
    width = sectors * max(1, math.ceil(math.pi * (r_min + r_max) / sectors))
    return width, max(2, int(round(r_max - r_min)))


@lru_cache(maxsize=8)
def _unwrap_maps(center: tuple[float, float], radius: tuple[float, float], sectors: int):
    """``cv2.remap`` maps (float32 x, y) of the polar unwrap; row 0 at ``r_max``."""
    width, height = panorama_size(radius, sectors)
    r_min, r_max = radius
    # pixel centres: row i at radius r_max - (i + 0.5) * step, column j at azimuth (j + 0.5) * dphi
    r = r_max - (np.arange(height) + 0.5) * ((r_max - r_min) / height)
    phi = (np.arange(width) + 0.5) * (2.0 * math.pi / width)
    map_x = (center[0] + r[:, None] * np.sin(phi)[None, :]).astype(np.float32)
    map_y = (center[1] - r[:, None] * np.cos(phi)[None, :]).astype(np.float32)
    map_x.setflags(write=False)
    map_y.setflags(write=False)
    return map_x, map_y


def unwrap(gray: np.ndarray, ring, sectors: int = 4) -> np.ndarray:
    """The 360-degree panorama of the mirror ring (step 1 of the module docstring).

    Parameters
    ----------
    gray : (H, W) float
    ring : hal.calibration.MirrorRing
    sectors
        The width is rounded up to a multiple of it.

    Returns
    -------
    (height, width) float32 (see :func:`panorama_size`); black where the ring leaves the image.
    """
    map_x, map_y = _unwrap_maps(
        tuple(float(c) for c in ring.center), tuple(float(r) for r in ring.radius), int(sectors)
    )
    return cv2.remap(
        np.asarray(gray, dtype=np.float32),
        map_x,
        map_y,
        interpolation=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=0.0,
    )


def sector_images(image: np.ndarray, ring_or_calibration, config: OmniGistConfig) -> np.ndarray:
    """The ``sectors`` square images the Gists are computed on.

    Returns
    -------
    (sectors, S, S) float64, gray 0..255.
    """
    ring = _ring_of(ring_or_calibration)
    gray = gist_mod.to_gray(image)
    pano = unwrap(gray, ring, config.sectors)
    s = config.gist.image_size
    width = pano.shape[1] // config.sectors
    out = np.empty((config.sectors, s, s), dtype=np.float64)
    for k in range(config.sectors):
        part = pano[:, k * width : (k + 1) * width]
        interp = cv2.INTER_AREA if (part.shape[0] > s and part.shape[1] > s) else cv2.INTER_LINEAR
        out[k] = cv2.resize(part, (s, s), interpolation=interp)
    return out


def describe(
    image: np.ndarray, ring_or_calibration, config: OmniGistConfig | None = None
) -> np.ndarray:
    """The OmniGist descriptor of a catadioptric image.

    Parameters
    ----------
    image : (H, W) or (H, W, 3) uint8, uint16 or float (0..255)
    ring_or_calibration : hal.calibration.MirrorRing or hal.calibration.Calibration
        The mirror ring (a calibration's ``[mirror]``).
    config
        Tunables (default :class:`OmniGistConfig`: 2048 values).

    Returns
    -------
    (config.size,) float32, sector-major (sector k's Gist at ``[k * D_gist:(k + 1) * D_gist]``).

    Raises
    ------
    ValueError
        Bad image, or no mirror ring.
    """
    cfg = config or OmniGistConfig()
    return gist_mod.gist_of_square(sector_images(image, ring_or_calibration, cfg), cfg.gist).ravel()


def distances(
    query: np.ndarray, train: np.ndarray, sectors: int = 4, *, return_shift: bool = False
):
    """Sector-rotation distances of one descriptor to many (step 4 of the module docstring).

    Parameters
    ----------
    query : (D,) float
    train : (N, D) float
    sectors
        Sector count the descriptors were made with (``D`` must be a multiple of it).
    return_shift
        Also return the minimising shift ``k`` (query sector ``i`` matched to train sector
        ``(i + k) mod sectors``).

    Returns
    -------
    (N,) float32, and (N,) int64 shifts if asked.
    """
    q = np.asarray(query, dtype=np.float32)
    t = np.asarray(train, dtype=np.float32)
    if q.ndim != 1 or t.ndim != 2 or t.shape[1] != q.shape[0] or q.shape[0] % sectors:
        raise ValueError(
            f"distances need (D,) and (N, D) with D a multiple of {sectors}, "
            f"got {q.shape} and {t.shape}"
        )
    qs = q.reshape(sectors, -1)
    ts = t.reshape(len(t), sectors, -1)
    per_shift = np.empty((len(t), sectors), dtype=np.float32)
    for k in range(sectors):
        # query sector i against train sector (i + k) mod m
        diff = ts[:, (np.arange(sectors) + k) % sectors, :] - qs[None]
        per_shift[:, k] = np.sqrt(np.einsum("nsd,nsd->ns", diff, diff)).sum(axis=1)
    best = per_shift.argmin(axis=1)
    d = per_shift[np.arange(len(t)), best]
    return (d, best) if return_shift else d


def distance(a: np.ndarray, b: np.ndarray, sectors: int = 4) -> float:
    """Sector-rotation distance between two OmniGist descriptors."""
    return float(distances(a, np.asarray(b)[None], sectors)[0])


def nearest(train: np.ndarray, query: np.ndarray, sectors: int = 4) -> tuple[int, float]:
    """Index and distance of the training descriptor nearest to ``query`` (first on ties): the
    signature of :data:`pipeline.place.METRICS`' kernels, for ``METRICS["sector-l2"]``.

    Parameters
    ----------
    train : (N, D) float32
    query : (D,) float32
    """
    d = distances(query, train, sectors)
    i = int(np.argmin(d))
    return i, float(d[i])


class OmniGistDescriber:
    """OmniGist as a describer of :data:`pipeline.descriptors.DESCRIPTORS`
    (``"omnigist": ("pipeline.baselines.omnigist", "OmniGistDescriber")``); its metric
    ``"sector-l2"`` is :func:`nearest`.

    Parameters
    ----------
    table
        The calibration's bearing table; it must have a mirror ring.
    n
        Recorded for the model file only (OmniGist has no n).
    config
        OmniGist tunables.

    Raises
    ------
    ValueError
        The table has no mirror ring.
    """

    name = "omnigist"
    metric = "sector-l2"

    def __init__(self, table, n: int = 8, config: OmniGistConfig | None = None) -> None:
        self.config = config or OmniGistConfig()
        self.ring = _ring_of(gist_mod.ring_of_table(table))
        self.n = int(n)
        self.size = self.config.size

    def describe(self, image: np.ndarray, gravity_cam=None) -> gist_mod.GlobalDescriptor:
        """The frame's OmniGist (``gravity_cam`` is ignored)."""
        values = describe(image, self.ring, self.config).astype(np.float64)
        return gist_mod.GlobalDescriptor(values)

"""Scene lines in a calibrated image: Canny edges, boundaries, great-circle RANSAC on the sphere.

A 3D line and the camera's viewpoint span a plane with unit normal ``n``; the line's image is the
set of pixels whose bearing ``s`` satisfies ``n . s = 0`` (a great circle on the sphere, a conic
in a catadioptric image, a straight line in a pinhole one). Following Bermudez et al. (the
seed's line extraction; ``algorithms-detail.md`` section 4.1):

0. A camera whose pixel is finer than the working pixel angle the settings were chosen on
   (``working_pixel_deg``, :data:`SIM_PIXEL_DEG`) is analysed on its image reduced by an integer
   factor (box averaging) with its table reduced to match (:meth:`BearingTable.working`): the
   same scene at 640x480 and 1280x1024 is then seen at about the same resolution (a
   scale-space choice, as LSD's 0.8 sub-sampling); the lines' pixels are given back in the
   camera's own image.
1. Gaussian blur (``canny_sigma``), then Canny (``canny_low``/``canny_high`` on the 3x3
   Sobel, raised above the image's noise). Edges outside the table's area (no ray, outside
   the mirror ring shrunk by its margin: the rim and the camera's own reflection are circles,
   not lines) are dropped; the rig mask's pixels are in the area (step 4).
2. Boundaries: 8-connected edge pixels, traced depth-first so that consecutive points mostly
   follow the edge; boundaries with fewer pixels than the smallest line are dropped (an
   a-contrario count of support pixels, :meth:`LineConfig.min_pixels`).
3. On each boundary, a two-point RANSAC of great circles on the lifted bearings: ``n = s1 x s2``
   (samples at least ``min_sample_deg`` apart), inliers ``|n . s| < inlier_px * a(s)`` where
   ``a`` is the angular size of the pixel (the table's ``pixel_angle``: the pixel threshold of
   Bermudez et al. turned into an angle per pixel, isotropically). The best hypothesis is
   refined by total least squares on its inliers; of those, the largest run along the circle
   without a gap of more than ``gap_deg`` is the line (a great circle can pass through two
   unrelated pieces of a boundary); its points leave the boundary and the fit repeats until
   too few points are left or ``max_failures`` fits in a row find no line.
4. The rig (the calibration's ``[mirror] rig_mask``, :attr:`BearingTable.rig`): a line with
   more than half of its points on the rig's pixels is the rig's (its rod's and visor's edges,
   at the same place in every frame) and is dropped whole (:func:`drop_rig_lines`); every other
   line is kept whole, its few points where it crosses the rig included. The edges, the noise,
   the smallest line and the pixel's angle do not see the mask, so the lines with a rig mask
   are the lines without it less the rig's. The rig's long lines lie wholly on a found mask,
   a scene line crossing the rod has a few points on it (1-8 of 100-600 on the simulated
   helmet): the half is a majority, not a fitted value. Cutting the edges at
   the mask instead (as the valid area did before) split each scene line crossing the rod into
   two shorter ones, whose own fits and halved weights moved the layout's ceiling hypotheses
   (``omnihelm eval layout``'s cluttered rooms -0.10 of IoU, ceiling estimated, mean of 5
   seeds; docs/layout.md, "The rig's mask").

The tolerances of the scene's geometry (gaps, the samples' spread) are angles
(:class:`LineConfig`), turned into this camera's pixels once (:meth:`LineConfig.in_pixels` with
:attr:`BearingTable.pixel_deg`); the inlier distance is the edges' noise, pixels; the smallest
line is a
count of support pixels that grows with the log of the image's size (Desolneux, Moisan, Morel's
number of false alarms), and the blur and Canny thresholds stay in pixels and gray levels (the
image's sampling and noise): the same scene gives the same lines at 640x480 and 1280x1024
(``tests/unit/test_scale_invariance.py``).

Lifting costs nothing per frame: :class:`BearingTable` holds every pixel's bearing and angular
size for one calibration (built once, from any :class:`hal.camera_model.CameraModel`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from pipeline.geometry import nominal_down
from pipeline.kernels.lines import (
    _assemble,
    _extract_lines,
    _gather_rows,
    _lines_order,
    _trace_boundaries,
)
from pipeline.tunables import check_ranges, tunable

#: the camera's vertical when the wearer is upright, by calibration model: the catadioptric
#: camera's optical axis is the mirror axis (vertical on an upright helmet); a pinhole camera
#: looks forward with image rows along the vertical (camera y = down).


#: the pixel the angular defaults were chosen on, deg: the median angular size of a pixel of the
#: simulated helmet's 640x480 frames in their line area (:attr:`BearingTable.pixel_deg`,
#: 0.36480 deg); each ``..._deg`` default below is its former pixel value times it, to 4 digits
SIM_PIXEL_DEG = 0.3648
#: the valid pixels of those frames (:attr:`BearingTable.n_valid`): no camera is reduced to a
#: frame of fewer (:func:`working_factor`)
SIM_VALID_PIXELS = 128961


def to_pixels(deg: float, pixel_deg: float) -> float:
    """An angle ``deg`` (degrees) in pixels of ``pixel_deg`` degrees (the camera's
    :attr:`BearingTable.pixel_deg`), rounded to 1e-4 px: a default given in degrees to four
    digits is then exactly its pixel value on the camera it was chosen on (Canny's thresholds
    are floored to integers: 14.9999 would not be 15)."""
    return round(float(deg) / float(pixel_deg), 4)


@dataclass(frozen=True)
class LineConfig:
    """Tunables of :func:`extract_lines` (``[lines]`` of the configuration). Geometric
    distances are angles on the sphere, deg: each is turned into pixels of the camera's median
    pixel angle (:attr:`BearingTable.pixel_deg`, :func:`to_pixels`), then into an angle per
    point with that point's own pixel angle, so they mean the same at any image size or field
    of view. The smallest line is an a-contrario count (:meth:`min_pixels`); the blur is in
    pixels and the Canny thresholds follow the image's own noise.

    Defaults, each chosen on the simulator's 640x480 catadioptric frames (a pixel of
    :data:`SIM_PIXEL_DEG` = 0.3648 deg; ``omnihelm eval lines``), the angles written as that
    many pixels of it (the table in ``docs/place.md``):

    - ``canny_sigma`` 1 px: the blur before Canny, against the sensor's noise and aliasing,
      which live in pixels (a blur in angle, 1.6 px at 1024x768, loses the faint creases);
    - ``canny_low`` / ``canny_high`` 15 / 45: floors of the Canny thresholds, the 3x3 Sobel's L1
      magnitude after that blur (a step's gradient per pixel does not depend on the image's
      size when the blur is in pixels). Low for 8-bit images because the creases between two
      walls of the same paint differ only by their shading (40/100 found 68 % of the
      simulator's GT lines longer than 40 px, 15/45 79 %; lower still mostly adds texture).
      The rule is the image's noise: the thresholds are ``noise_low`` / ``noise_high``
      (2.5 / 5) x the median Sobel magnitude that its noise alone would give
      (:func:`noise_sigma`, :func:`noise_gain`) when that is higher: pure noise then rarely
      seeds an edge (its magnitudes are about Rayleigh: 5 x the median is past the 99.99 %
      point) or continues one;
    - ``inlier_px`` 1.5 px: Bermudez et al.'s 0.002 x 1024 rows (2 px) made slightly stricter
      for 640x480 frames; in pixels at any size (turned into an angle with each point's own
      pixel angle): it is the edges' localisation noise, and Canny localises to a pixel
      whatever the pixel's angle (in angle, 2.4 px at 1024x768, it cost ``omnihelm eval
      layout`` 0.05 of room IoU);
    - ``alignment_p`` 0.3: the smallest line (and boundary) is the support count ``k`` at which
      ``N^2 p^k`` false lines are expected in a frame of ``N`` valid pixels is about one
      (:meth:`min_pixels`; ``N^2`` the pairs of end points, Desolneux et al.'s number of tests):
      20 px on the simulator's 640x480 frames (it keeps their short door jambs; ``p`` was
      chosen for that), 21 px at 1024x768, 22 px at 1280x1024. An angle instead (7.3 deg = 20
      px at 640x480) would be 32 px at 1024x768 and lose the short wall edges the layout needs
      (measured: ``omnihelm eval layout`` room IoU 0.910 -> 0.871, cluttered room 0.807 ->
      0.692, ceiling estimated; ``docs/place.md``);
    - ``min_sample_deg`` 2.9184 (8 px), ``gap_deg`` 1.4592 (4 px), ``pair_window_deg`` 5.8368
      (16 px): the RANSAC samples' spread, the largest gap within a line, and how far along
      the boundary the second sample is drawn, the seed's pixel values;
    - the counts (``iterations`` 64, ``score_sample`` 128, ``max_failures`` 2, ``max_lines``) do
      not depend on the image's size;
    - ``working_pixel_deg`` :data:`SIM_PIXEL_DEG` (0.3648 deg): the pixel angle every setting
      above was chosen on. A camera whose pixel is finer is analysed on its image reduced by
      the largest integer factor that keeps its pixel at most that and its frame at least
      that frame's valid pixels (:data:`SIM_VALID_PIXELS`; :func:`working_factor`; box
      averaging, :func:`reduce_image`) with its table to match (:meth:`BearingTable.working`),
      so that the blur, the Canny thresholds, the inlier distance and the smallest line, which
      are pixels and counts, mean about the same at every image size: a 1280x1024 helmet
      (0.171 deg) is analysed at 640x512 (0.342 deg), a 640x480 or 1024x768 one (or a 640x480
      pinhole) as it is. A scale-space choice, as LSD's default 0.8 sub-sampling (von Gioi et
      al.) and Lindeberg's inner scale: a finer sampling of the same optics resolves texture
      the settings were not chosen for (the real rooms at 1280x1024 gave 2.4x the lines of
      640x480). 0 keeps the camera's own pixels.

    A real camera with more texture or noise than the simulator's walls: raise ``noise_low`` /
    ``noise_high`` (or the floors) first.
    """

    canny_low: float = tunable(15.0, ge=0)  #: Canny low threshold floor (3x3 Sobel, L1)
    canny_high: float = tunable(45.0, ge=0)  #: Canny high threshold floor, the same
    canny_sigma: float = tunable(1.0, ge=0)  #: Gaussian blur before Canny, pixels (0: none)
    #: Canny low >= this x the median Sobel magnitude of the image noise
    noise_low: float = tunable(2.5, ge=0)
    noise_high: float = tunable(5.0, ge=0)  #: Canny high >= this x the same
    #: chance that a pixel of a random boundary supports a line (the a-contrario smallest line)
    alignment_p: float = tunable(0.3, gt=0, lt=1)
    #: a pixel is on a line within this distance, pixels (of that pixel's own angle)
    inlier_px: float = tunable(1.5, gt=0)
    #: the two RANSAC samples are at least this far apart, deg (2.9184 = 8 px at 640x480)
    min_sample_deg: float = tunable(2.9184, ge=0)
    #: a line has no gap longer than this, deg (1.4592 = 4 px at 640x480)
    gap_deg: float = tunable(1.4592, gt=0)
    iterations: int = tunable(64, ge=1)  #: RANSAC samples per fit at most (fewer once 99 % sure)
    #: hypotheses are scored on at most this many points of a boundary
    score_sample: int = tunable(128, ge=1)
    #: the 2nd sample is within this angle of the 1st along the boundary, deg (16 px at 640x480)
    pair_window_deg: float = tunable(5.8368, gt=0)
    max_failures: int = tunable(2, ge=1)  #: failed fits in a row before a boundary is given up
    max_lines: int = tunable(4096, ge=1)  #: lines per frame at most
    #: the lines are found on the image reduced to about this pixel angle, deg (an integer
    #: factor, :func:`working_factor`; 0: the camera's own pixels)
    working_pixel_deg: float = tunable(SIM_PIXEL_DEG, ge=0)
    seed: int = 1  #: RANSAC seed (the same image gives the same lines)

    def __post_init__(self) -> None:
        check_ranges(self)
        if not self.canny_low <= self.canny_high:
            raise ValueError(
                f"canny_low = {self.canny_low}: expected <= canny_high ({self.canny_high})"
            )
        if not self.noise_low <= self.noise_high:
            raise ValueError(
                f"noise_low = {self.noise_low}: expected <= noise_high ({self.noise_high})"
            )

    def min_pixels(self, n_pixels: int) -> int:
        """The smallest line, support pixels, in a frame of ``n_pixels`` valid pixels: the
        ``k`` (rounded, at least 3) with ``n_pixels^2 * alignment_p^k = 1``, one false line
        expected per frame (Desolneux, Moisan, Morel: the number of tests grows with the image,
        the count only with its log)."""
        k = 2.0 * math.log(max(int(n_pixels), 2)) / -math.log(self.alignment_p)
        return max(3, int(round(k)))

    def in_pixels(self, pixel_deg: float, n_pixels: int) -> LinePixels:
        """These settings in pixels of ``pixel_deg`` degrees (:func:`to_pixels`) on a frame of
        ``n_pixels`` valid pixels (:meth:`min_pixels`)."""
        return LinePixels(
            min_pixels=self.min_pixels(n_pixels),
            inlier=float(self.inlier_px),
            min_sample=to_pixels(self.min_sample_deg, pixel_deg),
            gap=max(1.0, to_pixels(self.gap_deg, pixel_deg)),
            pair_window=max(1, int(round(to_pixels(self.pair_window_deg, pixel_deg)))),
        )


@dataclass(frozen=True)
class LinePixels:
    """:class:`LineConfig`'s angles in one camera's pixels (:meth:`LineConfig.in_pixels`): the
    smallest line (edge pixels), the inlier distance, the samples' spread, the largest gap (px)
    and the pair window (points)."""

    min_pixels: int
    inlier: float
    min_sample: float
    gap: float
    pair_window: int


#: a camera within this fraction of ``k`` times finer than the working pixel is reduced by
#: ``k`` (:func:`working_factor`): the median pixel angle of a frame exactly twice as fine
#: is 0.015 % off half (1280x960 against 640x480), not a coarser working pixel
WORKING_TOLERANCE = 0.01


#: the band left out on both sides of the mirror ring, fraction of its outer radius (module doc)
RING_MARGIN = 0.02


def rim_margin_px(r_max: float, ring_margin: float = RING_MARGIN) -> float:
    """The pixels left out inside the mirror ring's rims, px: ``max(3 px, ring_margin *
    r_max)`` (the rim and the camera's reflection are blurred circles, not lines)."""
    return max(3.0, ring_margin * r_max)


def pixel_angle(bearings: np.ndarray) -> np.ndarray:
    """(H, W) float64 angular size of each pixel, rad: the mean angle between its bearing and its
    right and lower neighbours' (the last column and row take their neighbour's); pixels without
    a ray (NaN ``bearings``) take the median of the others (1e-3 rad if none has one).

    Parameters
    ----------
    bearings
        (H, W, 3) float64 unit bearings of the pixel centres, NaN where a pixel has no ray.
    """
    h, w = bearings.shape[:2]
    ok = np.isfinite(bearings[..., 0])
    b = np.where(ok[..., None], bearings, 0.0)
    right = np.full((h, w), np.nan)
    down = np.full((h, w), np.nan)
    right[:, :-1] = np.arccos(np.clip(np.einsum("ijk,ijk->ij", b[:, :-1], b[:, 1:]), -1, 1))
    down[:-1, :] = np.arccos(np.clip(np.einsum("ijk,ijk->ij", b[:-1], b[1:]), -1, 1))
    right[:, -1] = right[:, -2]
    down[-1, :] = down[-2, :]
    both = np.stack([right, down])
    both[:, ~ok] = np.nan
    good = np.isfinite(both) & (both > 0)
    n_good = good.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        ang = np.where(good, both, 0.0).sum(axis=0) / n_good
    ang[n_good == 0] = np.nan
    fallback = float(np.nanmedian(ang)) if np.isfinite(ang).any() else 1e-3
    return np.ascontiguousarray(np.where(np.isfinite(ang), ang, fallback))


class BearingTable:
    """Per-calibration lookup tables: every pixel's bearing, angular size and validity.

    Attributes
    ----------
    size : (int, int)
        ``(width, height)`` of the images it is for.
    bearings : (H, W, 3) float64
        Unit bearing of each pixel centre, camera frame (x right, y down, z optical axis); NaN
        where the pixel has no ray.
    pixel_angle : (H, W) float64
        Angular size of each pixel, rad: the mean angle to its right and lower neighbours.
    valid : (H, W) bool
        Pixels that may carry lines: a ray, and inside the mirror ring shrunk on both sides by
        ``max(3 px, ring_margin * r_max)`` (when the calibration has a ring): the rim and the
        reflection's edge are blurred circles that would otherwise give arcs of lines; without
        the rig's own pixels (``scene``: the calibration's rig mask, ``[mirror] rig_mask``),
        whose edges are lines at a fixed place in every frame.
    area : (H, W) bool
        Where the lines are found: ``valid`` with the rig's pixels (:attr:`rig`). The edges, the
        image's noise, :attr:`n_valid` and :attr:`pixel_deg` are taken on it, so that a rig mask
        changes nothing but which lines are the rig's (module doc, step 4).
    rig : (H, W) bool or None
        The rig mask's pixels inside the ring's margins (None: no rig mask): a scene line
        crossing the rig stays one boundary and one line; the lines lying mostly on it are
        dropped whole (:func:`drop_rig_lines`).
    n_valid : int
        How many pixels are in :attr:`area` (the a-contrario smallest line counts tests with
        it).
    pixel_deg : float
        The camera's pixel in angle, deg: the median of ``pixel_angle`` over the :attr:`area`
        pixels (over those with a ray if none is). The angular settings of the lines and
        the odometry are turned into pixels with it (:func:`to_pixels`).
    ring : (cx, cy, r_min, r_max) or None
        The mirror ring, pixels (None: no ring, e.g. a pinhole camera).
    upright : (3,) float64
        The camera's vertical on an upright wearer (:func:`pipeline.geometry.nominal_down`), the
        vertical prior when no gravity is known.
    model : str
        The calibration's model name.
    fingerprint : str
        :meth:`hal.calibration.Calibration.fingerprint` of the calibration (``""`` if built
        from a bare model).
    """

    def __init__(
        self,
        model,
        *,
        ring: tuple[float, float, float, float] | None = None,
        ring_margin: float = RING_MARGIN,
        scene: np.ndarray | None = None,
        model_name: str = "omni",
        fingerprint: str = "",
    ) -> None:
        w, h = model.size
        self.size = (int(w), int(h))
        self.bearings = np.ascontiguousarray(model.lift_grid(), dtype=np.float64)
        ok = np.isfinite(self.bearings[..., 0])
        self.pixel_angle = pixel_angle(self.bearings)
        valid = ok.copy()
        self.ring = None
        if ring is not None:
            cx, cy, r0, r1 = (float(x) for x in ring)
            self.ring = (cx, cy, r0, r1)
            v, u = np.mgrid[0:h, 0:w]
            r = np.hypot(u - cx, v - cy)
            margin = rim_margin_px(r1, ring_margin)
            valid &= (r > r0 + margin) & (r < r1 - margin)
        self.area = valid.copy()  # the ring: a rig mask does not cut edges (module doc, step 4)
        self.rig = None
        if scene is not None:
            if scene.shape != valid.shape or scene.dtype != np.bool_:
                raise ValueError(f"scene mask must be a bool array of shape {valid.shape}")
            self.rig = valid & ~scene
            valid &= scene
        self.valid = valid
        self.n_valid = int(np.count_nonzero(self.area))
        where = self.area if self.area.any() else ok
        self._area_u8 = self.area.astype(np.uint8)
        self.pixel_deg = (
            math.degrees(float(np.median(self.pixel_angle[where]))) if where.any() else 0.05
        )
        self.model = model_name
        self.upright = nominal_down(model_name)
        self.fingerprint = fingerprint
        #: native pixels per pixel of this table (1: the camera's own image), and that size
        self.factor = 1
        self.native_size = self.size
        self._source = (model, ring, ring_margin, scene)
        self._working: dict[int, BearingTable] = {}

    def working(self, working_pixel_deg: float) -> BearingTable:
        """The table of this camera's image reduced to about ``working_pixel_deg`` (deg; 0:
        this table): reduced by :func:`working_factor` (built once, kept). Its pixel ``(u',
        v')`` is the mean of the ``factor`` x ``factor`` block of native pixels whose centre is
        ``u = factor (u' + 0.5) - 0.5`` (:func:`reduce_image`; the last rows and columns that
        do not fill a block are left out); its bearings are the native model's at those
        centres, its ring scaled, its rig mask the blocks wholly of the scene, and its
        :attr:`factor` and :attr:`native_size` say what it was reduced from."""
        k = working_factor(self.pixel_deg, working_pixel_deg, self.n_valid)
        w, h = self.size
        if k == 1 or self.factor != 1 or w // k < 2 or h // k < 2:
            return self
        if k not in self._working:
            model, ring, ring_margin, scene = self._source
            if ring is not None:
                cx, cy, r0, r1 = ring
                ring = ((cx + 0.5) / k - 0.5, (cy + 0.5) / k - 0.5, r0 / k, r1 / k)
            if scene is not None:
                hh, ww = h // k, w // k
                scene = scene[: hh * k, : ww * k].reshape(hh, k, ww, k).all(axis=(1, 3))
            t = BearingTable(
                _ReducedModel(model, k),
                ring=ring,
                ring_margin=ring_margin,
                scene=scene,
                model_name=self.model,
                fingerprint=self.fingerprint,
            )
            t.factor = k
            t.native_size = self.size
            self._working[k] = t
        return self._working[k]

    @classmethod
    def from_calibration(cls, calibration, *, ring_margin: float = RING_MARGIN) -> BearingTable:
        """The table of a :class:`hal.calibration.Calibration` (its mirror ring and rig mask,
        if any)."""
        ring = scene = None
        if calibration.mirror is not None:
            (cx, cy), (r0, r1) = calibration.mirror.center, calibration.mirror.radius
            ring = (cx, cy, r0, r1)
            scene = calibration.mirror.rig_scene(calibration.size)
        return cls(
            calibration.camera_model(),
            ring=ring,
            ring_margin=ring_margin,
            scene=scene,
            model_name=calibration.model,
            fingerprint=calibration.fingerprint(),
        )

    def check_image(self, image: np.ndarray, what: str = "image") -> np.ndarray:
        """``image`` as a C-contiguous (H, W) uint8 array of this table's size.

        Raises
        ------
        ValueError
            Not 2-D uint8 (colour images must be converted first) or not the calibration's size.
        """
        if not isinstance(image, np.ndarray) or image.ndim != 2 or image.dtype != np.uint8:
            desc = getattr(image, "shape", type(image).__name__)
            raise ValueError(f"{what}: expected a gray (H, W) uint8 image, got {desc}")
        h, w = image.shape
        if (w, h) != self.size:
            raise ValueError(
                f"{what}: image is {w}x{h}, the calibration is for {self.size[0]}x{self.size[1]}"
            )
        return np.ascontiguousarray(image)

    def __repr__(self) -> str:
        return f"BearingTable(model={self.model!r}, size={self.size}, ring={self.ring})"


def working_factor(pixel_deg: float, working_pixel_deg: float, n_valid: int | None = None) -> int:
    """The integer reduction of a camera of ``pixel_deg`` (deg, :attr:`BearingTable.pixel_deg`)
    and ``n_valid`` valid pixels (:attr:`BearingTable.n_valid`; None: not bounded by it) for a
    working pixel of ``working_pixel_deg`` (deg): the largest whole factor at which the
    camera is analysed neither coarser than the frame the settings were chosen on (its pixel
    at most ``working_pixel_deg``) nor on fewer pixels (``n_valid / k^2`` at least
    :data:`SIM_VALID_PIXELS`), both within :data:`WORKING_TOLERANCE`; at least 1 (1 when
    ``working_pixel_deg`` is 0: the camera's own pixels). The simulated helmet at 1280x1024
    (0.171 deg, ratio 2.13) or 1280x960 (ratio 1.9997) is reduced by 2, at 1024x768 (ratio 1.60)
    or 640x480 not at all; a 640x480 pinhole (0.093 deg: ratio 3.94, but 307,200 pixels) not
    at all: a narrow camera's fine pixel is its field of view, not a finer sampling of it."""
    if not (working_pixel_deg > 0 and pixel_deg > 0):
        return 1
    k = max(1, int(math.floor(working_pixel_deg / pixel_deg * (1.0 + WORKING_TOLERANCE))))
    if n_valid is not None:
        while k > 1 and n_valid * (1.0 + WORKING_TOLERANCE) < SIM_VALID_PIXELS * k * k:
            k -= 1
    return k


def reduce_image(image: np.ndarray, factor: int) -> np.ndarray:
    """``image`` (H, W) reduced by the integer ``factor``: each output pixel the mean of a
    ``factor`` x ``factor`` block (OpenCV's area interpolation at an integer ratio, rounded to
    the input's type); the last ``H % factor`` rows and ``W % factor`` columns are left out, so
    that pixel centres map as ``u = factor (u' + 0.5) - 0.5`` (:meth:`BearingTable.working`)."""
    if factor == 1:
        return image
    h, w = image.shape[:2]
    hh, ww = h // factor, w // factor
    block = np.ascontiguousarray(image[: hh * factor, : ww * factor])
    return cv2.resize(block, (ww, hh), interpolation=cv2.INTER_AREA)


class _ReducedModel:
    """What :class:`BearingTable` needs of a camera model (``size``, ``lift_grid``) for its image
    reduced by ``factor``: the native model's bearings at the blocks' centres."""

    def __init__(self, model, factor: int) -> None:
        w, h = model.size
        self.model = model
        self.factor = int(factor)
        self.size = (int(w) // self.factor, int(h) // self.factor)

    def lift_grid(self) -> np.ndarray:
        w, h = self.size
        v, u = np.mgrid[0:h, 0:w]
        px = np.stack([u.ravel(), v.ravel()], axis=1).astype(np.float64)
        px = self.factor * (px + 0.5) - 0.5
        return self.model.lift(px).reshape(h, w, 3)


@dataclass(frozen=True)
class LineSet:
    """The lines of one frame, struct-of-arrays.

    Line ``i`` owns points ``offsets[i]:offsets[i + 1]`` of ``pixels`` and ``bearings``, ordered
    along its great circle (so the first and last are its end points).

    Attributes
    ----------
    normals : (L, 3) float64
        Unit normal of each line's plane (with the viewpoint), camera frame; ``n . s = 0`` on it.
    offsets : (L + 1,) int64
    pixels : (P, 2) float64
        ``[u, v]`` of each edge pixel of a line, pixels of the camera's own image (the centre
        of its block when the lines were found on a reduced image,
        :attr:`LineConfig.working_pixel_deg`).
    bearings : (P, 3) float64
        Their unit bearings.
    lengths : (L,) int64
        Edge pixels of each line (the paper's "edges"; the LIS histograms count them), of the
        image the lines were found on (the working one).
    arcs : (L,) float64
        Angle each line spans on its great circle, rad.
    image_size : (int, int)
        ``(width, height)`` of the frame.
    upright : (3,) float64
        The table's :attr:`BearingTable.upright` (the vertical prior without gravity).
    """

    normals: np.ndarray
    offsets: np.ndarray
    pixels: np.ndarray
    bearings: np.ndarray
    lengths: np.ndarray
    arcs: np.ndarray
    image_size: tuple[int, int]
    upright: np.ndarray

    def __len__(self) -> int:
        return int(self.normals.shape[0])

    def line_pixels(self, i: int) -> np.ndarray:
        """``(K, 2)`` pixels of line ``i``."""
        return self.pixels[self.offsets[i] : self.offsets[i + 1]]

    def line_bearings(self, i: int) -> np.ndarray:
        """``(K, 3)`` bearings of line ``i``."""
        return self.bearings[self.offsets[i] : self.offsets[i + 1]]

    def point_line(self) -> np.ndarray:
        """``(P,)`` int64: the line of each point."""
        return np.repeat(np.arange(len(self), dtype=np.int64), np.diff(self.offsets))


_NOISE_GAIN: dict[float, float] = {}


def noise_gain(sigma: float) -> float:
    """Median 3x3-Sobel L1 magnitude of unit white noise after a Gaussian blur of ``sigma``
    (measured once on a seeded 256x256 noise image)."""
    if sigma not in _NOISE_GAIN:
        noise = np.random.default_rng(0).normal(size=(256, 256)).astype(np.float32)
        if sigma > 0:
            noise = cv2.GaussianBlur(noise, (0, 0), sigma)
        gx = cv2.Sobel(noise, cv2.CV_32F, 1, 0, ksize=3)
        gy = cv2.Sobel(noise, cv2.CV_32F, 0, 1, ksize=3)
        _NOISE_GAIN[sigma] = float(np.median(np.abs(gx) + np.abs(gy)))
    return _NOISE_GAIN[sigma]


def noise_sigma(image: np.ndarray, table: BearingTable) -> float:
    """Robust estimate of the image noise, gray levels: the MAD of horizontal neighbour
    differences on every 4th row of the table's area (flat walls dominate an indoor frame, so the
    median sees the noise, not the edges); 0 for a clean 8-bit image."""
    rows = image[::4].astype(np.int16)
    ok = table.area[::4, 1:] & table.area[::4, :-1]
    d = (rows[:, 1:] - rows[:, :-1])[ok]
    if d.size < 100:
        return 0.0
    med = _int_median(d + 255) - 255  # medians of integers by counting: O(n)
    return float(1.4826 * _int_median(np.abs(d - med)) / math.sqrt(2.0))


def _int_median(x: np.ndarray) -> int:
    """Lower median of non-negative integers."""
    cum = np.cumsum(np.bincount(x))
    return int(np.searchsorted(cum, (x.size + 1) // 2))


def canny_thresholds(image: np.ndarray, table: BearingTable, config: LineConfig):
    """``(low, high)``: the configured thresholds, raised above the image's own noise (see
    :class:`LineConfig`)."""
    g = noise_sigma(image, table) * noise_gain(config.canny_sigma)
    return max(config.canny_low, config.noise_low * g), max(
        config.canny_high, config.noise_high * g
    )


def detect_edges(image: np.ndarray, table: BearingTable, config: LineConfig) -> np.ndarray:
    """Canny edges of ``image`` inside the table's :attr:`area <BearingTable.area>` (its valid
    area and the rig's pixels: a rig mask does not cut a boundary), (H, W) uint8 (255 = edge)."""
    img = image
    if config.canny_sigma > 0:
        img = cv2.GaussianBlur(image, (0, 0), config.canny_sigma)
    low, high = canny_thresholds(image, table, config)
    edges = cv2.Canny(img, low, high, apertureSize=3)
    return cv2.bitwise_and(edges, edges, mask=table._area_u8)


def extract_lines(
    image: np.ndarray, table: BearingTable, config: LineConfig = LineConfig()
) -> LineSet:
    """The scene lines of one gray frame (see the module docstring for the method).

    Parameters
    ----------
    image : (H, W) uint8
        The frame, of the table's size.
    table
        The :class:`BearingTable` of its calibration.
    config
        Tunables.

    Returns
    -------
    LineSet
        Found on the image reduced to ``config.working_pixel_deg`` (:meth:`BearingTable.working`);
        its pixels in the camera's own image.

    Raises
    ------
    ValueError
        ``image`` is not (H, W) uint8 of the calibration's size.
    """
    image = table.check_image(image)
    native = table
    table = native.working(config.working_pixel_deg)
    image = reduce_image(image, table.factor)
    px = config.in_pixels(table.pixel_deg, table.n_valid)
    edges = detect_edges(image, table, config)
    h, w = image.shape
    n_edges = int(np.count_nonzero(edges))
    flat = np.empty(n_edges, np.int64)
    comp_off = np.empty(n_edges // px.min_pixels + 2, np.int64)
    n_pts, n_b = _trace_boundaries(edges, px.min_pixels, flat, comp_off)
    if n_b == 0:
        return _empty(native)
    flat = flat[:n_pts]
    comp_off = comp_off[: n_b + 1]
    bear = np.empty((flat.size, 3))
    pix_ang = np.empty(flat.size)
    _gather_rows(flat, table.bearings.reshape(-1, 3), table.pixel_angle.reshape(-1), bear, pix_ang)
    normals = np.empty((config.max_lines, 3))
    line_of = np.empty(flat.size, np.int64)
    t_along = np.zeros(flat.size)
    n_lines = _extract_lines(
        bear,
        pix_ang,
        comp_off,
        px.inlier,
        px.min_sample,
        px.gap,
        int(config.iterations),
        int(config.score_sample),
        px.pair_window,
        px.min_pixels,
        int(config.max_failures),
        int(config.seed),
        normals,
        line_of,
        t_along,
    )
    if n_lines < 0:  # more lines than max_lines: keep what was found (the kernel stopped there)
        n_lines = config.max_lines
        line_of[line_of >= n_lines] = -1
    if table.rig is not None and n_lines:
        n_lines = drop_rig_lines(line_of, flat, table.rig.reshape(-1), n_lines, normals)
    sel = np.empty(flat.size, np.int64)
    offsets = np.empty(n_lines + 1, np.int64)
    _lines_order(line_of, t_along, n_lines, sel, offsets)
    sel = sel[: offsets[-1]]
    per_line = np.diff(offsets)
    pixels = np.empty((sel.size, 2))
    bearings = np.empty((sel.size, 3))
    tt = np.empty(sel.size)
    _assemble(sel, flat, bear, t_along, w, pixels, bearings, tt)
    if table.factor != 1:  # the blocks' centres in the camera's own pixels
        pixels = table.factor * (pixels + 0.5) - 0.5
    arcs = np.zeros(n_lines)
    if n_lines:
        first, last = offsets[:-1], offsets[1:] - 1
        arcs = tt[last] - tt[first]
        arcs = np.where(arcs < 0, arcs + 2 * math.pi, arcs)
    return LineSet(
        normals=np.ascontiguousarray(normals[:n_lines]),
        offsets=offsets,
        pixels=pixels,
        bearings=bearings,
        lengths=per_line,
        arcs=arcs,
        image_size=native.size,
        upright=native.upright.copy(),
    )


#: a line is the rig's when more than this share of its points lie on the rig mask (a majority)
RIG_LINE_SHARE = 0.5


def drop_rig_lines(
    line_of: np.ndarray, flat: np.ndarray, rig: np.ndarray, n_lines: int, normals: np.ndarray
) -> int:
    """Drop the rig's lines (module doc, step 4), in place: the lines ``0..n_lines-1`` with
    more than :data:`RIG_LINE_SHARE` of their points on ``rig``; the others are numbered again
    in order, their normals moved up. Returns how many lines are left.

    Parameters
    ----------
    line_of : (P,) int64
        Each boundary point's line, -1 for none (set to -1 for a dropped line's points).
    flat : (P,) int64
        Each point's pixel, a row-major index into ``rig``.
    rig : (H * W,) bool
        :attr:`BearingTable.rig`, flattened.
    n_lines
        How many lines ``line_of`` numbers.
    normals : (>= n_lines, 3) float64
        The lines' normals.
    """
    on = line_of >= 0
    ids = line_of[on]
    total = np.bincount(ids, minlength=n_lines)
    hidden = np.bincount(ids, weights=rig[flat[on]], minlength=n_lines)
    rigs = hidden > RIG_LINE_SHARE * total
    if not rigs.any():
        return n_lines
    keep = ~rigs
    new_id = np.where(keep, np.cumsum(keep) - 1, -1)
    line_of[on] = new_id[ids]
    n_left = int(keep.sum())
    normals[:n_left] = normals[:n_lines][keep]
    return n_left


def _empty(table: BearingTable) -> LineSet:
    return LineSet(
        normals=np.zeros((0, 3)),
        offsets=np.zeros(1, np.int64),
        pixels=np.zeros((0, 2)),
        bearings=np.zeros((0, 3)),
        lengths=np.zeros(0, np.int64),
        arcs=np.zeros(0),
        image_size=table.size,
        upright=table.upright.copy(),
    )


__all__ = [
    "pixel_angle",
    "BearingTable",
    "LineConfig",
    "LinePixels",
    "LineSet",
    "SIM_PIXEL_DEG",
    "SIM_VALID_PIXELS",
    "detect_edges",
    "drop_rig_lines",
    "extract_lines",
    "reduce_image",
    "to_pixels",
    "working_factor",
]

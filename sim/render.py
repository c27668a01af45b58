"""Ray-cast renderer of the simulated building for the helmet's camera (omni or pinhole).

Every pixel's bearing is lifted once through the calibration's camera model
(``calibration.camera_model().lift``) and cached; a frame turns the bearings into world rays with
``R_wc`` and marches them through the band grids of :mod:`sim.geometry` in one numba kernel
(:func:`sim.kernels._render`) that also shades them into a *linear* exposure (scene
radiance times the visit's gain: lamps and windows are several times brighter than a lit wall).
Then, as in a camera, in this order:

1. antialiasing where it matters: pixels on an edge (a range jump or a strong contrast with a
   neighbour, :class:`LookConfig`) get the mean of a 2 x 2 grid of sub-pixel rays;
2. what is not the scene (:class:`LookConfig`): the camera's own reflection inside ``r_min``
   (a dark textured disc: lens barrel rings and a hexagonal aperture); the camera housing
   outside ``r_max`` (dark, uneven, noisy like the rest of the sensor) with the mirror's
   bevelled rim; the rig's own parts in view, the mirror's support rod (a radial band) and the
   helmet's visor (a bulge beside the reflection), with their analytic antialiasing and their
   own range;
3. the optics, on the linear image: veiling glare (the light of saturated lamps, windows and
   sky scattered wide), a Gaussian blur of sigma ``AA_SIGMA`` px (plus the caller's ``blur``),
   so edges are not perfectly sharp; on an omni frame the blur grows to ``RIM_SIGMA`` at the
   rim, where a real mirror image is softest (so the rim is soft, not a 1-px step); the
   mirror's vignetting (radial darkening towards the rim);
4. the sensor and the camera's processing (:func:`sim.kernels._tone` and ``_finish``): the
   tone curve :func:`tone_curve` (a filmic S-curve that saturates the lamps and windows, then
   the sRGB gamma); a mild unsharp mask (``SHARPEN`` at ``SHARPEN_SIGMA`` px, as a camera's
   processing does: edges get its slight halo, not a perfect step); shot noise (``E_PER_UNIT``
   electrons at exposure 1) and read noise (``READ_NOISE_E`` electrons) carried through the
   tone curve, plus Gaussian noise of ``noise_sigma`` gray levels (the papers' setting);
   rounding to ``uint8``; ``sensor_noise=False`` leaves out the shot and read noise.

People (:mod:`sim.people`) are traced with the furniture; ``render(time_s=)`` says where
the walkers are. ``render(motion=)`` blurs the traced light along the camera's path over the
exposure (:mod:`sim.motion_blur`), after the antialiasing and before what is not the scene.

The range map holds the distance in metres along each pixel's bearing from the camera centre;
``inf`` where the ray leaves the building into the sky, ``nan`` where the pixel has no ray
(outside the mirror ring, inside the reflection disc, or no bearing); on the rig's parts the
distance of the part (``LookConfig.rod_range``, ``helmet_range``), on people the person's.
Range is not blurred (every pixel keeps its centre ray's).
"""

from __future__ import annotations

import logging
import math
import zlib
from dataclasses import dataclass, field

import cv2
import numpy as np

from sim import kernels as kern
from sim import lines as gt_lines
from sim import textures
from sim.accel import march_grid
from sim.geometry import CABIN_H, CELL, STOREY_H, Building
from sim.kernels import SHAPE_BOX, SHAPE_CYLINDER
from sim.lines import LineTruth
from sim.motion_blur import smear
from sim.people import People

log = logging.getLogger(__name__)

#: antialiasing blur (Gaussian sigma, px) applied to every frame
AA_SIGMA = 0.5
#: vignetting: brightness falls by this fraction from the inner ring to the mirror rim
VIGNETTE = 0.35
#: blur sigma (px) reached at the mirror rim (blended in from half-way out)
RIM_SIGMA = 1.1
#: electrons collected at linear exposure 1 (a small sensor's pixel at indoor light levels):
#: shot noise of about 2-3 gray levels in the mid-tones
E_PER_UNIT = 8000.0
#: read noise of the sensor, electrons
READ_NOISE_E = 3.0
#: the camera's sharpening: unsharp-mask amount and Gaussian sigma (px)
SHARPEN = 0.5
SHARPEN_SIGMA = 1.2
#: exposure scale into the filmic curve (ACES expects mid-grey at about 0.18)
TONE_SCALE = 0.6
#: the tone curve's table: exposures 0 .. TONE_MAX, nodes evenly spaced in sqrt(exposure) so the
#: dark tones get fine steps
TONE_MAX = 16.0
TONE_NODES = 4096


@dataclass(frozen=True)
class LookConfig:
    """What a real catadioptric frame has besides the scene (all on by default).

    Sizes are fractions of the mirror ring's outer radius ``r_max`` unless said otherwise.

    Attributes
    ----------
    aa_samples : int
        Rays per pixel at edges, the centre ray included (1: one ray per pixel everywhere; 3,
        the default: the centre and two at (+1/4, -1/4) and (-1/4, +1/4) px, spread along
        both axes at half the cost of a 2 x 2 grid's four extra rays; 5: the centre and the
        2 x 2 grid). Edge pixels are those whose range steps from a neighbour's by more than
        ``aa_range_jump`` (relative; a step, not the steady growth of the range over a surface
        seen at a grazing angle) or whose linear exposure, clipped where the tone curve
        saturates, differs by more than ``aa_contrast`` (natural log): silhouettes, lamp and
        window borders, high-contrast texture edges; not the far floor of a corridor nor the
        texture inside a saturated lamp.
    aa_range_jump, aa_contrast : float
    housing_gray : float
        Gray level of the camera housing around the mirror (the real indoor image: ~36, 29-53).
    housing_var : float
        Its low-frequency variation, gray levels.
    bezel_gray : float
        Peak gray level of the mirror's bevelled rim, lit from one side (kept below the
        scene's usual levels, so the scene's edge stays at ``r_max``, as on the shared real
        image where the rim is a thin, uneven bright line).
    bezel_width : float
        Width of the bevel outside ``r_max``.
    rod_azimuth : float
        Image angle of the mirror's support rod, rad (``atan2(v - cy, u - cx)``; None: no rod).
    rod_width : float
        Width of the rod's image at the inner ring (it narrows by a third to the rim).
    rod_range : float
        Distance of the rod from the camera centre, m (its range in the range map).
    helmet_width, helmet_extra : float
        The helmet seen just outside the camera's own reflection: width of an annulus all
        round, and the extra at ``helmet_front`` (the visor's bulge, a cos^4 lobe), fractions
        of the ring's width ``r_max - r_min``. By default only the visor shows: an annulus all
        round would move the dark disc's visible edge off the calibration's ``r_min``.
    helmet_front : float
        Image angle of the visor, rad.
    helmet_range : float
        Distance of the helmet's rim, m.
    glare : float
        Share of the light above exposure 1 (lamps, windows, sky) scattered as veiling glare
        over ``glare_sigma`` (a lens's halo round saturated highlights).
    glare_sigma : float
    """

    aa_samples: int = 3
    aa_range_jump: float = 0.05
    aa_contrast: float = 1.0
    housing_gray: float = 36.0
    housing_var: float = 9.0
    bezel_gray: float = 60.0
    bezel_width: float = 0.012
    rod_azimuth: float | None = 2.3
    rod_width: float = 0.028
    rod_range: float = 0.05
    helmet_width: float = 0.0
    helmet_extra: float = 0.12
    helmet_front: float = math.pi / 2
    helmet_range: float = 0.12
    glare: float = 0.04
    glare_sigma: float = 0.05


def tone_curve(s: np.ndarray) -> np.ndarray:
    """Gray level (float, 0..255) of a linear exposure ``s`` (>= 0): the camera's response.

    The filmic S-curve of ACES (Narkowicz's fit) on ``TONE_SCALE * s``: a toe that deepens the
    shadows, a shoulder that saturates lamps and windows smoothly, then the sRGB transfer
    function (gamma about 1/2.2 with its linear toe). Mid-grey exposure 0.18 / TONE_SCALE maps to
    about gray 140; exposure 1 to about 220.
    """
    x = TONE_SCALE * np.asarray(s, dtype=np.float64)
    a = np.clip((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14), 0.0, 1.0)
    srgb = np.where(a <= 0.0031308, 12.92 * a, 1.055 * np.power(a, 1.0 / 2.4) - 0.055)
    return 255.0 * srgb


def _tone_table() -> tuple[np.ndarray, np.ndarray, float]:
    """(gray levels, d gray / d exposure, index scale) at the nodes of the tone table."""
    q = np.linspace(0.0, math.sqrt(TONE_MAX), TONE_NODES)
    s = q * q
    y = tone_curve(s)
    slope = np.gradient(y, s, edge_order=1)
    slope[0] = (tone_curve(1e-6) - y[0]) / 1e-6
    return (
        np.ascontiguousarray(y),
        np.ascontiguousarray(slope),
        (TONE_NODES - 1) / math.sqrt(TONE_MAX),
    )


_TONE_LUT, _TONE_SLOPE, _TONE_SCALE_IDX = _tone_table()


def inverse_tone(gray: np.ndarray) -> np.ndarray:
    """Linear exposure whose gray level is ``gray`` (the inverse of :func:`tone_curve`)."""
    q = np.linspace(0.0, math.sqrt(TONE_MAX), TONE_NODES)
    return np.interp(np.asarray(gray, dtype=np.float64), _TONE_LUT, q * q)


@dataclass
class RenderResult:
    """One rendered frame and its ground truth.

    Attributes
    ----------
    image : (H, W) uint8
    range : (H, W) float32
        Distance along each pixel's bearing, m (``inf`` sky, ``nan`` no ray).
    lines : list of LineTruth
    floor_polygon : (K, 2) float64
        Floor outline (world xy) of the space the camera is in; (0, 2) outside every space.
    place : str
        Place category at the camera.
    space_id : int
        Id of that space (-1 if none).
    """

    image: np.ndarray
    range: np.ndarray
    lines: list[LineTruth] = field(default_factory=list)
    floor_polygon: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    place: str = "outdoor"
    space_id: int = -1


#: width of the housing band outside the ring that goes through the sensor model (blur, glare
#: bleed, noise), px
HOUSING_BAND = 6.0
#: sub-pixel offsets of the extra rays of an edge pixel, px, in the order they are used: with
#: the centre ray, 3 rays spread along both axes; 5: the centre and a 2 x 2 grid
_AA_OFFSETS = np.array([[0.25, -0.25], [-0.25, 0.25], [-0.25, -0.25], [0.25, 0.25]])
#: linear exposure above which the edge test sees no contrast: gray 253 even at the rim's
#: vignetting (the tone curve leaves less than 2 gray levels above it)
_AA_SAT = float(inverse_tone(253.0)) / (1.0 - VIGNETTE)
#: no moving objects in a frame
_NO_DYN = np.zeros((0, 7), dtype=np.float64)


def _clutter_array(building: Building) -> np.ndarray:
    rows = []
    for c in building.clutter:
        rows.append(
            [
                float(SHAPE_BOX if c.shape == "box" else SHAPE_CYLINDER),
                c.center[0],
                c.center[1],
                c.half[0],
                c.half[1],
                math.cos(c.yaw),
                math.sin(c.yaw),
                c.z0,
                c.z1,
                float(c.material),
            ]
        )
    if not rows:
        return np.zeros((0, 10), dtype=np.float64)
    return np.ascontiguousarray(rows, dtype=np.float64)


def _pixel_angle(bearings: np.ndarray) -> float:
    """Median angle between horizontally adjacent bearings, rad (the footprint of a ray)."""
    a = bearings[:, :-1].reshape(-1, 3)
    b = bearings[:, 1:].reshape(-1, 3)
    ok = np.all(np.isfinite(a), axis=1) & np.all(np.isfinite(b), axis=1)
    if not ok.any():
        return 1e-3
    dots = np.clip(np.einsum("ij,ij->i", a[ok], b[ok]), -1.0, 1.0)
    return float(np.median(np.arccos(dots)))


def _ring_of(calibration, size: tuple[int, int]) -> tuple[float, float, float, float] | None:
    """(cx, cy, r_min, r_max) of the calibration's mirror ring, or None (pinhole)."""
    ring = getattr(calibration, "mirror", None)
    if ring is None:
        return None
    return (
        float(ring.center[0]),
        float(ring.center[1]),
        float(ring.radius[0]),
        float(ring.radius[1]),
    )


class Renderer:
    """Renders frames of a building through a calibrated camera.

    Parameters
    ----------
    building
        From :func:`sim.generate.generate_building`.
    calibration
        A :class:`hal.calibration.Calibration` (its ``camera_model()`` and ``mirror`` ring are
        used); a bare :class:`hal.camera_model.CameraModel` works too (no ring).
    visit
        Visit number: changes paint, posters and lighting of the same layout.

    Raises
    ------
    ValueError
        The camera model gives no pixel with a ray.
    """

    def __init__(
        self,
        building: Building,
        calibration,
        *,
        visit: int = 0,
        people: bool = True,
        look: LookConfig | None = None,
    ) -> None:
        model = calibration.camera_model() if hasattr(calibration, "camera_model") else calibration
        self.model = model
        bearings = model.lift_grid()
        self._setup(building, bearings, _ring_of(calibration, model.size), visit, people, look)

    @classmethod
    def from_bearings(
        cls,
        building: Building,
        bearings: np.ndarray,
        *,
        ring=None,
        visit: int = 0,
        people: bool = True,
        look: LookConfig | None = None,
    ) -> Renderer:
        """A renderer for a per-pixel bearing array (H, W, 3) (NaN rows: no ray); no GT lines.

        ``ring`` is ``(cx, cy, r_min, r_max)`` in pixels or None.
        """
        self = cls.__new__(cls)
        self.model = None
        self._setup(building, np.asarray(bearings, dtype=np.float64), ring, visit, people, look)
        return self

    def _setup(
        self,
        building: Building,
        bearings: np.ndarray,
        ring,
        visit: int,
        people: bool = True,
        look: LookConfig | None = None,
    ) -> None:
        if bearings.ndim != 3 or bearings.shape[2] != 3:
            raise ValueError(f"bearings must be (H, W, 3), got {bearings.shape}")
        h, w = bearings.shape[:2]
        self.building = building
        self.visit = int(visit)
        #: the people of this visit (None: an empty building)
        self.people = People(building, visit) if people else None
        self.look = look if look is not None else LookConfig()
        self.size = (w, h)
        self.ring = ring
        finite = np.all(np.isfinite(bearings), axis=2)
        vv, uu = np.mgrid[0:h, 0:w].astype(np.float64)
        if ring is not None:
            cx, cy, rmin, rmax = ring
            rr = np.hypot(uu - cx, vv - cy)
            self._outside = rr > rmax
            self._disc = rr < rmin
            rho = np.clip((rr - rmin) / max(rmax - rmin, 1e-9), 0.0, 1.0)
            vig = 1.0 - VIGNETTE * rho**2.5
            self._rim_weight = (np.clip((rho - 0.5) / 0.5, 0.0, 1.0) ** 2).astype(np.float32)
        else:
            self._outside = np.zeros((h, w), bool)
            self._disc = np.zeros((h, w), bool)
            rr = np.hypot(uu - (w - 1) / 2, vv - (h - 1) / 2) / math.hypot(w / 2, h / 2)
            vig = 1.0 - 0.3 * rr**2
            self._rim_weight = None
        traced = finite & ~self._outside & ~self._disc
        if not traced.any():
            raise ValueError("camera model gives no pixel with a ray inside the mirror ring")
        self._traced = traced
        # the pixels that go through the sensor model: the ring, the disc and a band of the
        # housing as wide as the blurs reach; beyond it the housing is a fixed picture (a dark,
        # smooth surface: the shared real image has a local std of 0.2 levels there)
        if ring is not None:
            self._dev = np.ascontiguousarray(
                np.flatnonzero(rr.reshape(-1) <= ring[3] + HOUSING_BAND), dtype=np.int64
            )
        else:
            self._dev = np.ascontiguousarray(np.arange(h * w), dtype=np.int64)
        self._pix_ang = _pixel_angle(bearings)
        self._pix = np.ascontiguousarray(np.flatnonzero(traced), dtype=np.int64)
        self._bear = np.ascontiguousarray(bearings.reshape(-1, 3)[self._pix])
        self._bearings = bearings
        self._vignette = np.ascontiguousarray(vig.reshape(-1), dtype=np.float32)
        self._disc_img = None
        self._housing_img = None
        self._housing_u8 = None
        if ring is not None:
            # the disc is drawn in gray levels; the pipeline works on linear exposure
            gray = self._reflection_disc(uu, vv)
            self._disc_img = (inverse_tone(gray) / np.maximum(vig, 1e-6)).astype(np.float32)
            gray = self._housing(uu, vv)
            self._housing_img = (inverse_tone(gray) / np.maximum(vig, 1e-6)).astype(np.float32)
            self._housing_u8 = np.rint(gray).astype(np.uint8).reshape(-1)
        self._rig = self._rig_parts(uu, vv, vig) if ring is not None else None
        self._aa_setup(bearings, traced)
        g = building.grid
        mg = march_grid(building)
        self._grid = tuple(
            np.ascontiguousarray(a)
            for a in (
                g.floor,
                g.space,
                g.kind,
                g.mat,
                mg.rect_id,
                mg.rects,
                mg.rect_fc,
                mg.rect_kind,
                mg.rect_obj,
            )
        )
        self._band_z = np.ascontiguousarray(g.band_z, dtype=np.float64)
        self._gorg = np.ascontiguousarray(g.origin, dtype=np.float64)
        self._obj_list = np.ascontiguousarray(mg.obj_list, dtype=np.int32)
        self._objs = _clutter_array(building)
        self._smat = np.ascontiguousarray(textures.space_materials(building, visit))
        self._cmat = np.ascontiguousarray(textures.clutter_materials(building, visit))
        self._edges = None

    def _housing(self, uu: np.ndarray, vv: np.ndarray) -> np.ndarray:
        """Gray levels around the mirror: the camera housing (dark, smoothly uneven) and the
        mirror's bevelled rim just outside ``r_max`` (a bright arc lit from one side)."""
        cx, cy, _, rmax = self.ring
        lk = self.look
        h, w = uu.shape
        rr = np.hypot(uu - cx, vv - cy)
        ang = np.arctan2(vv - cy, uu - cx)
        field = np.random.default_rng(4107).standard_normal((max(h // 96, 3), max(w // 96, 3)))
        field = cv2.resize(field.astype(np.float32), (w, h), interpolation=cv2.INTER_CUBIC)
        field /= max(float(field.std()), 1e-6)
        gray = lk.housing_gray + lk.housing_var * np.clip(field, -2.0, 2.5)
        bw = max(lk.bezel_width * rmax, 1.0)
        x = (rr - rmax) / bw
        bevel = np.exp(-((x - 0.6) ** 2) / 0.25) * (0.35 + 0.65 * np.cos(0.5 * (ang + 2.0)) ** 2)
        gray = gray + (lk.bezel_gray - lk.housing_gray) * bevel
        return np.clip(gray, 0.0, 255.0).astype(np.float32)

    def _rig_parts(self, uu: np.ndarray, vv: np.ndarray, vig: np.ndarray) -> dict | None:
        """Coverage (0..1, analytic antialiasing), linear exposure and range of the rig's own
        parts in view: the mirror's support rod (a radial band) and the helmet's rim (an
        annulus round the camera's reflection, wider at the visor). None if there are none."""
        cx, cy, rmin, rmax = self.ring
        lk = self.look
        rr = np.hypot(uu - cx, vv - cy)
        ang = np.arctan2(vv - cy, uu - cx)
        cover = np.zeros(uu.shape, np.float32)
        gray = np.zeros(uu.shape, np.float32)
        rng_m = np.full(uu.shape, np.nan, np.float32)
        width = rmax - rmin
        if lk.helmet_width > 0.0 or lk.helmet_extra > 0.0:
            wh = width * (
                lk.helmet_width
                + lk.helmet_extra * np.maximum(np.cos(ang - lk.helmet_front), 0.0) ** 4
            )
            edge = rmin + wh
            cov_h = np.clip(edge - rr + 0.5, 0.0, 1.0) * (rr >= rmin - 1.0)
            # matte plastic, its outer edge catching the light
            g_h = 55.0 + 25.0 * np.exp(-(((edge - rr) / 2.0) ** 2)) + 8.0 * np.cos(3.0 * ang)
            gray = np.where(cov_h > 0, g_h, gray)
            cover = np.maximum(cover, cov_h)
            rng_m = np.where(cov_h > 0.5, lk.helmet_range, rng_m)
        if lk.rod_azimuth is not None and lk.rod_width > 0.0:
            ca, sa = math.cos(lk.rod_azimuth), math.sin(lk.rod_azimuth)
            along = (uu - cx) * ca + (vv - cy) * sa
            across = -(uu - cx) * sa + (vv - cy) * ca
            frac = np.clip((along - rmin) / max(width, 1e-9), 0.0, 1.0)
            wr = lk.rod_width * rmax * (1.0 - frac / 3.0)
            cov_r = np.clip(wr / 2.0 - np.abs(across) + 0.5, 0.0, 1.0) * (along > rmin)
            cov_r *= along < rmax * (1.0 + 2.0 * lk.bezel_width)
            # brushed metal: dark with a specular line along its axis
            g_r = 30.0 + 110.0 * np.exp(-((across / np.maximum(0.18 * wr, 0.5)) ** 2))
            gray = np.where(cov_r > 0, np.maximum(g_r, gray * (cov_r < 1)), gray)
            cover = np.maximum(cover, cov_r)
            rng_m = np.where(cov_r > 0.5, lk.rod_range, rng_m)
        if not np.any(cover > 0):
            return None
        idx = np.flatnonzero(cover.reshape(-1) > 0)
        lin = (inverse_tone(gray) / np.maximum(vig, 1e-6)).astype(np.float32).reshape(-1)
        return {
            "idx": idx,
            "cover": cover.reshape(-1)[idx],
            "lin": lin[idx],
            # the range map keeps NaN where no ray is traced (outside the ring, the disc)
            "range_idx": np.flatnonzero(np.isfinite(rng_m.reshape(-1)) & self._traced.reshape(-1)),
            "range": rng_m.reshape(-1)[np.isfinite(rng_m.reshape(-1)) & self._traced.reshape(-1)],
        }

    def _aa_setup(self, bearings: np.ndarray, traced: np.ndarray) -> None:
        """Per traced pixel the change of its bearing per pixel in u and v (central
        differences; 0 where a neighbour has no ray): the sub-pixel rays of the edges."""
        b = bearings
        ju = np.zeros_like(b)
        jv = np.zeros_like(b)
        ju[:, 1:-1] = 0.5 * (b[:, 2:] - b[:, :-2])
        jv[1:-1] = 0.5 * (b[2:] - b[:-2])
        ju[~np.isfinite(ju)] = 0.0
        jv[~np.isfinite(jv)] = 0.0
        self._ju = np.ascontiguousarray(ju.reshape(-1, 3)[self._pix])
        self._jv = np.ascontiguousarray(jv.reshape(-1, 3)[self._pix])
        self._traced_1d = np.ascontiguousarray(traced.reshape(-1))
        self._traced_flat = np.zeros(traced.size, np.int64) - 1
        self._traced_flat[self._pix] = np.arange(self._pix.size)

    def _edge_pixels(self, rng_flat: np.ndarray, img_flat: np.ndarray) -> np.ndarray:
        """Flat indices of traced pixels on an edge (see :class:`LookConfig`)."""
        w, h = self.size
        edge = np.zeros(w * h, bool)
        kern._edge_mask(
            rng_flat,
            img_flat,
            self._traced_1d,
            w,
            h,
            float(self.look.aa_range_jump),
            float(self.look.aa_contrast),
            _AA_SAT,
            edge,
        )
        return np.flatnonzero(edge)

    def _reflection_disc(self, uu: np.ndarray, vv: np.ndarray) -> np.ndarray:
        """Gray levels of the camera's own reflection (lens barrel and aperture), float32."""
        cx, cy, rmin, _ = self.ring
        rr = np.hypot(uu - cx, vv - cy) / max(rmin, 1e-9)
        ang = np.arctan2(vv - cy, uu - cx)
        img = 30.0 + 12.0 * np.cos(rr * 22.0) * (rr > 0.55)  # barrel rings
        hexr = np.cos(np.pi / 6) / np.cos((ang % (np.pi / 3)) - np.pi / 6)
        img = np.where(rr < 0.45 * hexr, 12.0 + 6.0 * rr, img)  # the aperture
        img += 55.0 * np.exp(
            -(
                ((uu - cx + 0.3 * rmin) ** 2 + (vv - cy + 0.35 * rmin) ** 2)
                / (0.012 * rmin * rmin + 1e-9)
            )
        )  # a highlight
        img += 18.0 * np.clip((rr - 0.9) / 0.1, 0.0, 1.0)  # the rim of the lens housing
        return img.astype(np.float32)

    def _antialias(self, rng_flat, img_flat, R, t, b, cab, objs, gp, dyn) -> None:
        """Replace the exposure of the edge pixels by the mean of ``aa_samples`` rays: the
        centre ray and sub-pixel ones (``_AA_OFFSETS``); the range keeps the centre ray's."""
        edge = self._edge_pixels(rng_flat, img_flat)
        if edge.size == 0:
            return
        k = np.ascontiguousarray(self._traced_flat[edge])
        offs = _AA_OFFSETS[: min(int(self.look.aa_samples) - 1, len(_AA_OFFSETS))]
        n_s = offs.shape[0]
        m = n_s * k.size
        sub = np.empty((m, 3), np.float64)
        kern._subpixel_rays(self._bear, self._ju, self._jv, k, np.ascontiguousarray(offs), sub)
        sub_r = np.empty(m, np.float32)
        sub_i = np.empty(m, np.float32)
        self._cast(sub, np.arange(m, dtype=np.int64), R, t, cab, objs, gp, dyn, sub_r, sub_i)
        img_flat[edge] = (img_flat[edge] + sub_i.reshape(n_s, -1).sum(axis=0)) / (n_s + 1)

    def _light(
        self, R: np.ndarray, t: np.ndarray, exposure: float = 1.0, time_s: float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """The scene seen from ``(R, t)``, antialiased (step 1): its linear exposure and its
        range, (H * W,) float32 each (0 and NaN where no ray is traced)."""
        w, h = self.size
        cab = self.cabin_state(t)
        gp = textures.global_params(self.building, self.visit, float(exposure))
        gp[kern.G_PIX] = self._pix_ang
        objs, dyn = self._frame_objects(t, 0.0 if time_s is None else float(time_s))
        rng_flat = np.full(w * h, np.nan, dtype=np.float32)
        img_flat = np.zeros(w * h, dtype=np.float32)
        self._cast(self._bear, self._pix, R, t, cab, objs, gp, dyn, rng_flat, img_flat)
        if self.look.aa_samples > 1:
            self._antialias(rng_flat, img_flat, R, t, self.building, cab, objs, gp, dyn)
        return img_flat, rng_flat

    def _cast(self, bear, pix, R, t, cab, objs, gp, dyn, out_range, out_img) -> None:
        """Trace and shade the rays ``bear`` (N, 3) (camera frame) from ``t`` into pixels
        ``pix`` (N,) int64 of ``out_range`` and ``out_img`` (float32, flat): the render kernel
        on this renderer's building, with the frame's objects, cabin state and parameters."""
        kern._render(
            bear,
            pix,
            R,
            t,
            self.building.band_of_z(float(t[2])),
            *self._grid,
            self._band_z,
            self._gorg,
            CELL,
            self._obj_list,
            objs,
            cab,
            self._smat,
            self._cmat,
            gp,
            dyn,
            out_range,
            out_img,
        )

    def _glare(self, img: np.ndarray) -> np.ndarray:
        """Veiling glare of the highlights: the exposure above 1 blurred wide (on a quarter
        resolution image, cheap) times ``glare``."""
        lk = self.look
        hi = np.maximum(img - 1.0, 0.0)
        if not hi.any():
            return np.zeros_like(img)
        h, w = img.shape
        small = cv2.resize(hi, (max(w // 4, 1), max(h // 4, 1)), interpolation=cv2.INTER_AREA)
        ref = self.ring[3] if self.ring is not None else 0.5 * min(w, h)
        small = cv2.GaussianBlur(small, (0, 0), max(lk.glare_sigma * ref / 4.0, 0.5))
        return lk.glare * cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR)

    def _frame_objects(self, t_wc: np.ndarray, time_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Static clutter followed by the people of the frame; their bounds (rows offset)."""
        if self.people is None:
            return self._objs, _NO_DYN
        rows, dyn = self.people.objects(
            time_s, camera=t_wc, storey=self.building.band_of_z(float(t_wc[2]))
        )
        if rows.shape[0] == 0:
            return self._objs, _NO_DYN
        dyn[:, 5:7] += self._objs.shape[0]
        objs = np.ascontiguousarray(np.concatenate([self._objs, rows]))
        return objs, np.ascontiguousarray(dyn)

    def _pose_rng(self, R: np.ndarray, t: np.ndarray) -> np.random.Generator:
        """Noise generator of a frame rendered without one: seeded by building, visit, pose."""
        key = zlib.crc32(np.concatenate([R.reshape(-1), t]).tobytes())
        return np.random.default_rng([self.building.seed, self.visit, key, 4105])

    def cabin_state(self, t_wc: np.ndarray) -> np.ndarray:
        """``[cabin floor z, cabin ceiling z, open storey, 0]`` for a camera at ``t_wc``."""
        b = self.building
        if b.in_cabin(float(t_wc[0]), float(t_wc[1])):
            zf = b.cabin_floor_z(t_wc)
        else:
            fz = b.floor_z_at(t_wc)
            storey = b.storey_of_z(fz) if np.isfinite(fz) else b.band_of_z(float(t_wc[2]))
            zf = storey * STOREY_H
        return np.array([zf, zf + CABIN_H, float(b.cabin_at_storey(t_wc)), 0.0])

    def render(
        self,
        R_wc: np.ndarray,
        t_wc: np.ndarray,
        *,
        noise_sigma: float = 0.0,
        exposure: float = 1.0,
        blur: float = 0.0,
        rng: np.random.Generator | None = None,
        lines: bool = True,
        sensor_noise: bool = True,
        time_s: float | None = None,
        motion: tuple | None = None,
    ) -> RenderResult:
        """Render one frame.

        Parameters
        ----------
        R_wc : (3, 3) float64
            Camera-to-world rotation (``p_w = R_wc p_c + t_wc``).
        t_wc : (3,) float64
            Camera centre in the world, m.
        noise_sigma
            Standard deviation of Gaussian image noise, gray levels.
        exposure
            Multiplies the scene radiance (1 = the visit's normal exposure).
        blur
            Extra Gaussian blur sigma, px (on top of the antialiasing).
        rng
            Random generator for the noise; if None, one seeded by the building, the visit and
            the pose (the same frame every time).
        lines
            Also compute the visible GT line segments (needs a camera model).
        sensor_noise
            Add the sensor's shot and read noise (a camera always has it; off for noise-free
            analysis). ``noise_sigma`` is added on top either way.
        time_s
            Time of the frame, s: where the walking people are (None: 0, every walker at the
            start of its stretch). Standing people are there at any time.
        motion
            ``((R_wc, t_wc) at the start, (R_wc, t_wc) at the end)`` of the exposure, the frame's
            pose its middle: the scene's light is smeared along the path
            (:func:`sim.motion_blur.smear`); None: an instant exposure. The range, the lines and
            the rig's parts are the frame pose's.

        Returns
        -------
        RenderResult

        Raises
        ------
        ValueError
            ``R_wc`` not (3, 3) or ``t_wc`` not (3,), non-finite values, or a negative or
            non-finite ``noise_sigma``.
        """
        R = np.ascontiguousarray(R_wc, dtype=np.float64)
        t = np.ascontiguousarray(t_wc, dtype=np.float64).reshape(-1)
        if R.shape != (3, 3) or t.shape != (3,):
            raise ValueError(f"R_wc must be (3, 3) and t_wc (3,), got {R.shape} and {t.shape}")
        if not (np.all(np.isfinite(R)) and np.all(np.isfinite(t))):
            raise ValueError("R_wc and t_wc must be finite")
        noise_sigma = float(noise_sigma)
        if noise_sigma < 0.0 or not math.isfinite(noise_sigma):
            raise ValueError(f"noise_sigma must be a finite value >= 0, got {noise_sigma}")
        b = self.building
        w, h = self.size
        cab = self.cabin_state(t)
        if time_s is not None and not math.isfinite(float(time_s)):
            raise ValueError(f"time_s must be finite, got {time_s}")
        img_flat, rng_flat = self._light(R, t, exposure, time_s)
        if motion is not None:
            if self.model is None:
                raise ValueError(
                    "motion blur needs the camera model (a renderer of bearings has none)"
                )
            start, end = (
                (np.asarray(m[0], np.float64), np.asarray(m[1], np.float64)) for m in motion
            )
            img_flat = smear(
                img_flat.reshape(h, w),
                self._pix,
                self._bear,
                rng_flat[self._pix],
                (R, t),
                start,
                end,
                self.model,
            ).reshape(-1)
        img = img_flat.reshape(h, w)
        if self._disc_img is not None:
            img[self._disc] = self._disc_img[self._disc]
            img[self._outside] = self._housing_img[self._outside]
        if self._rig is not None:
            rig = self._rig
            img_flat[rig["idx"]] += rig["cover"] * (rig["lin"] - img_flat[rig["idx"]])
            rng_flat[rig["range_idx"]] = rig["range"]
        if self.look.glare > 0.0:
            img += self._glare(img)
        sigma = math.hypot(AA_SIGMA, float(blur))
        sharp = cv2.GaussianBlur(img, (0, 0), sigma)
        if self._rim_weight is not None:
            # the mirror's image gets softer towards its rim (field curvature of the optics)
            soft = cv2.GaussianBlur(img, (0, 0), math.hypot(RIM_SIGMA, float(blur)))
            img = sharp + self._rim_weight * (soft - sharp)
        else:
            img = sharp
        lin = np.ascontiguousarray(img, dtype=np.float32).reshape(-1)
        if sensor_noise or noise_sigma > 0.0:
            gen = rng if rng is not None else self._pose_rng(R, t)
            z = gen.standard_normal(self._dev.size, dtype=np.float32)
        else:
            z = np.zeros(0, dtype=np.float32)
        y = np.zeros(w * h, dtype=np.float32)
        sd = np.zeros(w * h, dtype=np.float32)
        kern._tone(
            lin,
            self._vignette,
            self._dev,
            _TONE_LUT,
            _TONE_SLOPE,
            _TONE_SCALE_IDX,
            E_PER_UNIT,
            READ_NOISE_E,
            y,
            sd,
        )
        if not sensor_noise:
            sd[:] = 0.0
        y_blur = cv2.GaussianBlur(y.reshape(h, w), (0, 0), SHARPEN_SIGMA).reshape(-1)
        out = (
            self._housing_u8.copy()
            if self._housing_u8 is not None
            else np.zeros(w * h, dtype=np.uint8)
        )
        kern._finish(y, y_blur, SHARPEN, sd, self._dev, z, noise_sigma, out)
        image = out.reshape(h, w)
        rmap = rng_flat.reshape(h, w)
        result = RenderResult(image=image, range=rmap)
        sp = b.space_at(t)
        if sp is not None:
            result.floor_polygon = sp.polygon.copy()
            result.place = sp.category
            result.space_id = sp.id
        if lines and self.model is not None:
            if self._edges is None:
                self._edges = gt_lines.building_edges(b)
            result.lines = gt_lines.visible_lines(self._edges, b, cab, R, t, self.model, rmap)
        return result

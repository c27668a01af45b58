"""Gist: the holistic scene descriptor of Oliva & Torralba, a baseline for LIS.

Follows Oliva & Torralba, "Modeling the shape of the scene: a holistic representation of the
spatial envelope", IJCV 42(3), 2001, as implemented in the authors' MATLAB code (``LMgist.m``,
``prefilt.m``, ``createGabor.m``) and in the lear C code (M. Douze, ``gist.c``, which its README
says computes the same descriptor as the 2009 MATLAB). Written here from those formulas; no code is
copied (lear's is PSFL, the Python packages GPL).

Pipeline (:func:`describe`), on a square ``S x S`` gray image, values 0..255:

1. **Input** (:func:`prepare`): gray = mean of the colour channels (LMgist); with a mirror ring,
   the square of side ``2 r_max`` around the ring's centre is cut out first (outside the image:
   black), because on a catadioptric frame the sensor corners beyond the mirror hold no scene;
   then resize so the shorter side is ``S`` and crop the centre (LMgist ``imresizecrop``), area
   averaging when shrinking (MATLAB's ``imresize`` antialiases too). No min-max rescale (lear):
   the log and the whitening below already remove a global gain.
2. **Prefilter** (:func:`prefilter`, ``prefilt.m``): ``x = log(1 + img)``; symmetric pad of 5 px;
   whitening ``x - lowpass(x)`` with the Gaussian ``exp(-(fx^2 + fy^2) / s1^2)``,
   ``s1 = fc / sqrt(log 2)`` (half amplitude at ``fc`` = 4 cycles per image); local contrast
   normalisation ``/ (0.2 + sqrt(|lowpass(out^2)|))``; crop the pad.
3. **Gabor bank in the frequency domain** (:func:`gabor_bank`, ``createGabor.m``): scale ``i``
   (0 = finest) and orientation ``j`` of ``o_i``:
   ``G = exp(-10 a (f / (S b_i) - 1)^2 - 2 pi c_i t^2)``, ``a = 0.35``, ``b_i = 0.3 / 1.85^i``
   (peak 0.3, 0.162, 0.088, 0.047 cycles/px), ``c_i = 16 o_i^2 / 32^2``, ``t`` the frequency's
   polar angle plus ``pi j / o_i`` wrapped to ``[-pi, pi]``. One-sided in angle, so the filtered
   image is complex and its magnitude is the energy.
4. **Energies** ``|ifft2(fft2(x) G)|`` (circular convolution, as lear: no 32-px boundary
   extension), averaged on a ``4 x 4`` grid of equal blocks (edges ``fix(linspace(0, S, 5))``).

Layout of the ``(sum(o) * blocks^2,)`` float32 vector: filter-major (scale, then orientation),
then per filter the blocks column-major (row block fastest), as LMgist and lear store them.

Choices where the publications leave it open or differ (documented, tested):

- **Gray, 4 scales x 8 orientations** (LMgist's default, and the issue's): ``32 x 16`` =
  **512 values**. The LIS paper quotes 920 for its Gist; no 4x4-grid Gist has 920 values (every
  size is a multiple of 16): it is most likely 960, lear's colour default (3 channels x
  ``(8 + 8 + 4) x 16``). The helmet's camera is monochrome, so a colour Gist would be three copies
  of one channel; ``orientations=(8, 8, 4)`` gives lear's 320-value gray Gist.
- ``S = 128`` (the lear wrappers' ``GIST_SIZE``), filters built for ``S`` (lear / 2009 MATLAB).
- Distance: Euclidean (L2), the standard use of Gist (not fixed by the code).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

#: Gabor bank constants of createGabor.m: radial bandwidth a, finest peak frequency (cycles/px),
#: ratio between scales
GABOR_A = 0.35
GABOR_F0 = 0.3
GABOR_RATIO = 1.85
#: constant of the local-contrast normalisation (prefilt.m)
CONTRAST_EPS = 0.2


@dataclass(frozen=True)
class GistConfig:
    """Every tunable of Gist, with LMgist's / lear's defaults.

    Attributes
    ----------
    image_size
        Side ``S`` of the square image the descriptor is computed on, px (lear wrappers: 128).
    orientations
        Orientations per scale, finest scale first (LMgist default ``(8, 8, 8, 8)``: 4 scales x
        8 orientations; lear's default ``(8, 8, 4)``).
    blocks
        Grid of ``blocks x blocks`` cells the energies are averaged on (4).
    prefilter_fc
        Cut-off of the whitening / contrast prefilter, cycles per image (4).
    prefilter_pad
        Symmetric padding before the prefilter, px (5).
    """

    image_size: int = 128
    orientations: tuple[int, ...] = (8, 8, 8, 8)
    blocks: int = 4
    prefilter_fc: float = 4.0
    prefilter_pad: int = 5

    def __post_init__(self) -> None:
        object.__setattr__(self, "orientations", tuple(int(o) for o in self.orientations))
        if not (8 <= self.image_size <= 1024):
            raise ValueError(f"gist image_size must be 8..1024 px, got {self.image_size}")
        if not self.orientations or min(self.orientations) < 1:
            raise ValueError(f"gist orientations must be >= 1 per scale, got {self.orientations}")
        if not (1 <= self.blocks <= self.image_size):
            raise ValueError(f"gist blocks must be 1..image_size, got {self.blocks}")
        if not self.prefilter_fc > 0:
            raise ValueError(f"gist prefilter_fc must be > 0, got {self.prefilter_fc}")
        if not (0 <= self.prefilter_pad < self.image_size):
            raise ValueError(
                f"gist prefilter_pad must be 0..image_size-1, got {self.prefilter_pad}"
            )

    @property
    def n_filters(self) -> int:
        return sum(self.orientations)

    @property
    def size(self) -> int:
        """Number of values of the descriptor: filters x blocks^2 (512 by default)."""
        return self.n_filters * self.blocks * self.blocks


def _freq(n: int) -> np.ndarray:
    """Integer frequencies of an n-point DFT in FFT order (0, 1, ..., -n/2, ..., -1), float64."""
    return np.fft.fftfreq(n) * n


@lru_cache(maxsize=8)
def gabor_bank(size: int, orientations: tuple[int, ...]) -> np.ndarray:
    """Transfer functions of the Gabor bank (createGabor.m) for a ``size x size`` image.

    Returns
    -------
    (sum(orientations), size, size) float64
        In FFT layout (DC at [0, 0]); filter-major order (scale, then orientation). Read-only.
    """
    f = _freq(size)
    fx, fy = np.meshgrid(f, f)  # fx varies along columns, fy along rows (MATLAB meshgrid)
    fr = np.hypot(fx, fy)
    t = np.arctan2(fy, fx)
    filters = []
    for i, n_or in enumerate(orientations):
        b = GABOR_F0 / GABOR_RATIO**i
        c = 16.0 * n_or**2 / 32.0**2
        for j in range(n_or):
            tr = t + math.pi * j / n_or
            tr = tr + 2 * math.pi * (tr < -math.pi) - 2 * math.pi * (tr > math.pi)
            filters.append(
                np.exp(-10.0 * GABOR_A * (fr / size / b - 1.0) ** 2 - 2.0 * math.pi * c * tr**2)
            )
    bank = np.stack(filters)
    bank.setflags(write=False)
    return bank


@lru_cache(maxsize=8)
def _bank32(size: int, orientations: tuple[int, ...]) -> np.ndarray:
    bank = gabor_bank(size, orientations).astype(np.float32)
    bank.setflags(write=False)
    return bank


@lru_cache(maxsize=8)
def _lowpass(shape: tuple[int, int], fc: float) -> np.ndarray:
    """Gaussian low-pass of prefilt.m on an ``(h, w)`` grid, FFT layout, float64."""
    s1 = fc / math.sqrt(math.log(2.0))
    fy = _freq(shape[0])[:, None]
    fx = _freq(shape[1])[None, :]
    g = np.exp(-(fx**2 + fy**2) / s1**2)
    g.setflags(write=False)
    return g


def prefilter(image: np.ndarray, fc: float = 4.0, pad: int = 5) -> np.ndarray:
    """Whitening and local contrast normalisation of prefilt.m.

    Parameters
    ----------
    image : (H, W) float
        Gray image, 0..255.
    fc
        Cut-off, cycles per (padded) image.
    pad
        Symmetric padding, px.

    Returns
    -------
    (H, W) float64
    """
    x = np.log1p(np.asarray(image, dtype=np.float64))
    x = np.pad(x, pad, mode="symmetric")
    g = _lowpass(x.shape, float(fc))
    out = x - np.fft.ifft2(np.fft.fft2(x) * g).real
    local_std = np.sqrt(np.abs(np.fft.ifft2(np.fft.fft2(out * out) * g)))
    out = out / (CONTRAST_EPS + local_std)
    h, w = x.shape
    return out[pad : h - pad, pad : w - pad]


def block_means(energy: np.ndarray, blocks: int) -> np.ndarray:
    """Means of ``(..., H, W)`` over a ``blocks x blocks`` grid (LMgist ``downN``).

    Block edges are ``fix(linspace(0, H, blocks + 1))`` (and the same for W).

    Returns
    -------
    (..., blocks, blocks) float64
        ``[..., row_block, col_block]``.
    """
    h, w = energy.shape[-2:]
    er = np.fix(np.linspace(0, h, blocks + 1)).astype(np.intp)
    ec = np.fix(np.linspace(0, w, blocks + 1)).astype(np.intp)
    s = np.add.reduceat(np.add.reduceat(energy, er[:-1], axis=-2), ec[:-1], axis=-1)
    return s / (np.diff(er)[:, None] * np.diff(ec)[None, :])


def gist_of_square(image: np.ndarray, config: GistConfig) -> np.ndarray:
    """Gist of one or more prepared square images (steps 2-4 of the module docstring).

    Parameters
    ----------
    image : (S, S) or (K, S, S) float
        Gray, 0..255, ``S = config.image_size``.

    Returns
    -------
    (config.size,) or (K, config.size) float32
    """
    img = np.asarray(image, dtype=np.float64)
    single = img.ndim == 2
    stack = img[None] if single else img
    s = config.image_size
    if stack.ndim != 3 or stack.shape[1:] != (s, s):
        raise ValueError(f"gist input must be ({s}, {s}) or (K, {s}, {s}), got {img.shape}")
    bank = _bank32(s, config.orientations)
    pre = np.stack([prefilter(x, config.prefilter_fc, config.prefilter_pad) for x in stack])
    # single precision for the bank's inverse FFTs: twice as fast, and the energies are kept as
    # float32 anyway (differences to float64 ~1e-7 relative)
    spectrum = np.fft.fft2(pre).astype(np.complex64)  # (K, S, S)
    energy = np.abs(np.fft.ifft2(spectrum[:, None] * bank[None]))  # (K, F, S, S) float32
    means = block_means(energy, config.blocks)  # (K, F, row block, col block)
    out = means.transpose(0, 1, 3, 2).reshape(len(stack), -1).astype(np.float32)
    return out[0] if single else out


def to_gray(image: np.ndarray) -> np.ndarray:
    """``(H, W)`` or ``(H, W, 3)`` uint8 / uint16 / float image -> ``(H, W)`` float64, 0..255.

    Colour: the mean of the channels (LMgist). uint16 is scaled to 0..255; floats are taken as
    0..255 already.

    Raises
    ------
    ValueError
        Not a 2-D gray or 3-channel image, empty, or not finite.
    """
    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] == 3:
        img = img.mean(axis=2)
    if img.ndim != 2 or img.size == 0:
        raise ValueError(f"image must be (H, W) gray or (H, W, 3) colour, got shape {img.shape}")
    if img.dtype == np.uint16:
        return img.astype(np.float64) * (255.0 / 65535.0)
    if img.dtype.kind not in "uif":
        raise ValueError(f"image must be uint8, uint16 or float, got {img.dtype}")
    img = img.astype(np.float64)
    if not np.isfinite(img).all():
        raise ValueError("image has NaN or infinite values")
    return img


def crop_ring_square(gray: np.ndarray, ring) -> np.ndarray:
    """The ``2 r_max`` square centred on the mirror ring (black where it leaves the image).

    Parameters
    ----------
    gray : (H, W) float64
    ring : hal.calibration.MirrorRing

    Returns
    -------
    (N, N) float64, ``N = round(2 r_max)``
    """
    cx, cy = ring.center
    n = max(2, int(round(2.0 * ring.radius[1])))
    x0 = int(round(cx - (n - 1) / 2.0))
    y0 = int(round(cy - (n - 1) / 2.0))
    out = np.zeros((n, n), dtype=np.float64)
    h, w = gray.shape
    xs, ys = max(0, x0), max(0, y0)
    xe, ye = min(w, x0 + n), min(h, y0 + n)
    if xe > xs and ye > ys:
        out[ys - y0 : ye - y0, xs - x0 : xe - x0] = gray[ys:ye, xs:xe]
    return out


def resize_crop(gray: np.ndarray, size: int) -> np.ndarray:
    """Resize so the shorter side is ``size``, then crop the centre ``size x size``
    (LMgist ``imresizecrop``; area averaging when shrinking, bilinear when enlarging)."""
    h, w = gray.shape
    scale = max(size / h, size / w)
    nh, nw = max(size, int(round(h * scale))), max(size, int(round(w * scale)))
    interp = cv2.INTER_AREA if scale < 1.0 else cv2.INTER_LINEAR
    img = cv2.resize(gray, (nw, nh), interpolation=interp)
    r0, c0 = (nh - size) // 2, (nw - size) // 2
    return img[r0 : r0 + size, c0 : c0 + size]


def prepare(image: np.ndarray, config: GistConfig, ring=None) -> np.ndarray:
    """Step 1 of the module docstring: ``image`` -> ``(S, S)`` float64 gray, 0..255."""
    gray = to_gray(image)
    if ring is not None:
        gray = crop_ring_square(gray, ring)
    return resize_crop(gray, config.image_size)


def describe(image: np.ndarray, config: GistConfig | None = None, ring=None) -> np.ndarray:
    """The Gist descriptor of an image.

    Parameters
    ----------
    image : (H, W) or (H, W, 3) uint8, uint16 or float (0..255)
    config
        Tunables (default :class:`GistConfig`: 512 values).
    ring : hal.calibration.MirrorRing, optional
        A catadioptric image's mirror ring: the descriptor is computed on the square around it.

    Returns
    -------
    (config.size,) float32

    Raises
    ------
    ValueError
        Bad image (see :func:`to_gray`).
    """
    cfg = config or GistConfig()
    return gist_of_square(prepare(image, cfg, ring), cfg)


def distances(query: np.ndarray, train: np.ndarray) -> np.ndarray:
    """Euclidean distances of one descriptor ``(D,)`` to ``(N, D)`` ones -> ``(N,)`` float32."""
    q = np.asarray(query, dtype=np.float32)
    t = np.asarray(train, dtype=np.float32)
    if q.ndim != 1 or t.ndim != 2 or t.shape[1] != q.shape[0]:
        raise ValueError(f"distances need (D,) and (N, D), got {q.shape} and {t.shape}")
    return np.sqrt(np.maximum(0.0, ((t - q) ** 2).sum(axis=1)))


def distance(a: np.ndarray, b: np.ndarray) -> float:
    """Euclidean distance between two Gist descriptors."""
    return float(distances(a, np.asarray(b)[None])[0])


@dataclass(frozen=True)
class GlobalDescriptor:
    """A whole-frame descriptor without a rotation reference (the describer contract of
    :mod:`pipeline.descriptors`)."""

    values: np.ndarray
    orientation_deg: float | None = None


def ring_of_table(table):
    """The :class:`hal.calibration.MirrorRing` of a :class:`pipeline.lines.BearingTable`
    (``table.ring = (cx, cy, r_min, r_max)``), or None when it has none."""
    from hal.calibration import MirrorRing

    ring = getattr(table, "ring", None)
    if ring is None:
        return None
    cx, cy, r0, r1 = (float(v) for v in ring)
    return MirrorRing(center=(cx, cy), radius=(r0, r1))


class GistDescriber:
    """Gist as a describer of :data:`pipeline.descriptors.DESCRIPTORS`
    (``"gist": ("pipeline.baselines.gist", "GistDescriber")``).

    Parameters
    ----------
    table
        The calibration's bearing table: its mirror ring (if any) sets the square Gist sees.
    n
        Recorded for the model file only (Gist has no n).
    config
        Gist tunables.
    """

    name = "gist"
    metric = "l2"

    def __init__(self, table, n: int = 8, config: GistConfig | None = None) -> None:
        self.config = config or GistConfig()
        self.ring = ring_of_table(table)
        self.n = int(n)
        self.size = self.config.size

    def describe(self, image: np.ndarray, gravity_cam=None) -> GlobalDescriptor:
        """The frame's Gist (``gravity_cam`` is ignored: Gist has no vertical prior)."""
        values = describe(image, self.config, self.ring).astype(np.float64)
        return GlobalDescriptor(values)

"""Camera models: pixel <-> unit bearing for the helmet's catadioptric camera.

Five models, each with a vectorised numpy implementation and a numba kernel
(:mod:`hal.camera_kernels`) that performs the same floating-point operations:

- :class:`OmniModel`, the unified sphere model (Geyer & Daniilidis, Mei & Rives; the same as OpenCV
  ``cv::omnidir`` and Kalibr ``omni``) with radial-tangential distortion. Pinhole is ``xi = 0``.
- :class:`OcamModel`, Scaramuzza's polynomial model (OCamCalib ``calib_results.txt``).
- :class:`DoubleSphereModel` (Usenko, Demmel & Cremers 2018; Kalibr ``ds``),
  :class:`EucmModel` (extended unified, Khomutenko, Garcia & Martinet 2016; Kalibr ``eucm``) and
  :class:`KannalaBrandtModel` (Kannala & Brandt 2006; Kalibr ``pinhole`` + ``equidistant``,
  OpenCV ``cv::fisheye``): closed-form (ds, eucm) or one-dimensional (KB) inverses, their
  equations in each class's docstring.

Conventions
-----------
Camera frame: x right in the image, y down, z along the optical axis (OpenCV / Mei). Pixel
coordinates ``(u, v)`` = (column, row), origin at the *centre* of the top-left pixel (OpenCV), so
the image spans ``-0.5 <= u < width - 0.5``. Bearings are float64 unit vectors.

Unified model (OpenCV omnidir's equations)::

    Xs = X / |X|                                    (onto the unit sphere)
    m  = (xs, ys) / (zs + xi)                       (from the point (0, 0, -xi))
    r2 = |m|^2;  md = m (1 + k1 r2 + k2 r2^2) + (2 p1 mx my + p2 (r2 + 2 mx^2),
                                                p1 (r2 + 2 my^2) + 2 p2 mx my)
    u  = fx mdx + skew mdy + cx;   v = fy mdy + cy

Validity rule (``project``): a point is in the field of view iff ``zs > -xi`` for ``xi <= 1``
and ``zs > -1/xi`` for ``xi > 1`` (there the ray is tangent to the sphere; beyond it the sphere
points are behind the mirror and share pixels with the visible ones), and its undistorted
normalised point ``m`` lies before the first fold of the distortion met on the way out from the
centre in its direction (past a fold the distortion turns back and two rays meet in one pixel;
testing the Jacobian at ``m`` alone is not enough: with tangential terms it can dip below 0 on a
crescent and be positive again beyond it). The safe radius is a table computed when the model is
made (``distortion_safe_r2``): per cell of the diamond angle of ``m`` (1024 cells), the smallest
exact fold radius (first positive root of the Jacobian determinant along the ray, a polynomial in
``r``; capped at the radial turning point ``d/dr [r (1 + k1 r^2 + k2 r^4)] = 0``) over samples
in and around the cell, less 0.1 %. Below the table's minimum no look-up is made, so models
without a fold in the field of view pay nothing. The Jacobian determinant must also be positive
at ``m``. With ``within_image=True`` (the default) the pixel must also fall inside the image.
Invalid points get NaN pixels, never a number.

Distortion inversion (``lift``): damped Newton on the 2-D residual ``distort(m) - md`` with its
analytic (symmetric) Jacobian. The start is ``m = md``, pulled in where a positive k1 or k2 term
alone would already exceed ``|md|``, kept inside the fold radius, and halved towards the centre
until the Jacobian determinant is positive there and it lies inside the safe radius. Each step
is halved until it stays inside the safe radius, where the Jacobian is positive, and lowers the
residual. Newton stops when both residual components are
<= 1e-13 (1 + |md|) (about 1e-10 px at f = 500 px) and gives up after 30 steps. Newton was
chosen over the fixed-point iteration OpenCV uses because it converges quadratically and reaches
the 1e-6 px target near the rim of a strongly distorted catadioptric image, where the fixed point
converges slowly or not at all. A pixel gets a NaN bearing when the inversion fails, the Jacobian
is singular or negative (a fold), the solution lies past the safe radius, or the lifted ray
misses the unit sphere (``1 + (1 - xi^2) r2 < -1e-12``: outside the mirror's image, xi > 1).
Lift is purely geometric: pixels outside the image are lifted if they have a ray. So a pixel
is liftable iff its ray projects validly (``within_image=False``), up to rounding right at the
safe radius or the rim.
"""

from __future__ import annotations

import abc
import math
from collections.abc import Sequence

import numpy as np

#: below this many rows the numpy path is used (no numba import / compile cost for a CLI query)
NUMBA_MIN_ROWS = 4096
#: Newton iterations allowed to undo the radial-tangential distortion (as the kernels)
MAX_NEWTON_ITERATIONS = 30
#: Newton stops when the distortion residual is below this times ``1 + |md|``
NEWTON_TOLERANCE = 1e-13
#: ``1 + (1 - xi^2) r^2`` this far below 0 is rounding at the rim (xi > 1), taken as the rim
RIM_TOLERANCE = 1e-12
#: halvings of a Newton step tried before the inversion gives up on a pixel
MAX_STEP_HALVINGS = 40
#: iterations allowed to invert the Kannala-Brandt polynomial (Newton, bisection as a fallback)
KB_ITERATIONS = 60
#: cells of the safe-radius table, uniform in the diamond angle (see ``distortion_safe_r2``)
SAFE_RADIUS_CELLS = 1024
#: fold radii sampled per cell of the safe-radius table
SAFE_RADIUS_SAMPLES = 2
#: relative margin kept inside the smallest fold radius sampled around a cell
SAFE_RADIUS_MARGIN = 1e-3
#: a root of the Jacobian determinant with ``|imag| <= this * |root|`` counts as real (a touch)
FOLD_ROOT_IMAG_TOLERANCE = 1e-6

_BACKENDS = ("auto", "numpy", "numba")


def _as_rows(array: np.ndarray, width: int, what: str) -> np.ndarray:
    """``array`` as a C-contiguous float64 (N, width) array; ValueError on another shape."""
    out = np.ascontiguousarray(array, dtype=np.float64)
    if out.ndim != 2 or out.shape[1] != width:
        raise ValueError(f"{what} must have shape (N, {width}), got {np.shape(array)}")
    return out


def _use_numba(backend: str, n_rows: int) -> bool:
    if backend not in _BACKENDS:
        raise ValueError(f"backend must be one of {_BACKENDS}, got {backend!r}")
    return backend == "numba" or (backend == "auto" and n_rows >= NUMBA_MIN_ROWS)


def _horner(coeffs: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Polynomial with coefficients in increasing powers at ``t`` (same order as the kernel)."""
    acc = np.zeros_like(t)
    for c in coeffs[::-1]:
        acc = acc * t + c
    return acc


class CameraModel(abc.ABC):
    """Maps camera-frame points to pixels and pixels to unit bearings.

    Attributes
    ----------
    size : tuple of int
        ``(width, height)`` of the image in pixels.
    """

    size: tuple[int, int]

    def inside_image(self, pixels: np.ndarray) -> np.ndarray:
        """Which pixels lie in the image.

        Parameters
        ----------
        pixels : (N, 2) float64
            ``(u, v)`` in pixels, origin at the centre of the top-left pixel.

        Returns
        -------
        (N,) bool
            ``-0.5 <= u < width - 0.5`` and the same for ``v``; False for NaN.
        """
        w, h = self.size
        u, v = pixels[:, 0], pixels[:, 1]
        return (u >= -0.5) & (u < w - 0.5) & (v >= -0.5) & (v < h - 0.5)

    def project(
        self, points: np.ndarray, *, within_image: bool = True, backend: str = "auto"
    ) -> tuple[np.ndarray, np.ndarray]:
        """Project camera-frame points to pixels.

        Parameters
        ----------
        points : (N, 3) float64
            Points (or directions) in the camera frame; any unit, only the direction matters.
        within_image
            Also mark points that land outside the image as invalid (default True).
        backend
            ``"numpy"``, ``"numba"`` or ``"auto"`` (numba from ``NUMBA_MIN_ROWS`` rows on).

        Returns
        -------
        pixels : (N, 2) float64
            ``(u, v)`` in pixels; NaN rows where invalid.
        valid : (N,) bool
            True where the point is in the field of view (see the module's validity rule).

        Raises
        ------
        ValueError
            ``points`` is not (N, 3), or an unknown backend.
        """
        pts = _as_rows(points, 3, "points")
        pixels = np.empty((pts.shape[0], 2), dtype=np.float64)
        valid = np.empty(pts.shape[0], dtype=np.bool_)
        if _use_numba(backend, pts.shape[0]):
            self._project_numba(pts, pixels, valid)
        else:
            self._project_numpy(pts, pixels, valid)
        if within_image:
            valid &= self.inside_image(pixels)
            pixels[~valid] = np.nan
        return pixels, valid

    def lift(self, pixels: np.ndarray, *, backend: str = "auto") -> np.ndarray:
        """Lift pixels to unit bearings in the camera frame.

        Parameters
        ----------
        pixels : (N, 2) float64
            ``(u, v)`` in pixels, origin at the centre of the top-left pixel.
        backend
            ``"numpy"``, ``"numba"`` or ``"auto"`` (numba from ``NUMBA_MIN_ROWS`` rows on).

        Returns
        -------
        (N, 3) float64
            Unit bearings; NaN rows where a pixel has no ray.

        Raises
        ------
        ValueError
            ``pixels`` is not (N, 2), or an unknown backend.
        """
        px = _as_rows(pixels, 2, "pixels")
        out = np.empty((px.shape[0], 3), dtype=np.float64)
        if _use_numba(backend, px.shape[0]):
            self._lift_numba(px, out)
        else:
            self._lift_numpy(px, out)
        return out

    def lift_grid(self) -> np.ndarray:
        """Bearings of every pixel centre, shape (height, width, 3) float64 (NaN where no ray)."""
        w, h = self.size
        v, u = np.mgrid[0:h, 0:w]
        px = np.stack([u.ravel(), v.ravel()], axis=1).astype(np.float64)
        return self.lift(px).reshape(h, w, 3)

    @abc.abstractmethod
    def _project_numpy(self, pts: np.ndarray, pixels: np.ndarray, valid: np.ndarray) -> None: ...

    @abc.abstractmethod
    def _project_numba(self, pts: np.ndarray, pixels: np.ndarray, valid: np.ndarray) -> None: ...

    @abc.abstractmethod
    def _lift_numpy(self, px: np.ndarray, out: np.ndarray) -> None: ...

    @abc.abstractmethod
    def _lift_numba(self, px: np.ndarray, out: np.ndarray) -> None: ...


def radial_fold_r2(k1: float, k2: float) -> float:
    """Squared normalised radius where ``r (1 + k1 r^2 + k2 r^4)`` stops increasing.

    The smallest positive root ``s`` of ``1 + 3 k1 s + 5 k2 s^2 = 0``; ``inf`` if there is none.
    The tangential terms are ignored here (they are small next to the radial ones).
    """
    if k2 == 0.0:
        return -1.0 / (3.0 * k1) if k1 < 0.0 else math.inf
    disc = 9.0 * k1 * k1 - 20.0 * k2
    if disc < 0.0:
        return math.inf
    # numerically stable roots of 5 k2 s^2 + 3 k1 s + 1 (no cancellation when k2 is tiny)
    q = -0.5 * (3.0 * k1 + math.copysign(math.sqrt(disc), k1))
    roots = [q / (5.0 * k2), 1.0 / q if q != 0.0 else math.inf]
    positive = [s for s in roots if s > 0.0]
    return min(positive) if positive else math.inf


def diamond_angle(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Monotonic stand-in for the polar angle of ``(x, y)``, in ``[0, 4)`` (no trigonometry).

    ``t = y / (|x| + |y|)``, then ``t`` (first quadrant), ``2 - t`` (x < 0) or ``4 + t``
    (x >= 0, y < 0): the position on the unit diamond ``|x| + |y| = 1``, counter-clockwise
    from +x. The kernels compute it with the same operations. NaN for ``(0, 0)``.
    """
    with np.errstate(all="ignore"):
        t = y / (np.abs(x) + np.abs(y))
        return np.where(x >= 0.0, np.where(y >= 0.0, t, 4.0 + t), 2.0 - t)


def diamond_direction(p: np.ndarray) -> np.ndarray:
    """Polar angle (rad) of the diamond angle ``p`` in ``[0, 4)``; inverse of ``diamond_angle``."""
    q = np.floor(p)
    f = p - q
    # the point on |x| + |y| = 1 at position f along edge q (counter-clockwise from +x)
    x = np.choose(q.astype(np.int64) % 4, [1.0 - f, -f, f - 1.0, f])
    y = np.choose(q.astype(np.int64) % 4, [f, 1.0 - f, -f, f - 1.0])
    return np.arctan2(y, x)


def fold_radius(distortion: Sequence[float], theta: np.ndarray) -> np.ndarray:
    """First radius along each ray where the distortion's Jacobian determinant reaches 0.

    Along the ray ``m = r (cos theta, sin theta)`` the determinant of d distort / d m is a
    polynomial of degree <= 8 in ``r``; its smallest positive real root is taken from the
    eigenvalues of its companion matrix (exact, unlike a march with a step that can jump over a
    thin fold). Complex roots with ``|imag| <= FOLD_ROOT_IMAG_TOLERANCE |root|`` count as real (a
    touch of zero, where the inversion is ill-conditioned anyway). Coefficients below 1e-14 of the
    largest are dropped, which only ignores roots at normalised radii far beyond any image.

    Parameters
    ----------
    distortion
        ``(k1, k2, p1, p2)``.
    theta : (A,) float64
        Ray directions in the normalised (undistorted) plane, radians.

    Returns
    -------
    (A,) float64
        The first fold radius of each ray, ``inf`` where the determinant stays positive.
    """
    k1, k2, p1, p2 = (float(k) for k in distortion)
    c, s = np.cos(theta), np.sin(theta)
    zero, one = np.zeros_like(c), np.ones_like(c)
    # entries of the Jacobian (see _jacobian_det) along the ray, in powers r^0 .. r^4
    ja = np.stack([one, 2 * p1 * s + 6 * p2 * c, k1 * (1 + 2 * c * c), zero, k2 * (1 + 4 * c * c)])
    jb = np.stack([zero, 2 * p1 * c + 2 * p2 * s, 2 * k1 * c * s, zero, 4 * k2 * c * s])
    jc = np.stack([one, 6 * p1 * s + 2 * p2 * c, k1 * (1 + 2 * s * s), zero, k2 * (1 + 4 * s * s)])
    det = np.zeros((9, c.size))
    for i in range(5):
        for j in range(5):
            det[i + j] += ja[i] * jc[j] - jb[i] * jb[j]
    det = det.T
    out = np.full(c.size, np.inf)
    big = np.abs(det) > 1e-14 * np.abs(det).max(axis=1, keepdims=True)
    degree = det.shape[1] - 1 - np.argmax(big[:, ::-1], axis=1)
    for d in np.unique(degree):
        if d == 0:
            continue  # a positive constant: no fold
        rows = np.nonzero(degree == d)[0]
        companion = np.zeros((rows.size, d, d))
        companion[:, 1:, :-1] = np.eye(d - 1)
        companion[:, :, -1] = -det[rows, :d] / det[rows, d : d + 1]
        roots = np.linalg.eigvals(companion)
        real = (np.abs(roots.imag) <= FOLD_ROOT_IMAG_TOLERANCE * np.abs(roots)) & (roots.real > 0)
        out[rows] = np.where(real, roots.real, np.inf).min(axis=1)
    return out


def distortion_safe_r2(distortion: Sequence[float], r2_fold: float = math.inf) -> np.ndarray:
    """Table of squared normalised radii inside which the distortion is safely invertible.

    Projection is only trusted up to the first fold met on the way out from the centre: past it
    the distortion turns back and the pixels are shared with rays inside it (lift then finds the
    inner ray, or none). Cell ``j`` covers the diamond angles ``[4 j / M, 4 (j + 1) / M)``
    (``M = SAFE_RADIUS_CELLS``); its value is the smallest fold radius (``fold_radius``, capped at
    the radial turning point ``sqrt(r2_fold)``) over ``SAFE_RADIUS_SAMPLES`` samples per cell,
    its two ends and one more sample beyond each end (so a radius falling between samples is still
    covered to first order), times ``1 - SAFE_RADIUS_MARGIN``, squared.

    Parameters
    ----------
    distortion
        ``(k1, k2, p1, p2)``.
    r2_fold
        ``radial_fold_r2(k1, k2)``.

    Returns
    -------
    (SAFE_RADIUS_CELLS,) float64
        Squared radii, ``inf`` in directions without a fold.
    """
    n = SAFE_RADIUS_CELLS * SAFE_RADIUS_SAMPLES
    theta = diamond_direction(np.arange(n) * (4.0 / n))
    radius = np.minimum(fold_radius(distortion, theta), math.sqrt(r2_fold))
    k = SAFE_RADIUS_SAMPLES
    idx = np.arange(SAFE_RADIUS_CELLS)[:, None] * k + np.arange(-1, k + 2)[None, :]
    safe = radius[idx % n].min(axis=1) * (1.0 - SAFE_RADIUS_MARGIN)
    return np.ascontiguousarray(safe * safe, dtype=np.float64)


def omni_project_jacobian(
    points: np.ndarray, intrinsics: Sequence[float]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Unified-sphere projection of ``points`` with its analytic Jacobians (numba kernel).

    For calibration: no fold, field-of-view or image test beyond the projection existing.

    Parameters
    ----------
    points : (N, 3) float64
        Points in the camera frame (any unit).
    intrinsics : 10 floats
        ``[fx, fy, cx, cy, skew, xi, k1, k2, p1, p2]`` (the order of
        ``hal.camera_kernels.OMNI_JACOBIAN_PARAMS``).

    Returns
    -------
    pixels : (N, 2) float64
    d_intrinsics : (N, 2, 10) float64
        d pixel / d intrinsics, px per unit of each parameter.
    d_point : (N, 2, 3) float64
        d pixel / d point, px per unit of the points.
    valid : (N,) bool
        False where the point has no projection (``z/|X| + xi <= 0``) or the distortion folds;
        those rows are zeros.

    Raises
    ------
    ValueError
        ``points`` not (N, 3), or not 10 finite intrinsics.
    """
    from hal.camera_kernels import _omni_project_jacobian

    pts = _as_rows(points, 3, "points")
    par = np.ascontiguousarray(intrinsics, dtype=np.float64).reshape(-1)
    if par.shape != (10,) or not np.all(np.isfinite(par)):
        raise ValueError(f"intrinsics must be 10 finite numbers, got {np.shape(intrinsics)}")
    n = pts.shape[0]
    pixels = np.empty((n, 2))
    d_intr = np.empty((n, 2, 10))
    d_pt = np.empty((n, 2, 3))
    valid = np.empty(n, dtype=np.bool_)
    _omni_project_jacobian(pts, par, pixels, d_intr, d_pt, valid)
    return pixels, d_intr, d_pt, valid


class OmniModel(CameraModel):
    """Unified sphere model (Mei; OpenCV ``omnidir``; Kalibr ``omni``) with radtan distortion.

    Parameters
    ----------
    size
        ``(width, height)`` in pixels.
    xi
        Mirror parameter, >= 0 (0: pinhole; 1: parabolic mirror; > 1: hyperbolic with distortion
        absorbing the rest, typical of real catadioptric calibrations).
    focal
        ``(fx, fy)`` in pixels.
    center
        ``(cx, cy)``, the principal point in pixels.
    distortion
        ``(k1, k2, p1, p2)`` radial-tangential coefficients on the normalised plane.
    skew
        ``K[0, 1]`` in pixels (OpenCV omnidir's ``s``): ``u = fx mdx + skew mdy + cx``.

    Raises
    ------
    ValueError
        A non-finite parameter, a non-positive focal length or ``xi < 0``.
    """

    def __init__(
        self,
        size: tuple[int, int],
        xi: float,
        focal: Sequence[float],
        center: Sequence[float],
        distortion: Sequence[float] = (0.0, 0.0, 0.0, 0.0),
        skew: float = 0.0,
    ) -> None:
        values = [xi, *focal, *center, *distortion, skew]
        if len(focal) != 2 or len(center) != 2 or len(distortion) != 4:
            raise ValueError("focal and center need 2 values, distortion 4 (k1 k2 p1 p2)")
        if not all(math.isfinite(float(x)) for x in values):
            raise ValueError(f"camera parameters must be finite, got {values}")
        if min(focal) <= 0.0:
            raise ValueError(f"focal lengths must be > 0, got {tuple(focal)}")
        if xi < 0.0:
            raise ValueError(f"xi must be >= 0, got {xi}")
        self.size = (int(size[0]), int(size[1]))
        self.xi = float(xi)
        self.focal = (float(focal[0]), float(focal[1]))
        self.center = (float(center[0]), float(center[1]))
        self.distortion = tuple(float(k) for k in distortion)
        self.skew = float(skew)
        #: lower bound of z/|X| for a point in the field of view
        self.fov_bound = self.xi if self.xi <= 1.0 else 1.0 / self.xi
        self.r2_fold = radial_fold_r2(self.distortion[0], self.distortion[1])
        #: squared safe normalised radius per diamond-angle cell (``distortion_safe_r2``)
        if any(self.distortion):
            self.safe_r2 = distortion_safe_r2(self.distortion, self.r2_fold)
        else:
            self.safe_r2 = np.full(SAFE_RADIUS_CELLS, np.inf)
        #: below this squared radius every direction is safe (no table look-up needed)
        self.safe_r2_min = float(self.safe_r2.min())
        fx, fy = self.focal
        cx, cy = self.center
        self._params = np.array(
            [
                *(fx, fy, cx, cy, self.skew, self.xi),
                *self.distortion,
                *(self.fov_bound, self.r2_fold, self.safe_r2_min),
            ],
            dtype=np.float64,
        )

    def __repr__(self) -> str:
        return (
            f"OmniModel(size={self.size}, xi={self.xi}, focal={self.focal}, center={self.center}, "
            f"distortion={self.distortion}, skew={self.skew})"
        )

    def _project_numba(self, pts: np.ndarray, pixels: np.ndarray, valid: np.ndarray) -> None:
        from hal.camera_kernels import _omni_project

        _omni_project(pts, self._params, self.safe_r2, pixels, valid)

    def _lift_numba(self, px: np.ndarray, out: np.ndarray) -> None:
        from hal.camera_kernels import _omni_lift

        _omni_lift(px, self._params, self.safe_r2, out)

    def _project_numpy(self, pts: np.ndarray, pixels: np.ndarray, valid: np.ndarray) -> None:
        fx, fy = self.focal
        cx, cy = self.center
        k1, k2, p1, p2 = self.distortion
        xi, skew = self.xi, self.skew
        x, y, z = pts[:, 0], pts[:, 1], pts[:, 2]
        with np.errstate(all="ignore"):
            n = np.sqrt(x * x + y * y + z * z)
            ok = (n > 0.0) & (n < np.inf)
            zs = z / n
            ok &= zs > -self.fov_bound
            den = zs + xi
            mx = (x / n) / den
            my = (y / n) / den
            r2 = mx * mx + my * my
            ok &= self._inside_safe(mx, my, r2)  # before the first fold on the way out
            rad = 1.0 + k1 * r2 + k2 * r2 * r2
            ok &= self._jacobian_det(mx, my, r2, rad) > 0.0  # not where the distortion folds
            mdx = mx * rad + 2.0 * p1 * mx * my + p2 * (r2 + 2.0 * mx * mx)
            mdy = my * rad + p1 * (r2 + 2.0 * my * my) + 2.0 * p2 * mx * my
            pixels[:, 0] = fx * mdx + skew * mdy + cx
            pixels[:, 1] = fy * mdy + cy
        pixels[~ok] = np.nan
        valid[:] = ok

    def _inside_safe(self, x: np.ndarray, y: np.ndarray, r2: np.ndarray) -> np.ndarray:
        """``r2 < safe_r2[cell of (x, y)]`` (as the kernel's ``_inside_safe``); False for NaN."""
        ok = r2 < self.safe_r2_min
        rest = ~ok & (r2 < np.inf)
        if rest.any():
            cells = self.safe_r2.shape[0]
            p = diamond_angle(x[rest], y[rest])
            j = np.minimum((p * (cells * 0.25)).astype(np.int64), cells - 1)
            ok[rest] = r2[rest] < self.safe_r2[j]
        return ok

    def _residual(self, x: np.ndarray, y: np.ndarray, mdx: np.ndarray, mdy: np.ndarray):
        """``distort(x, y) - (mdx, mdy)`` on the normalised plane (as the kernel)."""
        k1, k2, p1, p2 = self.distortion
        r2 = x * x + y * y
        rad = 1.0 + k1 * r2 + k2 * r2 * r2
        ex = x * rad + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) - mdx
        ey = y * rad + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y - mdy
        return ex, ey

    def _jacobian_det(self, x: np.ndarray, y: np.ndarray, r2: np.ndarray, rad: np.ndarray):
        """Determinant of d distort / d m (as the kernel's ``_jacobian_det``)."""
        k1, k2, p1, p2 = self.distortion
        radp = 2.0 * k1 + 4.0 * k2 * r2
        a = rad + radp * x * x + 2.0 * p1 * y + 6.0 * p2 * x
        b = radp * x * y + 2.0 * p1 * x + 2.0 * p2 * y
        c = rad + radp * y * y + 6.0 * p1 * y + 2.0 * p2 * x
        return a * c - b * b

    def _undistort_numpy(self, mdx: np.ndarray, mdy: np.ndarray):
        """Damped Newton inversion of the distortion; returns (mx, my, converged).

        Per element the same steps as ``hal.camera_kernels._omni_lift`` (see its comments).
        """
        k1, k2, p1, p2 = self.distortion
        ok = np.isfinite(mdx) & np.isfinite(mdy)
        if not any(self.distortion):
            return mdx.copy(), mdy.copy(), ok
        rd = np.sqrt(mdx * mdx + mdy * mdy)
        r0 = rd
        if k2 > 0.0 and k1 >= 0.0:
            r0 = np.minimum(r0, (rd / k2) ** 0.2)
        if k1 > 0.0 and k2 >= 0.0:
            r0 = np.minimum(r0, (rd / k1) ** (1.0 / 3.0))
        r0 = np.minimum(r0, 0.999 * math.sqrt(self.r2_fold))
        shrink = np.where(rd > 0.0, r0 / rd, 1.0)
        x, y = mdx * shrink, mdy * shrink
        for _ in range(MAX_STEP_HALVINGS):
            r2 = x * x + y * y
            folded = ~(self._jacobian_det(x, y, r2, 1.0 + k1 * r2 + k2 * r2 * r2) > 0.0)
            folded |= ~self._inside_safe(x, y, r2)
            if not folded.any():
                break
            x = np.where(folded, x * 0.5, x)
            y = np.where(folded, y * 0.5, y)
        tol = NEWTON_TOLERANCE * (1.0 + rd)
        active = ok.copy()
        ok = np.zeros_like(ok)
        for it in range(MAX_NEWTON_ITERATIONS + 1):
            ex, ey = self._residual(x, y, mdx, mdy)
            done = active & (np.abs(ex) <= tol) & (np.abs(ey) <= tol)
            ok |= done
            active &= ~done
            if it == MAX_NEWTON_ITERATIONS or not active.any():
                break
            r2 = x * x + y * y
            rad = 1.0 + k1 * r2 + k2 * r2 * r2
            radp = 2.0 * k1 + 4.0 * k2 * r2
            a = rad + radp * x * x + 2.0 * p1 * y + 6.0 * p2 * x
            b = radp * x * y + 2.0 * p1 * x + 2.0 * p2 * y
            c = rad + radp * y * y + 6.0 * p1 * y + 2.0 * p2 * x
            det = a * c - b * b
            active &= det > 0.0  # a fold (or NaN): no unique preimage, give up on this pixel
            dx = (c * ex - b * ey) / det
            dy = (a * ey - b * ex) / det
            # damped step: halve until it stays where the distortion is invertible and lowers the
            # residual
            e0 = ex * ex + ey * ey
            t = np.ones_like(x)
            nx, ny = x.copy(), y.copy()
            pending = active.copy()
            for _ in range(MAX_STEP_HALVINGS):
                tx = x - t * dx
                ty = y - t * dy
                fx1, fy1 = self._residual(tx, ty, mdx, mdy)
                tr2 = tx * tx + ty * ty
                trad = 1.0 + k1 * tr2 + k2 * tr2 * tr2
                good = pending & self._inside_safe(tx, ty, tr2)
                good &= self._jacobian_det(tx, ty, tr2, trad) > 0.0
                good &= fx1 * fx1 + fy1 * fy1 < e0
                nx = np.where(good, tx, nx)
                ny = np.where(good, ty, ny)
                pending &= ~good
                if not pending.any():
                    break
                t = np.where(pending, t * 0.5, t)
            active &= ~pending
            x = np.where(active, nx, x)
            y = np.where(active, ny, y)
        return x, y, ok

    def _lift_numpy(self, px: np.ndarray, out: np.ndarray) -> None:
        fx, fy = self.focal
        cx, cy = self.center
        xi = self.xi
        with np.errstate(all="ignore"):
            mdy = (px[:, 1] - cy) / fy
            mdx = (px[:, 0] - cx - self.skew * mdy) / fx
            x, y, ok = self._undistort_numpy(mdx, mdy)
            r2 = x * x + y * y
            disc = 1.0 + (1.0 - xi * xi) * r2
            disc = np.where((disc < 0.0) & (disc >= -RIM_TOLERANCE), 0.0, disc)  # rim rounding
            ok &= self._inside_safe(x, y, r2) & (disc >= 0.0)
            f = (xi + np.sqrt(disc)) / (r2 + 1.0)
            bx = f * x
            by = f * y
            bz = f - xi
            n = np.sqrt(bx * bx + by * by + bz * bz)
            out[:, 0] = bx / n
            out[:, 1] = by / n
            out[:, 2] = bz / n
        out[~ok] = np.nan


class OcamModel(CameraModel):
    """Scaramuzza's polynomial model (OCamCalib ``calib_results.txt``; MATLAB fisheye).

    Axis convention: OCamCalib's 2-D points are ``(row, column)`` and its ``xc`` is the **row** of
    the centre; its 3-D frame is ``(x_o, y_o, z_o)`` = (along rows, along columns, z) with
    ``z_o = pol(rho)`` negative near the centre. This class takes ``center = (cx, cy)`` as
    (column, row) like every other model here, and returns bearings in the camera frame of this
    package: ``(x, y, z) = (y_o, x_o, -z_o)`` (a proper rotation), so the image centre is +z.

    Lift (OCamCalib ``cam2world``): ``(xp, yp) = A^-1 (row - xc, col - yc)`` with
    ``A = [[c, d], [e, 1]]``, ``rho = |(xp, yp)|``, bearing ``~ (xp, yp, pol(rho))``.
    Project (OCamCalib ``world2cam``): ``theta = atan2(z_o, |(x_o, y_o)|)``,
    ``rho = invpol(theta)``, ``(row, col) = A (rho x_o, rho y_o) / |(x_o, y_o)| + (xc, yc)``.
    The inverse polynomial is OCamCalib's fit of the inverse, so project and lift agree only to the
    fit's accuracy (a fraction of a pixel on the real calibration; see the tests).

    Validity: ``r_valid`` is the radius up to which ``atan2(pol(r), r)`` increases strictly, capped
    at the farthest image corner (the polynomial is meaningless beyond the calibrated image);
    pixels beyond it lift to NaN, and points with ``theta > theta(r_valid)`` are invalid.

    Parameters
    ----------
    size
        ``(width, height)`` in pixels.
    polynomial
        ``pol``: ``a0, a1, ...`` in increasing powers of rho (pixels); ``a0 < 0``.
    inverse_polynomial
        ``invpol``: coefficients in increasing powers of theta (radians), giving rho in pixels.
    center
        ``(cx, cy)`` = (column, row) of the centre, pixels.
    affine
        OCamCalib's ``(c, d, e)``.

    Raises
    ------
    ValueError
        Non-finite coefficients, empty polynomials, ``a0 >= 0`` or a singular affine matrix.
    """

    def __init__(
        self,
        size: tuple[int, int],
        polynomial: Sequence[float],
        inverse_polynomial: Sequence[float],
        center: Sequence[float],
        affine: Sequence[float] = (1.0, 0.0, 0.0),
    ) -> None:
        pol = np.array(polynomial, dtype=np.float64)
        invpol = np.array(inverse_polynomial, dtype=np.float64)
        if pol.ndim != 1 or pol.size < 2 or invpol.ndim != 1 or invpol.size < 2:
            raise ValueError("polynomial and inverse_polynomial need at least 2 coefficients")
        if len(center) != 2 or len(affine) != 3:
            raise ValueError("center needs 2 values, affine 3 (c, d, e)")
        values = [*pol, *invpol, *center, *affine]
        if not all(math.isfinite(float(x)) for x in values):
            raise ValueError("ocam coefficients must be finite")
        if pol[0] >= 0.0:
            raise ValueError(f"polynomial[0] must be < 0 (OCamCalib convention), got {pol[0]}")
        c, d, e = (float(a) for a in affine)
        if abs(c - d * e) < 1e-12:
            raise ValueError(f"affine (c, d, e) = {tuple(affine)} is singular (c - d e = 0)")
        self.size = (int(size[0]), int(size[1]))
        self.polynomial = pol
        self.inverse_polynomial = invpol
        self.center = (float(center[0]), float(center[1]))
        self.affine = (c, d, e)
        self.r_valid, self.theta_max = self._valid_radius()
        self._params = np.array(
            [*self.center, c, d, e, self.r_valid, self.theta_max], dtype=np.float64
        )

    def __repr__(self) -> str:
        return (
            f"OcamModel(size={self.size}, center={self.center}, affine={self.affine}, "
            f"polynomial={self.polynomial.tolist()}, r_valid={self.r_valid:.1f})"
        )

    def _valid_radius(self) -> tuple[float, float]:
        """``(r_valid, theta_max)``: see the class docstring."""
        w, h = self.size
        c, d, e = self.affine
        corners = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [-0.5, h - 0.5], [w - 0.5, h - 0.5]])
        du = corners[:, 0] - self.center[0]
        dv = corners[:, 1] - self.center[1]
        invdet = 1.0 / (c - d * e)
        r_img = float(np.max(np.hypot(invdet * (dv - d * du), invdet * (-e * dv + c * du))))
        r = np.linspace(0.0, r_img, 8193)
        theta = np.arctan2(_horner(self.polynomial, r), r)
        rising = np.diff(theta) > 0.0
        last = int(np.argmin(rising)) if not rising.all() else len(rising)
        if last == 0:
            raise ValueError("ocam polynomial gives no monotonic radius range")
        return float(r[last]), float(theta[last])

    def _project_numba(self, pts: np.ndarray, pixels: np.ndarray, valid: np.ndarray) -> None:
        from hal.camera_kernels import _ocam_project

        _ocam_project(pts, self._params, self.inverse_polynomial, pixels, valid)

    def _lift_numba(self, px: np.ndarray, out: np.ndarray) -> None:
        from hal.camera_kernels import _ocam_lift

        _ocam_lift(px, self._params, self.polynomial, out)

    def _project_numpy(self, pts: np.ndarray, pixels: np.ndarray, valid: np.ndarray) -> None:
        cx, cy = self.center
        c, d, e = self.affine
        xo, yo, zo = pts[:, 1], pts[:, 0], -pts[:, 2]
        with np.errstate(all="ignore"):
            norm = np.sqrt(xo * xo + yo * yo)
            theta = np.arctan2(zo, norm)
            ok = (theta <= self.theta_max) & np.isfinite(norm) & ((norm > 0.0) | (zo < 0.0))
            rho = _horner(self.inverse_polynomial, theta)
            off_axis = norm > 0.0
            xr = np.where(off_axis, xo / norm * rho, 0.0)
            yr = np.where(off_axis, yo / norm * rho, 0.0)
            pixels[:, 0] = xr * e + yr + cx
            pixels[:, 1] = xr * c + yr * d + cy
        pixels[~ok] = np.nan
        valid[:] = ok

    def _lift_numpy(self, px: np.ndarray, out: np.ndarray) -> None:
        cx, cy = self.center
        c, d, e = self.affine
        invdet = 1.0 / (c - d * e)
        with np.errstate(all="ignore"):
            du = px[:, 0] - cx
            dv = px[:, 1] - cy
            xp = invdet * (dv - d * du)
            yp = invdet * (-e * dv + c * du)
            r = np.sqrt(xp * xp + yp * yp)
            ok = r <= self.r_valid
            zp = _horner(self.polynomial, r)
            n = np.sqrt(xp * xp + yp * yp + zp * zp)
            out[:, 0] = yp / n
            out[:, 1] = xp / n
            out[:, 2] = -zp / n
        out[~ok] = np.nan


def _fov_weight(alpha: float) -> float:
    """``w`` of the validity rule ``z > -w d`` of the EUCM and the double sphere (Usenko et al.
    2018, eqs. 22 and 44): ``alpha / (1 - alpha)`` for ``alpha <= 0.5``, else
    ``(1 - alpha) / alpha``."""
    return alpha / (1.0 - alpha) if alpha <= 0.5 else (1.0 - alpha) / alpha


def _check_pinhole_part(focal: Sequence[float], center: Sequence[float], values: list) -> None:
    if len(focal) != 2 or len(center) != 2:
        raise ValueError("focal and center need 2 values each")
    if not all(math.isfinite(float(x)) for x in values):
        raise ValueError(f"camera parameters must be finite, got {values}")
    if min(focal) <= 0.0:
        raise ValueError(f"focal lengths must be > 0, got {tuple(focal)}")


class DoubleSphereModel(CameraModel):
    """Double sphere model (Usenko, Demmel & Cremers, 3DV 2018; Kalibr ``ds``; basalt ``ds``).

    Project (eqs. 40-45)::

        d1 = |X|;  d2 = |(x, y, xi d1 + z)|
        u = fx x / (alpha d2 + (1 - alpha) (xi d1 + z)) + cx   (v alike with fy, y, cy)
        valid: z > -w2 d1,  w2 = (w1 + xi) / sqrt(2 w1 xi + xi^2 + 1),
               w1 = alpha / (1 - alpha) (alpha <= 0.5) else (1 - alpha) / alpha

    Lift (eqs. 46-50): ``m = ((u - cx) / fx, (v - cy) / fy)``, ``r2 = |m|^2`` (at most
    ``1 / (2 alpha - 1)`` for ``alpha > 0.5``), ``mz = (1 - alpha^2 r2) / (alpha sqrt(1 - (2 alpha
    - 1) r2) + 1 - alpha)``, bearing ``(mz xi + sqrt(mz^2 + (1 - xi^2) r2)) / (mz^2 + r2) (mx, my,
    mz) - (0, 0, xi)`` (no ray where the root's argument is negative).

    Parameters
    ----------
    size
        ``(width, height)`` in pixels.
    xi, alpha
        The model's two parameters: ``xi`` finite, ``0 <= alpha < 1``.
    focal, center
        ``(fx, fy)`` > 0 and ``(cx, cy)`` in pixels.

    Raises
    ------
    ValueError
        A non-finite parameter, a non-positive focal length or alpha outside ``[0, 1)``.
    """

    def __init__(
        self,
        size: tuple[int, int],
        xi: float,
        alpha: float,
        focal: Sequence[float],
        center: Sequence[float],
    ) -> None:
        _check_pinhole_part(focal, center, [xi, alpha, *focal, *center])
        if not 0.0 <= alpha < 1.0:
            raise ValueError(f"alpha must be in [0, 1), got {alpha}")
        self.size = (int(size[0]), int(size[1]))
        self.xi, self.alpha = float(xi), float(alpha)
        self.focal = (float(focal[0]), float(focal[1]))
        self.center = (float(center[0]), float(center[1]))
        w1 = _fov_weight(self.alpha)
        #: validity: z > -w2 |X|
        self.w2 = (w1 + self.xi) / math.sqrt(2.0 * w1 * self.xi + self.xi * self.xi + 1.0)
        #: largest liftable r2 = |m|^2
        self.r2_max = 1.0 / (2.0 * self.alpha - 1.0) if self.alpha > 0.5 else math.inf
        self._params = np.array(
            [*self.focal, *self.center, self.xi, self.alpha, self.w2, self.r2_max],
            dtype=np.float64,
        )

    def __repr__(self) -> str:
        return (
            f"DoubleSphereModel(size={self.size}, xi={self.xi}, alpha={self.alpha}, "
            f"focal={self.focal}, center={self.center})"
        )

    def _project_numba(self, pts: np.ndarray, pixels: np.ndarray, valid: np.ndarray) -> None:
        from hal.camera_kernels import _ds_project

        _ds_project(pts, self._params, pixels, valid)

    def _lift_numba(self, px: np.ndarray, out: np.ndarray) -> None:
        from hal.camera_kernels import _ds_lift

        _ds_lift(px, self._params, out)

    def _project_numpy(self, pts: np.ndarray, pixels: np.ndarray, valid: np.ndarray) -> None:
        fx, fy = self.focal
        cx, cy = self.center
        xi, alpha = self.xi, self.alpha
        x, y, z = pts[:, 0], pts[:, 1], pts[:, 2]
        with np.errstate(all="ignore"):
            d1 = np.sqrt(x * x + y * y + z * z)
            ok = (d1 > 0.0) & (d1 < np.inf) & (z > -self.w2 * d1)
            k = xi * d1 + z
            d2 = np.sqrt(x * x + y * y + k * k)
            den = alpha * d2 + (1.0 - alpha) * k
            ok &= den > 0.0
            pixels[:, 0] = fx * (x / den) + cx
            pixels[:, 1] = fy * (y / den) + cy
        pixels[~ok] = np.nan
        valid[:] = ok

    def _lift_numpy(self, px: np.ndarray, out: np.ndarray) -> None:
        fx, fy = self.focal
        cx, cy = self.center
        xi, alpha = self.xi, self.alpha
        with np.errstate(all="ignore"):
            mx = (px[:, 0] - cx) / fx
            my = (px[:, 1] - cy) / fy
            r2 = mx * mx + my * my
            ok = r2 <= self.r2_max
            mz = (1.0 - alpha * alpha * r2) / (
                alpha * np.sqrt(1.0 - (2.0 * alpha - 1.0) * r2) + 1.0 - alpha
            )
            disc = mz * mz + (1.0 - xi * xi) * r2
            ok &= disc >= 0.0
            f = (mz * xi + np.sqrt(disc)) / (mz * mz + r2)
            bx = f * mx
            by = f * my
            bz = f * mz - xi
            n = np.sqrt(bx * bx + by * by + bz * bz)
            out[:, 0] = bx / n
            out[:, 1] = by / n
            out[:, 2] = bz / n
        out[~ok] = np.nan


class EucmModel(CameraModel):
    """Extended unified camera model (Khomutenko, Garcia & Martinet, RA-L 2016; Kalibr ``eucm``).

    Project (Khomutenko eqs. 6-8; the validity as Usenko et al. 2018, eq. 22)::

        d = sqrt(beta (x^2 + y^2) + z^2)
        u = fx x / (alpha d + (1 - alpha) z) + cx              (v alike with fy, y, cy)
        valid: z > -w d,  w = alpha / (1 - alpha) (alpha <= 0.5) else (1 - alpha) / alpha

    Lift: ``m = ((u - cx) / fx, (v - cy) / fy)``, ``r2 = |m|^2`` (at most ``1 / (beta (2 alpha -
    1))`` for ``alpha > 0.5``), ``mz = (1 - beta alpha^2 r2) / (alpha sqrt(1 - (2 alpha - 1) beta
    r2) + 1 - alpha)``, bearing ``(mx, my, mz) / |(mx, my, mz)|``. ``beta = 1`` is the unified
    model with ``xi = alpha / (1 - alpha)`` and focal lengths divided by ``1 - alpha``.

    Parameters
    ----------
    size
        ``(width, height)`` in pixels.
    alpha, beta
        ``0 <= alpha < 1``, ``beta > 0``.
    focal, center
        ``(fx, fy)`` > 0 and ``(cx, cy)`` in pixels.

    Raises
    ------
    ValueError
        A non-finite parameter, a non-positive focal length or beta, alpha outside ``[0, 1)``.
    """

    def __init__(
        self,
        size: tuple[int, int],
        alpha: float,
        beta: float,
        focal: Sequence[float],
        center: Sequence[float],
    ) -> None:
        _check_pinhole_part(focal, center, [alpha, beta, *focal, *center])
        if not 0.0 <= alpha < 1.0:
            raise ValueError(f"alpha must be in [0, 1), got {alpha}")
        if not beta > 0.0:
            raise ValueError(f"beta must be > 0, got {beta}")
        self.size = (int(size[0]), int(size[1]))
        self.alpha, self.beta = float(alpha), float(beta)
        self.focal = (float(focal[0]), float(focal[1]))
        self.center = (float(center[0]), float(center[1]))
        #: validity: z > -w d
        self.w = _fov_weight(self.alpha)
        #: largest liftable r2 = |m|^2
        self.r2_max = 1.0 / (self.beta * (2.0 * self.alpha - 1.0)) if self.alpha > 0.5 else math.inf
        self._params = np.array(
            [*self.focal, *self.center, self.alpha, self.beta, self.w, self.r2_max],
            dtype=np.float64,
        )

    def __repr__(self) -> str:
        return (
            f"EucmModel(size={self.size}, alpha={self.alpha}, beta={self.beta}, "
            f"focal={self.focal}, center={self.center})"
        )

    def _project_numba(self, pts: np.ndarray, pixels: np.ndarray, valid: np.ndarray) -> None:
        from hal.camera_kernels import _eucm_project

        _eucm_project(pts, self._params, pixels, valid)

    def _lift_numba(self, px: np.ndarray, out: np.ndarray) -> None:
        from hal.camera_kernels import _eucm_lift

        _eucm_lift(px, self._params, out)

    def _project_numpy(self, pts: np.ndarray, pixels: np.ndarray, valid: np.ndarray) -> None:
        fx, fy = self.focal
        cx, cy = self.center
        alpha, beta = self.alpha, self.beta
        x, y, z = pts[:, 0], pts[:, 1], pts[:, 2]
        with np.errstate(all="ignore"):
            n = np.sqrt(x * x + y * y + z * z)
            d = np.sqrt(beta * (x * x + y * y) + z * z)
            ok = (n > 0.0) & (n < np.inf) & (z > -self.w * d)
            den = alpha * d + (1.0 - alpha) * z
            ok &= den > 0.0
            pixels[:, 0] = fx * (x / den) + cx
            pixels[:, 1] = fy * (y / den) + cy
        pixels[~ok] = np.nan
        valid[:] = ok

    def _lift_numpy(self, px: np.ndarray, out: np.ndarray) -> None:
        fx, fy = self.focal
        cx, cy = self.center
        alpha, beta = self.alpha, self.beta
        with np.errstate(all="ignore"):
            mx = (px[:, 0] - cx) / fx
            my = (px[:, 1] - cy) / fy
            r2 = mx * mx + my * my
            ok = r2 <= self.r2_max
            mz = (1.0 - beta * alpha * alpha * r2) / (
                alpha * np.sqrt(1.0 - (2.0 * alpha - 1.0) * beta * r2) + 1.0 - alpha
            )
            n = np.sqrt(mx * mx + my * my + mz * mz)
            out[:, 0] = mx / n
            out[:, 1] = my / n
            out[:, 2] = mz / n
        out[~ok] = np.nan


def kb_theta_max(k: Sequence[float]) -> float:
    """Largest incidence angle (rad) of a Kannala-Brandt model: the first angle in ``(0, pi]``
    where ``d(theta) = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)`` stops
    increasing (the smallest positive real root of ``d'``, a polynomial in ``theta^2``), else
    ``pi``; less :data:`SAFE_RADIUS_MARGIN` of it."""
    k1, k2, k3, k4 = (float(c) for c in k)
    # d'(theta) = 1 + 3 k1 s + 5 k2 s^2 + 7 k3 s^3 + 9 k4 s^4, s = theta^2
    coeffs = np.trim_zeros(np.array([9.0 * k4, 7.0 * k3, 5.0 * k2, 3.0 * k1, 1.0]), "f")
    limit = math.pi
    if coeffs.size > 1:
        roots = np.roots(coeffs)
        real = roots[(np.abs(roots.imag) <= FOLD_ROOT_IMAG_TOLERANCE * np.abs(roots))].real
        real = real[real > 0.0]
        if real.size:
            limit = min(limit, math.sqrt(float(real.min())))
    return limit * (1.0 - SAFE_RADIUS_MARGIN)


class KannalaBrandtModel(CameraModel):
    """Kannala-Brandt model (Kannala & Brandt, PAMI 2006, eq. 6 with four terms; Kalibr
    ``pinhole`` + ``equidistant``, OpenCV ``cv::fisheye``).

    Project::

        theta = atan2(|(x, y)|, z)
        d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)
        u = fx d x / |(x, y)| + cx                              (v alike with fy, y, cy)
        valid: theta < theta_max (where d stops increasing, at most pi: :func:`kb_theta_max`)

    Lift: ``m = ((u - cx) / fx, (v - cy) / fy)``, ``theta`` the root of ``d(theta) = |m|`` in
    ``[0, theta_max)`` (Newton's steps, kept inside a bisection bracket; stops at
    ``NEWTON_TOLERANCE (1 + |m|)``, gives up after :data:`KB_ITERATIONS`), bearing
    ``(sin theta m / |m|, cos theta)``; no ray for ``|m| >= d(theta_max)``.

    Parameters
    ----------
    size
        ``(width, height)`` in pixels.
    focal, center
        ``(fx, fy)`` > 0 and ``(cx, cy)`` in pixels.
    distortion
        ``(k1, k2, k3, k4)``.

    Raises
    ------
    ValueError
        A non-finite parameter or a non-positive focal length.
    """

    def __init__(
        self,
        size: tuple[int, int],
        focal: Sequence[float],
        center: Sequence[float],
        distortion: Sequence[float] = (0.0, 0.0, 0.0, 0.0),
    ) -> None:
        if len(distortion) != 4:
            raise ValueError("distortion needs 4 values (k1 k2 k3 k4)")
        _check_pinhole_part(focal, center, [*focal, *center, *distortion])
        self.size = (int(size[0]), int(size[1]))
        self.focal = (float(focal[0]), float(focal[1]))
        self.center = (float(center[0]), float(center[1]))
        self.distortion = tuple(float(k) for k in distortion)
        self.theta_max = kb_theta_max(self.distortion)
        self.rd_max = float(self._radius(np.array([self.theta_max]))[0])
        self._params = np.array(
            [*self.focal, *self.center, *self.distortion, self.theta_max, self.rd_max],
            dtype=np.float64,
        )

    def __repr__(self) -> str:
        return (
            f"KannalaBrandtModel(size={self.size}, focal={self.focal}, center={self.center}, "
            f"distortion={self.distortion})"
        )

    def _radius(self, theta: np.ndarray) -> np.ndarray:
        """``d(theta)`` (as the kernel's ``_kb_radius``)."""
        k1, k2, k3, k4 = self.distortion
        t2 = theta * theta
        return theta * (1.0 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))

    def _project_numba(self, pts: np.ndarray, pixels: np.ndarray, valid: np.ndarray) -> None:
        from hal.camera_kernels import _kb_project

        _kb_project(pts, self._params, pixels, valid)

    def _lift_numba(self, px: np.ndarray, out: np.ndarray) -> None:
        from hal.camera_kernels import _kb_lift

        _kb_lift(px, self._params, out)

    def _project_numpy(self, pts: np.ndarray, pixels: np.ndarray, valid: np.ndarray) -> None:
        fx, fy = self.focal
        cx, cy = self.center
        x, y, z = pts[:, 0], pts[:, 1], pts[:, 2]
        with np.errstate(all="ignore"):
            n = np.sqrt(x * x + y * y + z * z)
            r = np.sqrt(x * x + y * y)
            theta = np.arctan2(r, z)
            ok = (n > 0.0) & (n < np.inf) & (theta < self.theta_max)
            s = np.where(r > 0.0, self._radius(theta) / r, 0.0)
            pixels[:, 0] = fx * (s * x) + cx
            pixels[:, 1] = fy * (s * y) + cy
        pixels[~ok] = np.nan
        valid[:] = ok

    def _lift_numpy(self, px: np.ndarray, out: np.ndarray) -> None:
        fx, fy = self.focal
        cx, cy = self.center
        k1, k2, k3, k4 = self.distortion
        with np.errstate(all="ignore"):
            mx = (px[:, 0] - cx) / fx
            my = (px[:, 1] - cy) / fy
            rd = np.sqrt(mx * mx + my * my)
            ok = rd < self.rd_max
            tol = NEWTON_TOLERANCE * (1.0 + rd)
            lo = np.zeros_like(rd)
            hi = np.full_like(rd, self.theta_max)
            theta = np.minimum(rd, 0.5 * self.theta_max)
            active = ok.copy()
            ok = np.zeros_like(ok)
            for it in range(KB_ITERATIONS + 1):
                e = self._radius(theta) - rd
                done = active & (np.abs(e) <= tol)
                ok |= done
                active &= ~done
                if it == KB_ITERATIONS or not active.any():
                    break
                hi = np.where(active & (e > 0.0), theta, hi)
                lo = np.where(active & (e < 0.0), theta, lo)
                t2 = theta * theta
                dp = 1.0 + t2 * (3.0 * k1 + t2 * (5.0 * k2 + t2 * (7.0 * k3 + t2 * 9.0 * k4)))
                step = theta - e / dp
                inside = (step > lo) & (step < hi)  # False for NaN
                theta = np.where(active, np.where(inside, step, 0.5 * (lo + hi)), theta)
            s = np.where(rd > 0.0, np.sin(theta) / rd, 0.0)
            out[:, 0] = s * mx
            out[:, 1] = s * my
            out[:, 2] = np.cos(theta)
        out[~ok] = np.nan


__all__ = [
    "CameraModel",
    "DoubleSphereModel",
    "EucmModel",
    "KannalaBrandtModel",
    "OcamModel",
    "OmniModel",
    "diamond_angle",
    "distortion_safe_r2",
    "fold_radius",
    "kb_theta_max",
    "omni_project_jacobian",
    "radial_fold_r2",
]

"""numba kernels of the camera models in :mod:`hal.camera_model`.

Each kernel does, per row, exactly the floating-point operations of the numpy version in
``hal/camera_model.py`` in the same order, so both give the same numbers (checked in
``tests/unit/test_camera_model.py``). The kernels take C-contiguous float64 arrays and write into
outputs allocated by the caller; the wrappers in :mod:`hal.camera_model` check the inputs.

Parameter vectors (float64, 1-D):

- omni ``params``: ``[fx, fy, cx, cy, skew, xi, k1, k2, p1, p2, fov, r2_fold, safe_r2_min]``,
  where ``fov`` is the lower bound of ``z/|X|`` (``xi`` for ``xi <= 1``, ``1/xi`` above),
  ``r2_fold`` the squared normalised radius where the radial distortion stops being monotonic and
  ``safe_r2_min`` the smallest entry of ``safe_r2``: the table (float64, 1-D, uniform in the
  diamond angle) of squared normalised radii before the first fold of the distortion
  (``hal.camera_model.distortion_safe_r2``).
- ocam ``params``: ``[cx, cy, c, d, e, r_valid, theta_max]``; ``pol`` and ``invpol`` are the
  OCamCalib polynomials in increasing powers.
- double sphere ``params``: ``[fx, fy, cx, cy, xi, alpha, w2, r2_max]`` (validity ``z > -w2 |X|``,
  liftable ``|m|^2 <= r2_max``).
- EUCM ``params``: ``[fx, fy, cx, cy, alpha, beta, w, r2_max]`` (validity ``z > -w d``).
- Kannala-Brandt ``params``: ``[fx, fy, cx, cy, k1, k2, k3, k4, theta_max, rd_max]``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Newton iterations allowed to undo the radial-tangential distortion
MAX_NEWTON_ITERATIONS = 30
#: Newton stops when the distortion residual is below this times ``1 + |md|``
NEWTON_TOLERANCE = 1e-13
#: ``1 + (1 - xi^2) r^2`` this far below 0 is rounding at the rim (xi > 1), taken as the rim
RIM_TOLERANCE = 1e-12
#: halvings of a Newton step tried before the inversion gives up on a pixel
MAX_STEP_HALVINGS = 40
#: iterations allowed to invert the Kannala-Brandt polynomial (Newton, bisection as a fallback)
KB_ITERATIONS = 60


@njit(cache=True, nogil=True)
def _jacobian_det(x, y, r2, rad, k1, k2, p1, p2):
    """Determinant of d distort / d m at ``(x, y)``; ``r2 = x^2 + y^2``, ``rad`` radial factor."""
    radp = 2.0 * k1 + 4.0 * k2 * r2
    a = rad + radp * x * x + 2.0 * p1 * y + 6.0 * p2 * x
    b = radp * x * y + 2.0 * p1 * x + 2.0 * p2 * y
    c = rad + radp * y * y + 6.0 * p1 * y + 2.0 * p2 * x
    return a * c - b * b


@njit(cache=True, nogil=True)
def _inside_safe(x, y, r2, safe_r2, safe_r2_min):
    """``r2 < safe_r2[cell]`` with the cell of the diamond angle of ``(x, y)``; False for NaN.

    The same operations as ``hal.camera_model.diamond_angle`` and ``OmniModel._inside_safe``.
    """
    if r2 < safe_r2_min:
        return True  # inside the fold in every direction: no look-up
    if not r2 < np.inf:
        return False
    t = y / (abs(x) + abs(y))
    if x >= 0.0:
        p = t if y >= 0.0 else 4.0 + t
    else:
        p = 2.0 - t
    cells = safe_r2.shape[0]
    j = int(p * (cells * 0.25))
    if j > cells - 1:
        j = cells - 1
    return r2 < safe_r2[j]


@njit(cache=True, nogil=True)
def _omni_project(points, params, safe_r2, pixels, valid):
    """Unified-sphere projection of ``points`` (N, 3) into ``pixels`` (N, 2) and ``valid`` (N,)."""
    fx, fy, cx, cy, skew, xi = params[0], params[1], params[2], params[3], params[4], params[5]
    k1, k2, p1, p2, fov, safe_r2_min = (
        params[6],
        params[7],
        params[8],
        params[9],
        params[10],
        params[12],
    )
    for i in range(points.shape[0]):
        x = points[i, 0]
        y = points[i, 1]
        z = points[i, 2]
        n = math.sqrt(x * x + y * y + z * z)
        ok = n > 0.0 and n < np.inf
        zs = z / n if ok else 0.0
        ok = ok and zs > -fov
        if not ok:
            pixels[i, 0] = np.nan
            pixels[i, 1] = np.nan
            valid[i] = False
            continue
        den = zs + xi
        mx = (x / n) / den
        my = (y / n) / den
        r2 = mx * mx + my * my
        if not _inside_safe(mx, my, r2, safe_r2, safe_r2_min):
            pixels[i, 0] = np.nan  # past the first fold on the way out from the centre
            pixels[i, 1] = np.nan
            valid[i] = False
            continue
        rad = 1.0 + k1 * r2 + k2 * r2 * r2
        if not _jacobian_det(mx, my, r2, rad, k1, k2, p1, p2) > 0.0:
            pixels[i, 0] = np.nan  # the distortion folds here: not invertible
            pixels[i, 1] = np.nan
            valid[i] = False
            continue
        mdx = mx * rad + 2.0 * p1 * mx * my + p2 * (r2 + 2.0 * mx * mx)
        mdy = my * rad + p1 * (r2 + 2.0 * my * my) + 2.0 * p2 * mx * my
        pixels[i, 0] = fx * mdx + skew * mdy + cx
        pixels[i, 1] = fy * mdy + cy
        valid[i] = True


@njit(cache=True, nogil=True)
def _distortion_residual(x, y, k1, k2, p1, p2, mdx, mdy):
    """``distort(x, y) - (mdx, mdy)`` on the normalised plane."""
    r2 = x * x + y * y
    rad = 1.0 + k1 * r2 + k2 * r2 * r2
    ex = x * rad + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) - mdx
    ey = y * rad + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y - mdy
    return ex, ey


@njit(cache=True, nogil=True)
def _newton_start(mdx, mdy, k1, k2, p1, p2, r2_fold, safe_r2, safe_r2_min):
    """Start of the distortion inversion: ``md``, pulled in where it cannot be the answer.

    ``|g(r)| >= k2 r^5`` (k1, k2 >= 0) and ``>= k1 r^3`` (k1 >= 0, k2 >= 0) give a radius that
    is at most the answer; far outside a real image Newton from ``md`` would need hundreds of
    steps. The start also stays inside the fold radius and is halved towards the centre until
    the Jacobian determinant is positive there and it lies inside the safe radius (the
    tangential terms move the fold).
    """
    rd = math.sqrt(mdx * mdx + mdy * mdy)
    r0 = rd
    if k2 > 0.0 and k1 >= 0.0:
        r0 = min(r0, (rd / k2) ** 0.2)
    if k1 > 0.0 and k2 >= 0.0:
        r0 = min(r0, (rd / k1) ** (1.0 / 3.0))
    r0 = min(r0, 0.999 * math.sqrt(r2_fold))
    shrink = r0 / rd if rd > 0.0 else 1.0
    x = mdx * shrink
    y = mdy * shrink
    for _ in range(MAX_STEP_HALVINGS):
        r2 = x * x + y * y
        if _jacobian_det(x, y, r2, 1.0 + k1 * r2 + k2 * r2 * r2, k1, k2, p1, p2) > 0.0:
            if _inside_safe(x, y, r2, safe_r2, safe_r2_min):
                break
        x = x * 0.5
        y = y * 0.5
    return x, y, rd


@njit(cache=True, nogil=True)
def _omni_lift(pixels, params, safe_r2, bearings):
    """Unified-sphere lift of ``pixels`` (N, 2) into unit ``bearings`` (N, 3); NaN: no ray."""
    fx, fy, cx, cy, skew, xi = params[0], params[1], params[2], params[3], params[4], params[5]
    k1, k2, p1, p2, r2_fold = params[6], params[7], params[8], params[9], params[11]
    safe_r2_min = params[12]
    distorted = k1 != 0.0 or k2 != 0.0 or p1 != 0.0 or p2 != 0.0
    for i in range(pixels.shape[0]):
        mdy = (pixels[i, 1] - cy) / fy
        mdx = (pixels[i, 0] - cx - skew * mdy) / fx
        x = mdx
        y = mdy
        ok = math.isfinite(mdx) and math.isfinite(mdy)
        if ok and distorted:
            x, y, rd = _newton_start(mdx, mdy, k1, k2, p1, p2, r2_fold, safe_r2, safe_r2_min)
            tol = NEWTON_TOLERANCE * (1.0 + rd)
            ok = False
            for it in range(MAX_NEWTON_ITERATIONS + 1):
                ex, ey = _distortion_residual(x, y, k1, k2, p1, p2, mdx, mdy)
                if abs(ex) <= tol and abs(ey) <= tol:
                    ok = True
                    break
                if it == MAX_NEWTON_ITERATIONS:
                    break
                r2 = x * x + y * y
                rad = 1.0 + k1 * r2 + k2 * r2 * r2
                radp = 2.0 * k1 + 4.0 * k2 * r2
                a = rad + radp * x * x + 2.0 * p1 * y + 6.0 * p2 * x
                b = radp * x * y + 2.0 * p1 * x + 2.0 * p2 * y
                c = rad + radp * y * y + 6.0 * p1 * y + 2.0 * p2 * x
                det = a * c - b * b
                if not det > 0.0:
                    break  # a fold: no unique preimage
                dx = (c * ex - b * ey) / det
                dy = (a * ey - b * ex) / det
                # damped step: halve until it stays where the distortion is invertible and lowers
                # the residual
                e0 = ex * ex + ey * ey
                t = 1.0
                accepted = False
                nx = x
                ny = y
                for _ in range(MAX_STEP_HALVINGS):
                    nx = x - t * dx
                    ny = y - t * dy
                    nr2 = nx * nx + ny * ny
                    nrad = 1.0 + k1 * nr2 + k2 * nr2 * nr2
                    inside = _inside_safe(nx, ny, nr2, safe_r2, safe_r2_min)
                    if inside and _jacobian_det(nx, ny, nr2, nrad, k1, k2, p1, p2) > 0.0:
                        fx1, fy1 = _distortion_residual(nx, ny, k1, k2, p1, p2, mdx, mdy)
                        if fx1 * fx1 + fy1 * fy1 < e0:
                            accepted = True
                            break
                    t = t * 0.5
                if not accepted:
                    break
                x = nx
                y = ny
        r2 = x * x + y * y
        disc = 1.0 + (1.0 - xi * xi) * r2
        if disc < 0.0 and disc >= -RIM_TOLERANCE:
            disc = 0.0  # rounding at the rim (xi > 1) of a pixel that project() gave
        if not (ok and _inside_safe(x, y, r2, safe_r2, safe_r2_min) and disc >= 0.0):
            bearings[i, 0] = np.nan
            bearings[i, 1] = np.nan
            bearings[i, 2] = np.nan
            continue
        f = (xi + math.sqrt(disc)) / (r2 + 1.0)
        bx = f * x
        by = f * y
        bz = f - xi
        n = math.sqrt(bx * bx + by * by + bz * bz)
        bearings[i, 0] = bx / n
        bearings[i, 1] = by / n
        bearings[i, 2] = bz / n


@njit(cache=True, nogil=True)
def _horner(coeffs, t):
    """Polynomial with coefficients in increasing powers, evaluated at ``t``."""
    acc = 0.0
    for j in range(coeffs.shape[0] - 1, -1, -1):
        acc = acc * t + coeffs[j]
    return acc


@njit(cache=True, nogil=True)
def _ocam_lift(pixels, params, pol, bearings):
    """Scaramuzza lift of ``pixels`` (N, 2) into unit ``bearings`` (N, 3); NaN rows if no ray."""
    cx, cy, c, d, e, r_valid = params[0], params[1], params[2], params[3], params[4], params[5]
    invdet = 1.0 / (c - d * e)
    for i in range(pixels.shape[0]):
        du = pixels[i, 0] - cx  # column offset (OCamCalib's second coordinate)
        dv = pixels[i, 1] - cy  # row offset (OCamCalib's first coordinate)
        xp = invdet * (dv - d * du)
        yp = invdet * (-e * dv + c * du)
        r = math.sqrt(xp * xp + yp * yp)
        if not r <= r_valid:
            bearings[i, 0] = np.nan
            bearings[i, 1] = np.nan
            bearings[i, 2] = np.nan
            continue
        zp = _horner(pol, r)
        n = math.sqrt(xp * xp + yp * yp + zp * zp)
        # OCamCalib frame (row, column, z) -> camera frame (x right, y down, z optical axis)
        bearings[i, 0] = yp / n
        bearings[i, 1] = xp / n
        bearings[i, 2] = -zp / n


@njit(cache=True, nogil=True)
def _ocam_project(points, params, invpol, pixels, valid):
    """Scaramuzza projection of ``points`` (N, 3) into ``pixels`` (N, 2) and ``valid`` (N,)."""
    cx, cy, c, d, e, theta_max = params[0], params[1], params[2], params[3], params[4], params[6]
    for i in range(points.shape[0]):
        xo = points[i, 1]
        yo = points[i, 0]
        zo = -points[i, 2]
        norm = math.sqrt(xo * xo + yo * yo)
        theta = math.atan2(zo, norm)
        if not (theta <= theta_max and math.isfinite(norm) and (norm > 0.0 or zo < 0.0)):
            pixels[i, 0] = np.nan
            pixels[i, 1] = np.nan
            valid[i] = False
            continue
        rho = _horner(invpol, theta)
        if norm > 0.0:
            xr = xo / norm * rho
            yr = yo / norm * rho
        else:
            xr = 0.0
            yr = 0.0
        pixels[i, 0] = xr * e + yr + cx
        pixels[i, 1] = xr * c + yr * d + cy
        valid[i] = True


@njit(cache=True, nogil=True)
def _ds_project(points, params, pixels, valid):
    """Double-sphere projection of ``points`` (N, 3) into ``pixels`` (N, 2) and ``valid`` (N,)."""
    fx, fy, cx, cy, xi, alpha, w2 = (
        params[0],
        params[1],
        params[2],
        params[3],
        params[4],
        params[5],
        params[6],
    )
    for i in range(points.shape[0]):
        x = points[i, 0]
        y = points[i, 1]
        z = points[i, 2]
        d1 = math.sqrt(x * x + y * y + z * z)
        ok = d1 > 0.0 and d1 < np.inf and z > -w2 * d1
        k = xi * d1 + z
        d2 = math.sqrt(x * x + y * y + k * k)
        den = alpha * d2 + (1.0 - alpha) * k
        if not (ok and den > 0.0):
            pixels[i, 0] = np.nan
            pixels[i, 1] = np.nan
            valid[i] = False
            continue
        pixels[i, 0] = fx * (x / den) + cx
        pixels[i, 1] = fy * (y / den) + cy
        valid[i] = True


@njit(cache=True, nogil=True)
def _ds_lift(pixels, params, bearings):
    """Double-sphere lift of ``pixels`` (N, 2) into unit ``bearings`` (N, 3); NaN: no ray."""
    fx, fy, cx, cy, xi, alpha, r2_max = (
        params[0],
        params[1],
        params[2],
        params[3],
        params[4],
        params[5],
        params[7],
    )
    for i in range(pixels.shape[0]):
        mx = (pixels[i, 0] - cx) / fx
        my = (pixels[i, 1] - cy) / fy
        r2 = mx * mx + my * my
        disc = -1.0
        mz = 0.0
        if r2 <= r2_max:
            mz = (1.0 - alpha * alpha * r2) / (
                alpha * math.sqrt(1.0 - (2.0 * alpha - 1.0) * r2) + 1.0 - alpha
            )
            disc = mz * mz + (1.0 - xi * xi) * r2
        if not disc >= 0.0:
            bearings[i, 0] = np.nan
            bearings[i, 1] = np.nan
            bearings[i, 2] = np.nan
            continue
        f = (mz * xi + math.sqrt(disc)) / (mz * mz + r2)
        bx = f * mx
        by = f * my
        bz = f * mz - xi
        n = math.sqrt(bx * bx + by * by + bz * bz)
        bearings[i, 0] = bx / n
        bearings[i, 1] = by / n
        bearings[i, 2] = bz / n


@njit(cache=True, nogil=True)
def _eucm_project(points, params, pixels, valid):
    """EUCM projection of ``points`` (N, 3) into ``pixels`` (N, 2) and ``valid`` (N,)."""
    fx, fy, cx, cy, alpha, beta, w = (
        params[0],
        params[1],
        params[2],
        params[3],
        params[4],
        params[5],
        params[6],
    )
    for i in range(points.shape[0]):
        x = points[i, 0]
        y = points[i, 1]
        z = points[i, 2]
        n = math.sqrt(x * x + y * y + z * z)
        d = math.sqrt(beta * (x * x + y * y) + z * z)
        den = alpha * d + (1.0 - alpha) * z
        if not (n > 0.0 and n < np.inf and z > -w * d and den > 0.0):
            pixels[i, 0] = np.nan
            pixels[i, 1] = np.nan
            valid[i] = False
            continue
        pixels[i, 0] = fx * (x / den) + cx
        pixels[i, 1] = fy * (y / den) + cy
        valid[i] = True


@njit(cache=True, nogil=True)
def _eucm_lift(pixels, params, bearings):
    """EUCM lift of ``pixels`` (N, 2) into unit ``bearings`` (N, 3); NaN: no ray."""
    fx, fy, cx, cy, alpha, beta, r2_max = (
        params[0],
        params[1],
        params[2],
        params[3],
        params[4],
        params[5],
        params[7],
    )
    for i in range(pixels.shape[0]):
        mx = (pixels[i, 0] - cx) / fx
        my = (pixels[i, 1] - cy) / fy
        r2 = mx * mx + my * my
        if not r2 <= r2_max:
            bearings[i, 0] = np.nan
            bearings[i, 1] = np.nan
            bearings[i, 2] = np.nan
            continue
        mz = (1.0 - beta * alpha * alpha * r2) / (
            alpha * math.sqrt(1.0 - (2.0 * alpha - 1.0) * beta * r2) + 1.0 - alpha
        )
        n = math.sqrt(mx * mx + my * my + mz * mz)
        bearings[i, 0] = mx / n
        bearings[i, 1] = my / n
        bearings[i, 2] = mz / n


@njit(cache=True, nogil=True)
def _kb_radius(theta, k1, k2, k3, k4):
    """Kannala-Brandt ``d(theta) = theta (1 + k1 t^2 + k2 t^4 + k3 t^6 + k4 t^8)``."""
    t2 = theta * theta
    return theta * (1.0 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))


@njit(cache=True, nogil=True)
def _kb_project(points, params, pixels, valid):
    """Kannala-Brandt projection of ``points`` (N, 3) into ``pixels`` (N, 2), ``valid`` (N,)."""
    fx, fy, cx, cy = params[0], params[1], params[2], params[3]
    k1, k2, k3, k4, theta_max = params[4], params[5], params[6], params[7], params[8]
    for i in range(points.shape[0]):
        x = points[i, 0]
        y = points[i, 1]
        z = points[i, 2]
        n = math.sqrt(x * x + y * y + z * z)
        r = math.sqrt(x * x + y * y)
        theta = math.atan2(r, z)
        if not (n > 0.0 and n < np.inf and theta < theta_max):
            pixels[i, 0] = np.nan
            pixels[i, 1] = np.nan
            valid[i] = False
            continue
        s = _kb_radius(theta, k1, k2, k3, k4) / r if r > 0.0 else 0.0
        pixels[i, 0] = fx * (s * x) + cx
        pixels[i, 1] = fy * (s * y) + cy
        valid[i] = True


@njit(cache=True, nogil=True)
def _kb_lift(pixels, params, bearings):
    """Kannala-Brandt lift of ``pixels`` (N, 2) into unit ``bearings`` (N, 3); NaN: no ray.

    ``d(theta) = |m|`` is solved by Newton's steps inside a bisection bracket ``[lo, hi]`` of
    ``[0, theta_max]`` (``d`` increases there, so a step leaving the bracket is replaced by its
    midpoint: no divergence near ``theta_max`` where ``d'`` tends to 0).
    """
    fx, fy, cx, cy = params[0], params[1], params[2], params[3]
    k1, k2, k3, k4, theta_max, rd_max = (
        params[4],
        params[5],
        params[6],
        params[7],
        params[8],
        params[9],
    )
    for i in range(pixels.shape[0]):
        mx = (pixels[i, 0] - cx) / fx
        my = (pixels[i, 1] - cy) / fy
        rd = math.sqrt(mx * mx + my * my)
        ok = False
        theta = 0.0
        if rd < rd_max:
            tol = NEWTON_TOLERANCE * (1.0 + rd)
            lo = 0.0
            hi = theta_max
            theta = min(rd, 0.5 * theta_max)
            for it in range(KB_ITERATIONS + 1):
                e = _kb_radius(theta, k1, k2, k3, k4) - rd
                if abs(e) <= tol:
                    ok = True
                    break
                if it == KB_ITERATIONS:
                    break
                if e > 0.0:
                    hi = theta
                elif e < 0.0:
                    lo = theta
                t2 = theta * theta
                dp = 1.0 + t2 * (3.0 * k1 + t2 * (5.0 * k2 + t2 * (7.0 * k3 + t2 * 9.0 * k4)))
                step = theta - e / dp
                theta = step if (step > lo and step < hi) else 0.5 * (lo + hi)
        if not ok:
            bearings[i, 0] = np.nan
            bearings[i, 1] = np.nan
            bearings[i, 2] = np.nan
            continue
        s = math.sin(theta) / rd if rd > 0.0 else 0.0
        bearings[i, 0] = s * mx
        bearings[i, 1] = s * my
        bearings[i, 2] = math.cos(theta)


#: intrinsics of the omni Jacobian's columns, in order (``_omni_project_jacobian``)
OMNI_JACOBIAN_PARAMS = ("fx", "fy", "cx", "cy", "skew", "xi", "k1", "k2", "p1", "p2")


@njit(cache=True, nogil=True)
def _omni_project_jacobian(points, params, pixels, d_intrinsics, d_point, valid):
    """Unified-sphere projection with its analytic Jacobians (no fold or image test).

    ``points`` (N, 3) camera frame; ``params`` the first 10 entries of the omni vector
    (``[fx, fy, cx, cy, skew, xi, k1, k2, p1, p2]``). Writes ``pixels`` (N, 2),
    ``d_intrinsics`` (N, 2, 10) d pixel / d params (the columns of
    :data:`OMNI_JACOBIAN_PARAMS`), ``d_point`` (N, 2, 3) d pixel / d point and ``valid`` (N,):
    False where the point has no projection (``z/|X| + xi <= 0``) or the distortion folds (its
    Jacobian determinant <= 0); those rows are zeros.
    """
    fx, fy, cx, cy, skew, xi = params[0], params[1], params[2], params[3], params[4], params[5]
    k1, k2, p1, p2 = params[6], params[7], params[8], params[9]
    for i in range(points.shape[0]):
        x = points[i, 0]
        y = points[i, 1]
        z = points[i, 2]
        n = math.sqrt(x * x + y * y + z * z)
        den = z + xi * n  # = n (zs + xi)
        for a in range(2):
            pixels[i, a] = 0.0
            for j in range(10):
                d_intrinsics[i, a, j] = 0.0
            for j in range(3):
                d_point[i, a, j] = 0.0
        if not (n > 0.0 and den > 0.0):
            valid[i] = False
            continue
        mx = x / den
        my = y / den
        r2 = mx * mx + my * my
        rad = 1.0 + k1 * r2 + k2 * r2 * r2
        radp = 2.0 * k1 + 4.0 * k2 * r2
        # d md / d m, symmetric
        ja = rad + radp * mx * mx + 2.0 * p1 * my + 6.0 * p2 * mx
        jb = radp * mx * my + 2.0 * p1 * mx + 2.0 * p2 * my
        jc = rad + radp * my * my + 6.0 * p1 * my + 2.0 * p2 * mx
        valid[i] = ja * jc - jb * jb > 0.0
        mdx = mx * rad + 2.0 * p1 * mx * my + p2 * (r2 + 2.0 * mx * mx)
        mdy = my * rad + p1 * (r2 + 2.0 * my * my) + 2.0 * p2 * mx * my
        pixels[i, 0] = fx * mdx + skew * mdy + cx
        pixels[i, 1] = fy * mdy + cy
        # pixel = A md + c with A = [[fx, skew], [0, fy]]
        d_intrinsics[i, 0, 0] = mdx
        d_intrinsics[i, 1, 1] = mdy
        d_intrinsics[i, 0, 2] = 1.0
        d_intrinsics[i, 1, 3] = 1.0
        d_intrinsics[i, 0, 4] = mdy
        # d md / d (k1, k2, p1, p2)
        dk = (mx * r2, my * r2, mx * r2 * r2, my * r2 * r2)
        dp1x, dp1y = 2.0 * mx * my, r2 + 2.0 * my * my
        dp2x, dp2y = r2 + 2.0 * mx * mx, 2.0 * mx * my
        d_intrinsics[i, 0, 6] = fx * dk[0] + skew * dk[1]
        d_intrinsics[i, 1, 6] = fy * dk[1]
        d_intrinsics[i, 0, 7] = fx * dk[2] + skew * dk[3]
        d_intrinsics[i, 1, 7] = fy * dk[3]
        d_intrinsics[i, 0, 8] = fx * dp1x + skew * dp1y
        d_intrinsics[i, 1, 8] = fy * dp1y
        d_intrinsics[i, 0, 9] = fx * dp2x + skew * dp2y
        d_intrinsics[i, 1, 9] = fy * dp2y
        # d pixel / d m = A J
        gux = fx * ja + skew * jb
        guy = fx * jb + skew * jc
        gvx = fy * jb
        gvy = fy * jc
        # d m / d xi = -m n / den
        dmx_xi = -mx * n / den
        dmy_xi = -my * n / den
        d_intrinsics[i, 0, 5] = gux * dmx_xi + guy * dmy_xi
        d_intrinsics[i, 1, 5] = gvx * dmx_xi + gvy * dmy_xi
        # d den / d P = xi P / n + (0, 0, 1); d m / d P = (e_k - m d den / d P) / den
        dd0 = xi * x / n
        dd1 = xi * y / n
        dd2 = xi * z / n + 1.0
        for k in range(3):
            ddk = dd0 if k == 0 else (dd1 if k == 1 else dd2)
            dmx = ((1.0 if k == 0 else 0.0) - mx * ddk) / den
            dmy = ((1.0 if k == 1 else 0.0) - my * ddk) / den
            d_point[i, 0, k] = gux * dmx + guy * dmy
            d_point[i, 1, k] = gvx * dmx + gvy * dmy

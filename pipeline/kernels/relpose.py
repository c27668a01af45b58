"""Numba kernels of relative pose on bearing vectors (RANSAC hypotheses and their scoring).

Conventions (all kernels): ``f1``, ``f2`` are (N, 3) float64 C-contiguous unit bearings of the
same points in camera 1 and camera 2; a motion is ``X2 = R @ X1 + t`` (camera-2 coordinates of a
point from its camera-1 coordinates), so the essential matrix is ``E = [t]x R`` and
``f2 . (E f1) = 0`` for a true match. Residuals are angles (rad, small-angle sines) times a
per-pair weight ``w`` (N,) (the odometry passes pixels per radian at each point, so that
residuals and thresholds are in pixels; a
catadioptric ring's pixel covers 2-3 times more angle at its inner rim than at its outer one):

- essential: the symmetric distance of ``f2`` to the epipolar plane of ``f1`` (and back),
  ``|f2' E f1| (1/|E f1| + 1/|E' f2|) / 2``;
- rotation: ``|f2 x R f1|``, the angle between ``f2`` and the rotated ``f1``.

Randomness: each kernel seeds numba's own generator from ``seed``, so a call is reproducible.
The Python wrappers that check inputs are in :mod:`pipeline.odometry`.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def _mm3(A, B):
    """``A @ B`` of 3x3 matrices (loops: numba's ``@`` needs SciPy's BLAS)."""
    C = np.zeros((3, 3))
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for k in range(3):
                acc += A[i, k] * B[k, j]
            C[i, j] = acc
    return C


@njit(cache=True, nogil=True)
def _mv3(A, v):
    """``A @ v`` of a 3x3 matrix and a 3-vector."""
    out = np.empty(3)
    for i in range(3):
        out[i] = A[i, 0] * v[0] + A[i, 1] * v[1] + A[i, 2] * v[2]
    return out


@njit(cache=True, nogil=True)
def _dot3(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True, nogil=True)
def _skew_times(t, R):
    """``[t]x @ R`` (3, 3)."""
    tx = np.array([[0.0, -t[2], t[1]], [t[2], 0.0, -t[0]], [-t[1], t[0], 0.0]])
    return _mm3(tx, R)


@njit(cache=True, nogil=True)
def _essential_residuals(f1, f2, w, E, out):
    """Symmetric epipolar angle of every pair under ``E`` (3, 3), times ``w``, into ``out``."""
    n = f1.shape[0]
    for i in range(n):
        a0 = E[0, 0] * f1[i, 0] + E[0, 1] * f1[i, 1] + E[0, 2] * f1[i, 2]
        a1 = E[1, 0] * f1[i, 0] + E[1, 1] * f1[i, 1] + E[1, 2] * f1[i, 2]
        a2 = E[2, 0] * f1[i, 0] + E[2, 1] * f1[i, 1] + E[2, 2] * f1[i, 2]
        b0 = E[0, 0] * f2[i, 0] + E[1, 0] * f2[i, 1] + E[2, 0] * f2[i, 2]
        b1 = E[0, 1] * f2[i, 0] + E[1, 1] * f2[i, 1] + E[2, 1] * f2[i, 2]
        b2 = E[0, 2] * f2[i, 0] + E[1, 2] * f2[i, 1] + E[2, 2] * f2[i, 2]
        e = abs(f2[i, 0] * a0 + f2[i, 1] * a1 + f2[i, 2] * a2)
        na = np.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
        nb = np.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
        if na < 1e-12 or nb < 1e-12:
            out[i] = np.inf  # a point on the epipole: its epipolar plane is undefined
        else:
            out[i] = 0.5 * e * (1.0 / na + 1.0 / nb) * w[i]


@njit(cache=True, nogil=True)
def _rotation_residuals(f1, f2, w, R, out):
    """``|f2 x R f1|`` of every pair, times ``w``, into ``out`` (N,)."""
    n = f1.shape[0]
    for i in range(n):
        g0 = R[0, 0] * f1[i, 0] + R[0, 1] * f1[i, 1] + R[0, 2] * f1[i, 2]
        g1 = R[1, 0] * f1[i, 0] + R[1, 1] * f1[i, 1] + R[1, 2] * f1[i, 2]
        g2 = R[2, 0] * f1[i, 0] + R[2, 1] * f1[i, 1] + R[2, 2] * f1[i, 2]
        c0 = f2[i, 1] * g2 - f2[i, 2] * g1
        c1 = f2[i, 2] * g0 - f2[i, 0] * g2
        c2 = f2[i, 0] * g1 - f2[i, 1] * g0
        out[i] = np.sqrt(c0 * c0 + c1 * c1 + c2 * c2) * w[i]


@njit(cache=True, nogil=True)
def _score(res, threshold):
    """Truncated quadratic (MSAC) cost and inlier count of residuals ``res``."""
    cost = 0.0
    count = 0
    t2 = threshold * threshold
    for i in range(res.shape[0]):
        r2 = res[i] * res[i]
        if r2 < t2:
            cost += r2
            count += 1
        else:
            cost += t2
    return cost, count


@njit(cache=True, nogil=True)
def _sample(n, k, idx):
    """``k`` distinct indices in [0, n) into ``idx[:k]``."""
    for j in range(k):
        while True:
            c = np.random.randint(0, n)
            dup = False
            for m in range(j):
                if idx[m] == c:
                    dup = True
                    break
            if not dup:
                idx[j] = c
                break


@njit(cache=True, nogil=True)
def _eight_point(f1, f2, idx, k):
    """Essential matrix of the ``k`` (>= 8) pairs ``idx[:k]``: the linear 8-point solution on
    bearings, projected onto the essential manifold (singular values 1, 1, 0)."""
    M = np.zeros((9, 9))
    row = np.empty(9)
    for r in range(k):
        i = idx[r]
        for a in range(3):
            for b in range(3):
                row[3 * a + b] = f2[i, a] * f1[i, b]
        for p in range(9):
            for q in range(9):
                M[p, q] += row[p] * row[q]
    _, V = _jacobi_eigh(M)
    E = V[:, 0].copy().reshape(3, 3)  # the null vector: smallest eigenvalue of A'A
    return _project_essential(E)


@njit(cache=True, nogil=True)
def _project_essential(E):
    """The nearest essential matrix (singular values 1, 1, 0) to ``E`` (3, 3), from the
    eigenvectors of ``E'E`` (no LAPACK: numba's SVD needs SciPy)."""
    _, V = _jacobi_eigh(_mm3(E.T.copy(), E))
    v1 = V[:, 2].copy()
    v2 = V[:, 1].copy()
    u1 = _mv3(E, v1)
    n1 = np.sqrt(_dot3(u1, u1))
    if n1 < 1e-300:
        return np.zeros((3, 3))
    u1 /= n1
    u2 = _mv3(E, v2)
    u2 -= _dot3(u2, u1) * u1
    n2 = np.sqrt(_dot3(u2, u2))
    if n2 < 1e-300:  # rank 1: complete u2 by any unit vector orthogonal to u1
        u2 = np.array([1.0, 0.0, 0.0]) if abs(u1[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        u2 -= _dot3(u2, u1) * u1
        n2 = np.sqrt(_dot3(u2, u2))
    u2 /= n2
    out = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            out[i, j] = u1[i] * v1[j] + u2[i] * v2[j]
    return out


@njit(cache=True, nogil=True)
def _jacobi_eigh(A):
    """Eigen-decomposition of a small symmetric matrix by cyclic Jacobi rotations.

    Returns ``(w (n,) ascending, V (n, n))`` with ``A = V diag(w) V'`` (columns are the
    eigenvectors). Used instead of ``np.linalg`` because numba's LAPACK bindings need SciPy."""
    n = A.shape[0]
    a = A.copy()
    V = np.eye(n)
    for _sweep in range(60):
        off = 0.0
        for p in range(n):
            for q in range(p + 1, n):
                off += a[p, q] * a[p, q]
        scale = 0.0
        for p in range(n):
            scale += a[p, p] * a[p, p]
        if off <= 1e-30 * (scale + 1e-300):
            break
        for p in range(n - 1):
            for q in range(p + 1, n):
                apq = a[p, q]
                if abs(apq) < 1e-300:
                    continue
                theta = (a[q, q] - a[p, p]) / (2.0 * apq)
                sgn = 1.0 if theta >= 0 else -1.0
                t = sgn / (abs(theta) + np.sqrt(theta * theta + 1.0))
                c = 1.0 / np.sqrt(t * t + 1.0)
                s = t * c
                for k in range(n):
                    akp = a[k, p]
                    akq = a[k, q]
                    a[k, p] = c * akp - s * akq
                    a[k, q] = s * akp + c * akq
                for k in range(n):
                    apk = a[p, k]
                    aqk = a[q, k]
                    a[p, k] = c * apk - s * aqk
                    a[q, k] = s * apk + c * aqk
                for k in range(n):
                    vkp = V[k, p]
                    vkq = V[k, q]
                    V[k, p] = c * vkp - s * vkq
                    V[k, q] = s * vkp + c * vkq
    w = np.empty(n)
    for i in range(n):
        w[i] = a[i, i]
    order = np.argsort(w)
    return w[order], V[:, order].copy()


@njit(cache=True, nogil=True)
def _needed_iterations(count, n, k, confidence, needed):
    """RANSAC's adaptive stop: the samples of ``k`` that find an all-inlier one with
    ``confidence`` when ``count`` of ``n`` are inliers (``needed`` kept when that is unknown)."""
    p_good = (count / n) ** k
    if p_good >= 1.0 - 1e-12:
        return 1
    if p_good > 1e-12:
        return int(np.ceil(np.log(1.0 - confidence) / np.log(1.0 - p_good)))
    return needed


@njit(cache=True, nogil=True)
def _ransac_essential(f1, f2, w, threshold, iterations, confidence, seed):
    """MSAC over 8-point hypotheses. Returns ``(E (3, 3), inlier mask (N,) bool)``.

    ``iterations`` is the cap; the loop stops earlier once ``confidence`` that an all-inlier
    sample was drawn is reached (the standard adaptive count from the best inlier ratio)."""
    np.random.seed(seed)
    n = f1.shape[0]
    idx = np.empty(8, dtype=np.int64)
    res = np.empty(n)
    best_E = np.zeros((3, 3))
    best_cost = np.inf
    needed = iterations
    it = 0
    while it < needed and it < iterations:
        _sample(n, 8, idx)
        E = _eight_point(f1, f2, idx, 8)
        _essential_residuals(f1, f2, w, E, res)
        cost, count = _score(res, threshold)
        if cost < best_cost:
            best_cost = cost
            best_E = E
            needed = _needed_iterations(count, n, 8, confidence, needed)
        it += 1
    _essential_residuals(f1, f2, w, best_E, res)
    return best_E, res < threshold


@njit(cache=True, nogil=True)
def _translation_from_rotation(f1, f2, R, i, j):
    """Unit translation direction of two pairs under a known rotation: ``t`` is orthogonal to
    ``R f1 x f2`` of each pair (the epipolar constraint ``t . (R f1 x f2) = 0``)."""
    m = np.empty((2, 3))
    for r in range(2):
        k = i if r == 0 else j
        g0 = R[0, 0] * f1[k, 0] + R[0, 1] * f1[k, 1] + R[0, 2] * f1[k, 2]
        g1 = R[1, 0] * f1[k, 0] + R[1, 1] * f1[k, 1] + R[1, 2] * f1[k, 2]
        g2 = R[2, 0] * f1[k, 0] + R[2, 1] * f1[k, 1] + R[2, 2] * f1[k, 2]
        m[r, 0] = g1 * f2[k, 2] - g2 * f2[k, 1]
        m[r, 1] = g2 * f2[k, 0] - g0 * f2[k, 2]
        m[r, 2] = g0 * f2[k, 1] - g1 * f2[k, 0]
    t = np.empty(3)
    t[0] = m[0, 1] * m[1, 2] - m[0, 2] * m[1, 1]
    t[1] = m[0, 2] * m[1, 0] - m[0, 0] * m[1, 2]
    t[2] = m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0]
    nt = np.sqrt(t[0] ** 2 + t[1] ** 2 + t[2] ** 2)
    if nt < 1e-15:
        return t, False
    return t / nt, True


@njit(cache=True, nogil=True)
def _ransac_translation(f1, f2, w, R, threshold, iterations, confidence, seed):
    """MSAC over 2-point translation hypotheses with the rotation ``R`` held (the gyro's).
    Returns ``(t (3,) unit, inlier mask (N,) bool)``; the sign of ``t`` is not fixed here."""
    np.random.seed(seed)
    n = f1.shape[0]
    idx = np.empty(2, dtype=np.int64)
    res = np.empty(n)
    E = np.empty((3, 3))
    best_t = np.zeros(3)
    best_cost = np.inf
    needed = iterations
    it = 0
    while it < needed and it < iterations:
        it += 1
        _sample(n, 2, idx)
        t, ok = _translation_from_rotation(f1, f2, R, idx[0], idx[1])
        if not ok:
            continue
        E[:, :] = _skew_times(t, R)
        _essential_residuals(f1, f2, w, E, res)
        cost, count = _score(res, threshold)
        if cost < best_cost:
            best_cost = cost
            best_t = t
            needed = _needed_iterations(count, n, 2, confidence, needed)
    E[:, :] = _skew_times(best_t, R)
    _essential_residuals(f1, f2, w, E, res)
    return best_t, res < threshold


@njit(cache=True, nogil=True)
def _kabsch(f1, f2, idx, k):
    """Rotation ``R`` minimising ``sum |f2 - R f1|^2`` over pairs ``idx[:k]`` (k >= 2), by
    Horn's quaternion method (the top eigenvector of a 4x4 symmetric matrix)."""
    S = np.zeros((3, 3))  # S[a, b] = sum f1_a f2_b
    for r in range(k):
        i = idx[r]
        for a in range(3):
            for b in range(3):
                S[a, b] += f1[i, a] * f2[i, b]
    N = np.empty((4, 4))
    N[0, 0] = S[0, 0] + S[1, 1] + S[2, 2]
    N[0, 1] = S[1, 2] - S[2, 1]
    N[0, 2] = S[2, 0] - S[0, 2]
    N[0, 3] = S[0, 1] - S[1, 0]
    N[1, 1] = S[0, 0] - S[1, 1] - S[2, 2]
    N[1, 2] = S[0, 1] + S[1, 0]
    N[1, 3] = S[2, 0] + S[0, 2]
    N[2, 2] = -S[0, 0] + S[1, 1] - S[2, 2]
    N[2, 3] = S[1, 2] + S[2, 1]
    N[3, 3] = -S[0, 0] - S[1, 1] + S[2, 2]
    for p in range(4):
        for q in range(p):
            N[p, q] = N[q, p]
    _, V = _jacobi_eigh(N)
    w, x, y, z = V[0, 3], V[1, 3], V[2, 3], V[3, 3]
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


@njit(cache=True, nogil=True)
def _ransac_rotation(f1, f2, w, threshold, iterations, confidence, seed):
    """MSAC over 2-point rotation-only hypotheses. Returns ``(R (3, 3), inlier mask (N,))``."""
    np.random.seed(seed)
    n = f1.shape[0]
    idx = np.empty(2, dtype=np.int64)
    res = np.empty(n)
    best_R = np.eye(3)
    best_cost = np.inf
    needed = iterations
    it = 0
    while it < needed and it < iterations:
        it += 1
        _sample(n, 2, idx)
        R = _kabsch(f1, f2, idx, 2)
        _rotation_residuals(f1, f2, w, R, res)
        cost, count = _score(res, threshold)
        if cost < best_cost:
            best_cost = cost
            best_R = R
            needed = _needed_iterations(count, n, 2, confidence, needed)
    _rotation_residuals(f1, f2, w, best_R, res)
    return best_R, res < threshold


@njit(cache=True, nogil=True)
def _cross3(a, b):
    out = np.empty(3)
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]
    return out


@njit(cache=True, nogil=True)
def _tangent_basis(t, B):
    """Fill ``B`` (3, 2) with an orthonormal basis of the plane orthogonal to unit ``t`` (as
    :func:`pipeline.relpose.tangent_basis`)."""
    a = np.zeros(3)
    if abs(t[0]) < 0.9:
        a[0] = 1.0
    else:
        a[1] = 1.0
    b1 = _cross3(t, a)
    nb = np.sqrt(_dot3(b1, b1))
    for i in range(3):
        b1[i] /= nb
    b2 = _cross3(t, b1)
    for i in range(3):
        B[i, 0] = b1[i]
        B[i, 1] = b2[i]


@njit(cache=True, nogil=True)
def _exp_so3(v):
    """Rotation (3, 3) of the rotation vector ``v`` (3,) rad (Rodrigues; as
    :func:`pipeline.geometry.exp_so3`)."""
    th = np.sqrt(_dot3(v, v))
    K = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    K2 = _mm3(K, K)
    if th < 1e-8:
        a, b = 1.0, 0.5
    else:
        a, b = np.sin(th) / th, (1.0 - np.cos(th)) / (th * th)
    R = np.eye(3)
    for i in range(3):
        for j in range(3):
            R[i, j] += a * K[i, j] + b * K2[i, j]
    return R


@njit(cache=True, nogil=True)
def _solve_spd(H, b):
    """``H^-1 b`` of a small symmetric positive definite ``H`` (n, n) (Cholesky)."""
    n = H.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        s = H[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        L[j, j] = np.sqrt(s)
        for i in range(j + 1, n):
            s = H[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    y = np.empty(n)
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * y[k]
        y[i] = s / L[i, i]
    x = np.empty(n)
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]
    return x


@njit(cache=True, nogil=True)
def _refine_essential(f1, f2, w, R0, t0, k, iterations, R, t, info, B):
    """Gauss-Newton on ``(R, t/|t|)`` over pairs ``f1, f2`` (N, 3) with weights ``w`` (N,) and
    Huber weights at ``k`` (the method of :func:`pipeline.relpose.refine_essential`, whose
    wrapper checks the inputs); starts at ``R0`` (3, 3), ``t0`` (3,) unit. Fills ``R`` (3, 3),
    ``t`` (3,), ``info`` (5, 5) (1/residual unit^2) and ``B`` (3, 2), the tangent basis of
    ``t``; returns sigma (residual unit)."""
    n = f1.shape[0]
    R[:, :] = R0
    t[:] = t0
    sigma = k
    info[:, :] = 0.0
    r = np.empty(n)
    J = np.empty(5)
    g = np.empty(3)
    for _ in range(max(1, iterations)):
        _tangent_basis(t, B)
        H = np.zeros((5, 5))
        rhs = np.zeros(5)
        for i in range(n):
            for a in range(3):
                g[a] = R[a, 0] * f1[i, 0] + R[a, 1] * f1[i, 1] + R[a, 2] * f1[i, 2]
            c = _cross3(t, g)
            s = w[i] / max(np.sqrt(_dot3(c, c)), 1e-12)
            ri = (f2[i, 0] * c[0] + f2[i, 1] * c[1] + f2[i, 2] * c[2]) * s
            r[i] = ri
            tg = _dot3(g, t)
            fg = f2[i, 0] * g[0] + f2[i, 1] * g[1] + f2[i, 2] * g[2]
            for a in range(3):
                J[a] = s * (tg * f2[i, a] - fg * t[a])
            gx0 = g[1] * f2[i, 2] - g[2] * f2[i, 1]
            gx1 = g[2] * f2[i, 0] - g[0] * f2[i, 2]
            gx2 = g[0] * f2[i, 1] - g[1] * f2[i, 0]
            for b in range(2):
                J[3 + b] = s * (gx0 * B[0, b] + gx1 * B[1, b] + gx2 * B[2, b])
            ar = abs(ri)
            hw = 1.0 if ar <= k else k / max(ar, 1e-300)
            for a in range(5):
                rhs[a] += hw * J[a] * ri
                for b in range(a, 5):
                    H[a, b] += hw * J[a] * J[b]
        for a in range(5):
            H[a, a] += 1e-12
            for b in range(a):
                H[a, b] = H[b, a]
        dx = _solve_spd(H, rhs)
        for a in range(5):
            dx[a] = -dx[a]
        R[:, :] = _mm3(_exp_so3(dx[:3]), R)
        for a in range(3):
            t[a] += B[a, 0] * dx[3] + B[a, 1] * dx[4]
        nt = np.sqrt(_dot3(t, t))
        for a in range(3):
            t[a] /= nt
        sigma = max(1.4826 * np.median(np.abs(r)), 1e-9)
        for a in range(5):
            for b in range(5):
                info[a, b] = H[a, b] / (sigma * sigma)
        if _dot3(dx[:3], dx[:3]) + dx[3] * dx[3] + dx[4] * dx[4] < 1e-16:
            break
    _tangent_basis(t, B)
    return sigma

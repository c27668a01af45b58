"""Scaramuzza's linear estimate of the OCam model (Scaramuzza, Martinelli, Siegwart, ICVS 2006).

In OCamCalib's frame (x the row offset from the centre, y the column offset, rho = |(x, y)|) a
pixel's ray is ``(x, y, f(rho))``, ``f(rho) = a0 + a2 rho^2 + a3 rho^3 + a4 rho^4`` (``a1 = 0``).
A board point ``(X, Y, 0)`` at pose ``[r1 r2 t]`` lies on the ray: ``ray x (X r1 + Y r2 + t) =
0``. The third row, ``x (r21 X + r22 Y + t2) - y (r11 X + r12 Y + t1) = 0``, does not involve
``f``: per image, the null vector of a linear system gives ``r11 r12 r21 r22 t1 t2`` up to scale,
orthonormality gives ``r31 r32`` and the scale (4 sign choices). The first two rows are then
linear in ``a0 a2 a3 a4`` and each image's ``t3``: one least-squares system over all images,
the sign choice of each image the one with the smallest residual, ``a0 < 0`` (OCamCalib's
sign: the centre's ray is the optical axis) and the board in front (along its rays). The
centre is the mirror ring's, the affine part the identity (``c = 1, d = e = 0``). The inverse
polynomial (``invpol``, rho of the ray's angle) is fitted to the direct one over the image.
No nonlinear refinement follows (the omni model has one: :mod:`.refine`); the RMS reported is
this linear estimate's.
"""

from __future__ import annotations

import math

import numpy as np

from hal.calibration import Calibration, MirrorRing
from pipeline.calibration.result import CameraCalibration

#: degree of the fitted inverse polynomial, and its samples over the radius
INVPOL_DEGREE = 10
INVPOL_SAMPLES = 400


def _ocam_xy(corners: np.ndarray, center) -> np.ndarray:
    """(N, 2) OCamCalib coordinates (row offset, column offset) of pixels ``(u, v)``."""
    return np.stack([corners[:, 1] - center[1], corners[:, 0] - center[0]], axis=1)


def _extrinsic_candidates(board: np.ndarray, xy: np.ndarray) -> list[np.ndarray]:
    """The 4 sign choices of ``[r11 r12 r21 r22 r31 r32 t1 t2]`` of one image."""
    X, Y = board[:, 0], board[:, 1]
    x, y = xy[:, 0], xy[:, 1]
    M = np.stack([-y * X, -y * Y, x * X, x * Y, -y, x], axis=1)
    _, _, vt = np.linalg.svd(M)
    r11, r12, r21, r22, t1, t2 = vt[-1]
    A = r11 * r12 + r21 * r22
    B = r11**2 + r21**2
    C = r12**2 + r22**2
    b = (-(C - B) + math.sqrt((C - B) ** 2 + 4 * A * A)) / 2
    r32s = [math.sqrt(max(b, 0.0))]
    if r32s[0] > 1e-12:
        pairs = [(-A / r32s[0], r32s[0]), (A / r32s[0], -r32s[0])]
    else:
        a = math.sqrt(max(C - B, 0.0))
        pairs = [(a, 0.0), (-a, 0.0)]
    out = []
    for r31, r32 in pairs:
        lam = math.sqrt(B + r31 * r31)
        for sign in (1.0, -1.0):
            out.append(sign * np.array([r11, r12, r21, r22, r31, r32, t1, t2]) / lam)
    return out


def _rows(board, xy, e):
    """Rows (2N, 4 + 1) of the polynomial-and-t3 system of one image and its right side."""
    X, Y = board[:, 0], board[:, 1]
    x, y = xy[:, 0], xy[:, 1]
    r11, r12, r21, r22, r31, r32, t1, t2 = e
    rho = np.hypot(x, y)
    powers = np.stack([np.ones_like(rho), rho**2, rho**3, rho**4], axis=1)
    B = r21 * X + r22 * Y + t2
    D = r11 * X + r12 * Y + t1
    Cz = r31 * X + r32 * Y
    top = np.column_stack([-B[:, None] * powers, y])
    bot = np.column_stack([D[:, None] * powers, -x])
    return np.vstack([top, bot]), np.concatenate([-y * Cz, x * Cz])


def linear_ocam(
    board: np.ndarray, corner_sets: list[np.ndarray], center
) -> tuple[np.ndarray, list]:
    """``(pol (5,), poses)``: Scaramuzza's linear estimate; ``pol`` in increasing powers (a1 = 0),
    poses ``(R, t)`` in OCamCalib's frame.

    Raises
    ------
    ValueError
        No consistent sign choice (``a0 < 0``) for an image.
    """
    chosen = []
    for c in corner_sets:
        xy = _ocam_xy(c, center)
        best = None
        for e in _extrinsic_candidates(board, xy):
            M, rhs = _rows(board, xy, e)
            sol, *_ = np.linalg.lstsq(M, rhs, rcond=None)
            if not sol[0] < 0:
                continue
            # the board in front: its points along their rays, not opposite
            rho = np.hypot(xy[:, 0], xy[:, 1])
            f = sol[0] + sol[1] * rho**2 + sol[2] * rho**3 + sol[3] * rho**4
            r11, r12, r21, r22, r31, r32, t1, t2 = e
            X, Y = board[:, 0], board[:, 1]
            P = np.stack(
                [r11 * X + r12 * Y + t1, r21 * X + r22 * Y + t2, r31 * X + r32 * Y + sol[4]],
                axis=1,
            )
            if np.mean(np.einsum("ij,ij->i", P, np.column_stack([xy, f]))) <= 0:
                continue
            err = float(np.linalg.norm(M @ sol - rhs))
            if best is None or err < best[0]:
                best = (err, e)
        if best is None:
            raise ValueError("calib camera: the OCam linear estimate found no consistent pose")
        chosen.append(best[1])
    blocks, rhs_all = [], []
    n = len(corner_sets)
    for i, (c, e) in enumerate(zip(corner_sets, chosen, strict=True)):
        M, rhs = _rows(board, _ocam_xy(c, center), e)
        full = np.zeros((M.shape[0], 4 + n))
        full[:, :4] = M[:, :4]
        full[:, 4 + i] = M[:, 4]
        blocks.append(full)
        rhs_all.append(rhs)
    sol, *_ = np.linalg.lstsq(np.vstack(blocks), np.concatenate(rhs_all), rcond=None)
    a0, a2, a3, a4 = sol[:4]
    poses = []
    for i, e in enumerate(chosen):
        r11, r12, r21, r22, r31, r32, t1, t2 = e
        r1 = np.array([r11, r21, r31])
        r2 = np.array([r12, r22, r32])
        R = np.column_stack([r1, r2, np.cross(r1, r2)])
        poses.append((R, np.array([t1, t2, sol[4 + i]])))
    return np.array([a0, 0.0, a2, a3, a4]), poses


def inverse_polynomial(pol: np.ndarray, rho_max: float, degree: int = INVPOL_DEGREE) -> np.ndarray:
    """OCamCalib's ``invpol`` (increasing powers of theta, rad -> rho px) of ``pol`` over
    ``0 .. rho_max``: theta = atan2(pol(rho), rho) as the OCam model's projection has it."""
    rho = np.linspace(0.0, rho_max, INVPOL_SAMPLES)
    theta = np.arctan2(np.polynomial.polynomial.polyval(rho, pol), rho)
    return np.polynomial.polynomial.polyfit(theta, rho, degree)


def calibrate_ocam(board, detections, pattern, size, center, ring: MirrorRing | None):
    """The OCam :class:`~.result.CameraCalibration` of the images' corners (linear estimate)."""
    good = [d for d in detections if d.ok]
    pol, poses = linear_ocam(board, [d.corners for d in good], center)
    w, h = size
    rho_max = ring.radius[1] if ring is not None else math.hypot(w, h) / 2
    invpol = inverse_polynomial(pol, rho_max)
    calib = Calibration(
        "ocam",
        (int(w), int(h)),
        (float(center[0]), float(center[1])),
        polynomial=tuple(float(a) for a in pol),
        inverse_polynomial=tuple(float(b) for b in invpol),
        affine=(1.0, 0.0, 0.0),
        mirror=ring,
    )
    model = calib.camera_model()
    # the poses are in OCamCalib's frame (x row, y column, z = -optical axis): to the camera's
    to_cam = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    residuals = {}
    for d, (R, t) in zip(good, poses, strict=True):
        pts = (board @ R.T + t) @ to_cam.T
        pix, _ = model.project(pts, within_image=False)
        residuals[d.name] = pix - d.corners
    lengths = {k: np.linalg.norm(np.nan_to_num(r, nan=1e3), axis=1) for k, r in residuals.items()}
    all_len = np.concatenate(list(lengths.values()))
    return CameraCalibration(
        calibration=calib,
        detections=detections,
        used=[d.name for d in good],
        rms={k: float(np.sqrt(np.mean(v**2))) for k, v in lengths.items()},
        rms_all=float(np.sqrt(np.mean(all_len**2))),
        std={},
        residuals=residuals,
        ring_found=ring is not None,
    )

"""The whole camera calibration: images of a checkerboard -> a :class:`Calibration`.

1. The mirror ring on the images (:func:`hal.mirror_ring.estimate_mirror_ring` on up to
   :data:`RING_IMAGES` of them, the median of those found): the corners' mask, the model's
   starting centre and the calibration's ``[mirror]``.
2. The corners of every image (:func:`.board.find_corners`); failures are listed, not fatal.
3. The initial estimate (:mod:`.mei_init` for omni, :mod:`.scaramuzza` for ocam).
4. The refinement (:func:`.refine.refine_omni`); an image whose RMS is more than
   :data:`OUTLIER_RMS` times the median (and above :data:`OUTLIER_FLOOR_PX`) has misplaced
   corners: it is dropped with its reason and the rest refined again.
5. The terms the corners cannot see (of :data:`OPTIONAL_TERMS`, by Schwarz's criterion) are
   held at zero one at a time and the rest refined again (:func:`fix_unobservable`): on small
   squares focal, xi and k1 trade along a valley the corners cannot resolve.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from hal.calibration import Calibration, MirrorRing
from hal.camera_kernels import OMNI_JACOBIAN_PARAMS
from pipeline.calibration.board import Detection, board_points, find_corners
from pipeline.calibration.mei_init import initial_estimate
from pipeline.calibration.refine import F_SCALE, OmniFit, huber_cost, refine_omni
from pipeline.calibration.result import CameraCalibration
from pipeline.calibration.scaramuzza import calibrate_ocam

#: images the mirror ring is estimated on
RING_IMAGES = 3
#: corners kept this many pixels inside the ring's rims (the rims' blur)
RING_MARGIN_PX = 2.0
#: fewest images with corners a calibration is made from
MIN_IMAGES = 3
#: an image with RMS above this many times the median (and the floor) is dropped
OUTLIER_RMS = 3.0
OUTLIER_FLOOR_PX = 0.5
MODELS = ("omni", "ocam")
#: the starts of xi the refinement is run from (the first is Mei and Rives')
XI_STARTS = (1.0, 1.5, 2.0)
#: the terms held at zero when the data cannot see them: those that trade with the focal and
#: xi (the radial distortion) and the skew (Mei's toolbox holds it by default). The tangential
#: terms stay free: they are not in the valley (std 2-5e-4 on every calibration measured) and
#: holding a real one biases the centre (xi 1.32, p1 0.0006 held: centre 0.56 px off, 0.39 free)
OPTIONAL_TERMS = ("skew", "k1", "k2")


def find_ring(images: list[np.ndarray]) -> MirrorRing | None:
    """The median ring of the first :data:`RING_IMAGES` images where one is found, or None."""
    from hal.mirror_ring import estimate_mirror_ring

    rings = []
    for img in images[:RING_IMAGES]:
        try:
            rings.append(estimate_mirror_ring(img).mirror)
        except ValueError:
            continue
    if not rings:
        return None
    c = np.median([r.center for r in rings], axis=0)
    rad = np.median([r.radius for r in rings], axis=0)
    return MirrorRing((float(c[0]), float(c[1])), (float(rad[0]), float(rad[1])))


def calibrate_camera(
    images: list[tuple[str, np.ndarray]],
    pattern: tuple[int, int],
    square: float,
    *,
    model: str = "omni",
    mirror: MirrorRing | None = None,
) -> CameraCalibration:
    """Calibrate the camera from ``images`` ``[(name, (H, W) uint8), ...]`` of a ``pattern``
    (inner corners) board of ``square`` m squares.

    ``mirror`` (optional) is the ring to use instead of estimating it.

    Raises
    ------
    ValueError
        Fewer than :data:`MIN_IMAGES` images with corners, images of different sizes, an
        unknown model, or a square that is not a positive length.
    """
    if model not in MODELS:
        raise ValueError(f"--model {model}: expected one of {', '.join(MODELS)}")
    if not (square > 0 and math.isfinite(square)):
        raise ValueError(f"--square {square}: expected the squares' side in metres, > 0")
    if not images:
        raise ValueError("calib camera: no images")
    shapes = {img.shape for _, img in images}
    if len(shapes) != 1:
        raise ValueError(f"calib camera: the images have different sizes {sorted(shapes)}")
    h, w = images[0][1].shape
    ring = mirror if mirror is not None else find_ring([img for _, img in images])
    mask = ring.mask((h, w), RING_MARGIN_PX) if ring is not None else None
    # OpenCV's detectors release the GIL: one thread per core
    with ThreadPoolExecutor(max_workers=max(1, min(os.cpu_count() or 1, 4))) as pool:
        detections = list(
            pool.map(lambda item: find_corners(item[1], pattern, mask=mask, name=item[0]), images)
        )
    good = [d for d in detections if d.ok]
    if len(good) < MIN_IMAGES:
        raise ValueError(
            f"calib camera: the {pattern[0]}x{pattern[1]} board was found in {len(good)} of "
            f"{len(images)} images; at least {MIN_IMAGES} are needed"
        )
    board = board_points(pattern, square)
    center = ring.center if ring is not None else ((w - 1) / 2, (h - 1) / 2)
    if model == "ocam":
        return calibrate_ocam(board, detections, pattern, (w, h), center, ring)
    gamma, poses = initial_estimate(board, [d.corners for d in good], pattern, center)
    fit = refine_from_starts(board, [d.corners for d in good], gamma, center, poses)
    med = float(np.median(fit.rms))
    bad = [i for i, r in enumerate(fit.rms) if r > OUTLIER_RMS * med and r > OUTLIER_FLOOR_PX]
    if bad and len(good) - len(bad) >= MIN_IMAGES:
        for i in bad:
            good[i].reason = (
                f"reprojection RMS {fit.rms[i]:.2f} px, {fit.rms[i] / med:.1f}x the median: "
                "corners misplaced"
            )
            good[i].corners = None
        keep = [i for i in range(len(good)) if i not in bad]
        fit = refine_omni(
            board,
            [good[i].corners for i in keep],
            fit.intrinsics,
            [fit.poses[i] for i in keep],
        )
        good = [good[i] for i in keep]
    fit = fix_unobservable(board, [d.corners for d in good], fit)
    return _omni_result(fit, good, detections, (w, h), ring)


def refine_from_starts(board, corner_sets, gamma: float, center, poses) -> OmniFit:
    """The best of :func:`~.refine.refine_omni` from Mei and Rives' start (xi = 1, focal gamma)
    and from the larger xi of :data:`XI_STARTS`: the cost has a local minimum near xi = 1 when
    the truth's xi is well above it and the distortion absorbs the difference (measured: a
    start at xi 1 stuck at RMS 1.7x the truth's with xi 1.32). Each start keeps the centre's
    scale, ``focal / (1 + xi) = gamma / 2``, and the poses of the initial estimate."""
    best = None
    for xi in XI_STARTS:
        f = gamma * (1.0 + xi) / 2.0
        k0 = np.array([f, f, center[0], center[1], 0.0, xi, 0.0, 0.0, 0.0, 0.0])
        fit = refine_omni(board, corner_sets, k0, poses)
        if best is None or fit.rms_all < best.rms_all:
            best = fit
    return best


def _chi2(fit: OmniFit) -> float:
    """Twice the Huber cost of ``fit``'s residuals (the sum of squares for inliers), px^2."""
    lengths = np.linalg.norm(np.stack(fit.residuals), axis=2)
    return 2.0 * huber_cost(lengths, F_SCALE)


def fix_unobservable(board, corner_sets, fit: OmniFit) -> OmniFit:
    """``fit`` refined again with the :data:`OPTIONAL_TERMS` the corners cannot see held at 0,
    by backward elimination on Schwarz's criterion (BIC): each free term is held in turn (the
    rest refined from ``fit``), and the one whose holding raises the cost least is held for
    good while that rise is below ``ln(m)`` (``m`` residuals) in units of the residuals'
    variance. A test on the standard deviations alone (hold a term within 2 std of zero) kept
    a spurious k1 (3.7 std) on the valley's noise. Measured on the 640x480 helmet (truth xi 1,
    no distortion, corners found to 0.4 px): with every term free the focal lands 4.8 % off
    (xi 8.7 %, std of the focal 6.6 px); with the terms held, 0.1 % (xi 0.06 %, 0.45 px)."""
    names = OMNI_JACOBIAN_PARAMS
    m = 2 * sum(len(c) for c in corner_sets)
    # the variance per residual of the full model (its degrees of freedom)
    n_free = len(names) + 6 * len(corner_sets)
    sigma2 = _chi2(fit) / max(m - n_free, 1)
    penalty = math.log(m) * sigma2
    fixed: list[str] = []
    while len(fixed) < len(OPTIONAL_TERMS):
        trials = {}
        for n in OPTIONAL_TERMS:
            if n in fixed:
                continue
            held = (*fixed, n)
            k0 = fit.intrinsics.copy()
            k0[[names.index(h) for h in held]] = 0.0
            trials[n] = refine_omni(board, corner_sets, k0, fit.poses, fixed=held)
        best = min(trials, key=lambda n: _chi2(trials[n]))
        if _chi2(trials[best]) - _chi2(fit) >= penalty:
            break
        fixed.append(best)
        fit = trials[best]
    return fit


def _omni_result(
    fit: OmniFit, good: list[Detection], detections, size, ring: MirrorRing | None
) -> CameraCalibration:
    fx, fy, cx, cy, skew, xi, k1, k2, p1, p2 = (float(v) for v in fit.intrinsics)
    if xi < 0:
        raise ValueError(f"calib camera: the fit gave xi = {xi:.3g} < 0; take more varied views")
    calib = Calibration(
        "omni",
        (int(size[0]), int(size[1])),
        (cx, cy),
        focal=(fx, fy),
        xi=xi,
        distortion=(k1, k2, p1, p2),
        skew=skew,
        mirror=ring,
    )
    calib.check_usable()
    return CameraCalibration(
        calibration=calib,
        detections=detections,
        used=[d.name for d in good],
        rms={d.name: r for d, r in zip(good, fit.rms, strict=True)},
        rms_all=fit.rms_all,
        std={n: float(s) for n, s in zip(OMNI_JACOBIAN_PARAMS, fit.std, strict=True)},
        residuals={d.name: r for d, r in zip(good, fit.residuals, strict=True)},
        poses={d.name: p for d, p in zip(good, fit.poses, strict=True)},
        ring_found=ring is not None,
    )


def model_difference(truth: Calibration, found: Calibration, *, grid: int = 60) -> float:
    """Largest distance (px) between the pixels ``truth`` and ``found`` give the same bearings:
    the bearings of a ``grid`` x ``grid`` lattice of pixels on ``truth``'s mirror ring (the
    whole image without one) projected through ``found``. ``inf`` when ``found`` loses one."""
    w, h = truth.size
    u, v = np.meshgrid(np.linspace(0, w - 1, grid), np.linspace(0, h - 1, grid))
    px = np.stack([u.ravel(), v.ravel()], axis=1)
    if truth.mirror is not None:
        px = px[truth.mirror.contains(px[:, 0], px[:, 1], RING_MARGIN_PX)]
    rays = truth.camera_model().lift(px)
    ok = np.all(np.isfinite(rays), axis=1)
    pix, valid = found.camera_model().project(rays[ok], within_image=False)
    if not valid.all():
        return math.inf
    return float(np.max(np.linalg.norm(pix - px[ok], axis=1)))

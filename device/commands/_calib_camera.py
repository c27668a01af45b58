"""``omnihelm calib camera``: the mirror camera's calibration from images of a checkerboard.

::

    omnihelm calib camera IMAGES... --board COLSxROWS --square METRES [--model omni|ocam]
        [--out calibration.toml] [--plots DIR] [--json]

``COLSxROWS`` counts the board's inner corners (OpenCV's pattern size). Writes the calibration
(with its ``[mirror]`` ring) as the product's TOML, prints the RMS per image, the parameters'
standard deviations and the images where no board was found (with the reason); ``--plots DIR``
draws ``reprojection.png`` (every corner's error as an arrow, scaled) and ``coverage.png``
(where the image has corners, where it needs more views).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from device.commands._common import print_json

#: arrows of the reprojection picture: this many pixels per pixel of error
ARROW_SCALE = 20.0
#: the coverage picture counts corners within this share of the ring's width
COVERAGE_RADIUS = 0.08


def _read(paths: list[str]) -> list[tuple[str, np.ndarray]]:
    import cv2

    out = []
    for p in paths:
        if not Path(p).is_file():
            raise ValueError(f"calib camera: {p}: no such image file")
        img = cv2.imread(p, cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise ValueError(f"calib camera: {p}: not an image OpenCV reads (png, jpg, ...)")
        out.append((p, img))
    return out


def draw_reprojection(result, images: dict[str, np.ndarray], scale: float = ARROW_SCALE):
    """(H, W, 3) uint8: the first used image, dimmed, with every used corner's reprojection
    error as an arrow from the detection, ``scale`` px per px of error, coloured by image."""
    import cv2

    base = images[result.used[0]]
    canvas = cv2.cvtColor((base // 2).astype(np.uint8), cv2.COLOR_GRAY2BGR)
    n = len(result.used)
    for i, name in enumerate(result.used):
        det = next(d for d in result.detections if d.name == name)
        hue = int(180 * i / max(n, 1))
        color = cv2.cvtColor(np.uint8([[[hue, 255, 255]]]), cv2.COLOR_HSV2BGR)[0, 0].tolist()
        for p, r in zip(det.corners, result.residuals[name], strict=True):
            a = (int(round(p[0])), int(round(p[1])))
            b = (int(round(p[0] + scale * r[0])), int(round(p[1] + scale * r[1])))
            cv2.arrowedLine(canvas, a, b, color, 1, cv2.LINE_AA, tipLength=0.3)
    cv2.putText(
        canvas,
        f"reprojection errors x{scale:g}; RMS {result.rms_all:.3f} px",
        (8, 20),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.5,
        (255, 255, 255),
        1,
        cv2.LINE_AA,
    )
    return canvas


def coverage_map(result, shape: tuple[int, int]) -> np.ndarray:
    """(H, W) float32: corners used per disc of :data:`COVERAGE_RADIUS` of the ring's width
    (of the image's shorter side without a ring) round each pixel."""
    import cv2

    h, w = shape
    ring = result.calibration.mirror
    width = (ring.radius[1] - ring.radius[0]) if ring is not None else min(h, w) / 2
    rad = max(int(round(COVERAGE_RADIUS * width)), 2)
    hits = np.zeros((h, w), np.float32)
    for d in result.detections:
        if d.name in result.rms:
            iu = np.clip(np.rint(d.corners[:, 0]).astype(int), 0, w - 1)
            iv = np.clip(np.rint(d.corners[:, 1]).astype(int), 0, h - 1)
            np.add.at(hits, (iv, iu), 1.0)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * rad + 1, 2 * rad + 1))
    return cv2.filter2D(hits, -1, kernel.astype(np.float32), borderType=cv2.BORDER_CONSTANT)


def draw_coverage(result, images: dict[str, np.ndarray]) -> np.ndarray:
    """(H, W, 3) uint8: the corners' density over the image (dark: no corner near; needs views),
    the ring's rims in white and every corner as a dot."""
    import cv2

    base = images[result.used[0]]
    h, w = base.shape
    cov = coverage_map(result, (h, w))
    level = np.clip(255 * cov / max(float(cov.max()), 1.0), 0, 255).astype(np.uint8)
    heat = cv2.applyColorMap(level, cv2.COLORMAP_VIRIDIS)
    empty = cov < 0.5  # no corner within the disc (filter2D leaves rounding dust)
    heat[empty] = (base[empty] // 3)[:, None]
    ring = result.calibration.mirror
    if ring is not None:
        c = (int(round(ring.center[0])), int(round(ring.center[1])))
        for r in ring.radius:
            cv2.circle(heat, c, int(round(r)), (255, 255, 255), 1, cv2.LINE_AA)
        inside = ring.mask((h, w), RING_MARGIN)
        share = float(np.count_nonzero(~empty[inside])) / max(int(inside.sum()), 1)
    else:
        share = float(np.count_nonzero(~empty)) / cov.size
    for d in result.detections:
        if d.name in result.rms:
            for p in d.corners:
                cv2.circle(heat, (int(round(p[0])), int(round(p[1]))), 1, (0, 0, 255), -1)
    cv2.putText(
        heat,
        f"{100 * share:.0f}% of the ring near a corner (dark: add views there)",
        (8, 20),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.5,
        (255, 255, 255),
        1,
        cv2.LINE_AA,
    )
    return heat


#: the coverage share is measured this many pixels inside the ring's rims
RING_MARGIN = 2.0


def _cmd_camera(args: argparse.Namespace) -> int:
    import cv2

    from hal.calibration import save_calibration
    from pipeline.calibration.board import parse_pattern
    from pipeline.calibration.camera import calibrate_camera

    pattern = parse_pattern(args.board)
    if not (args.square > 0 and math.isfinite(args.square)):
        raise ValueError(f"--square {args.square}: expected the squares' side in metres, > 0")
    if args.plots is not None and not Path(args.plots).is_dir():
        raise ValueError(f"--plots {args.plots}: no such folder")
    images = _read(args.images)
    result = calibrate_camera(images, pattern, args.square, model=args.model)
    if args.out:
        save_calibration(result.calibration, args.out)
    plots = {}
    if args.plots is not None:
        by_name = dict(images)
        for name, draw in (("reprojection", draw_reprojection), ("coverage", draw_coverage)):
            path = Path(args.plots) / f"{name}.png"
            cv2.imwrite(str(path), draw(result, by_name))
            plots[name] = str(path)
    doc = {
        "calibration": result.calibration.to_dict(),
        "rms_px": round(result.rms_all, 4),
        "rms_per_image_px": {k: round(v, 4) for k, v in result.rms.items()},
        "std": {k: float(f"{v:.4g}") for k, v in result.std.items()},
        # the terms held at 0 because the corners do not need them (their std is then 0)
        "held": [k for k, v in result.std.items() if v == 0.0],
        "failed": {d.name: d.reason for d in result.failed},
        "mirror_found": result.ring_found,
        "written": args.out,
        "plots": plots,
    }
    if args.json:
        print_json(doc)
        return 0
    c = result.calibration
    print(
        f"{c.model} camera {c.size[0]}x{c.size[1]} px from {len(result.used)} of "
        f"{len(images)} images, RMS {result.rms_all:.3f} px"
    )
    values = dict(zip(result.std, _values(c), strict=False))
    for key, sd in result.std.items():
        spread = f"+- {sd:.3g}" if sd > 0 else "held: the corners do not need it"
        print(f"  {key:<5} {values.get(key, float('nan')):12.6g}  {spread}")
    if c.mirror is not None:
        (mx, my), (r0, r1) = c.mirror.center, c.mirror.radius
        print(f"  mirror center [{mx:.2f}, {my:.2f}] radius [{r0:.2f}, {r1:.2f}]")
    else:
        print("  mirror        not found on the images (no [mirror]; see calib ring)")
    for name, rms in result.rms.items():
        print(f"  {rms:7.3f} px  {name}")
    for d in result.failed:
        print(f"  skipped  {d.name}: {d.reason}")
    if args.out:
        print(f"wrote {args.out}")
    for path in plots.values():
        print(f"wrote {path}")
    return 0


def _values(c) -> list[float]:
    """The omni parameters in the order of the standard deviations (``fx ... p2``)."""
    if c.model != "omni":
        return []
    return [*c.focal, *c.center, c.skew, c.xi, *c.distortion]


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``calib camera`` to ``omnihelm calib``'s subcommands ``sub``."""
    p = sub.add_parser(
        "camera",
        help="calibrate the camera from checkerboard images",
        description="Fit the camera model (unified omni with radial-tangential distortion, or "
        "OCam) to images of a checkerboard held round the helmet; write it with its mirror ring.",
    )
    p.add_argument("images", metavar="IMAGES", nargs="+", help="images of the board")
    p.add_argument("--board", required=True, metavar="COLSxROWS", help="inner corners, e.g. 8x6")
    p.add_argument(
        "--square", required=True, type=float, metavar="METRES", help="side of a square, m"
    )
    p.add_argument("--model", choices=("omni", "ocam"), default="omni", help="default omni")
    p.add_argument("--out", metavar="FILE.toml", help="write the calibration (product's TOML)")
    p.add_argument("--plots", metavar="DIR", help="write reprojection.png and coverage.png")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_camera)

"""``omnihelm match``: match the interest points of two images (seed 000's MI/CC matcher).

    omnihelm match IMG1 IMG2 [--calib FILE] [--measure mi|cc] [--no-proximity] [--points N]
                   [--detector gaussian|box] [--overlay OUT.png] [--json]

``--json`` prints ``{"points1": [[u, v], ...], "points2": [[u, v], ...], "matches": [[i, j], ...]}``
(indices into the two point lists). ``--calib`` gives the image size to check and, when it has a
mirror ring, the ring the points must lie in. ``--overlay`` draws frame 1 with its points (red),
frame 2's points (blue) and a green segment from each matched point to its match.
``--detector``: the Gaussian Harris points with their thresholds (the default, as the matching
experiment), or the box 7x7 Harris with the library's default thresholds (as the odometry).
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from device.commands._common import check_image_out, print_json


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "match",
        description="Harris points in both images, matched by MI or CC with the proximity "
        "criterion, the reverse check and the second chance (seed 000).",
    )
    p.add_argument("image1", metavar="IMG1", help="first image (any format OpenCV reads)")
    p.add_argument("image2", metavar="IMG2", help="second image, the same size")
    p.add_argument("--calib", metavar="FILE", help="calibration of the images (size, mirror ring)")
    p.add_argument("--measure", choices=("mi", "cc"), default="mi", help="similarity (default mi)")
    p.add_argument(
        "--no-proximity", action="store_true", help="plain similarity, without MI/sqrt(d)"
    )
    p.add_argument("--points", type=int, metavar="N", help="interest points per image (300)")
    p.add_argument(
        "--detector",
        choices=("gaussian", "box"),
        default="gaussian",
        help="Harris structure tensor weighted by a Gaussian (default) or summed over a 7x7 box",
    )
    p.add_argument("--overlay", metavar="OUT.png", help="draw the matches into this image")
    p.add_argument("--json", action="store_true", help="print the points and matches as JSON")
    p.set_defaults(func=run)


def _draw(path: str, img1: np.ndarray, p1, p2, pairs) -> None:
    import cv2

    out = cv2.cvtColor(img1, cv2.COLOR_GRAY2BGR)
    for i, j in pairs:
        a = (int(p1[i, 0]), int(p1[i, 1]))
        b = (int(p2[j, 0]), int(p2[j, 1]))
        cv2.line(out, a, b, (0, 200, 0), 1, cv2.LINE_AA)
    for u, v in p2:
        cv2.circle(out, (int(u), int(v)), 2, (255, 80, 0), 1, cv2.LINE_AA)
    for u, v in p1:
        cv2.circle(out, (int(u), int(v)), 2, (0, 0, 255), 1, cv2.LINE_AA)
    ok = False
    try:
        ok = cv2.imwrite(path, out)
    except cv2.error:
        ok = False
    if not ok:
        raise ValueError(f"--overlay {path}: cannot write the image (expected a writable .png)")


def run(args: argparse.Namespace) -> int:
    from hal.mirror_ring import read_gray
    from pipeline.features import HarrisConfig, detect
    from pipeline.matching import BOX_THRESHOLD, MatchConfig, Matcher

    check_image_out(args.overlay)
    if args.points is not None and args.points < 1:
        raise ValueError(f"--points {args.points}: expected a positive number")
    for path in (args.image1, args.image2):
        if not os.path.isfile(path):  # before OpenCV, which would log its own warning
            raise ValueError(f"{path}: no such file (expected an image)")
    img1 = read_gray(args.image1)
    img2 = read_gray(args.image2)
    if img1.shape != img2.shape:
        raise ValueError(
            f"{args.image2}: {img2.shape[1]}x{img2.shape[0]}, expected the size of "
            f"{os.path.basename(args.image1)} ({img1.shape[1]}x{img1.shape[0]})"
        )
    mask = None
    if args.calib:
        from hal.calibration import load_calibration

        calib = load_calibration(args.calib, size=(img1.shape[1], img1.shape[0]))
        if tuple(calib.size) != (img1.shape[1], img1.shape[0]):
            raise ValueError(
                f"{args.calib}: a calibration of {calib.size[0]}x{calib.size[1]} images, expected "
                f"{img1.shape[1]}x{img1.shape[0]} (convert it with omnihelm calib convert --crop)"
            )
        from pipeline.frontend import CameraTables

        mask = CameraTables.from_calibration(calib).mask  # the odometry's interest points
    harris = HarrisConfig(integration=args.detector)
    if args.points is not None:
        harris = HarrisConfig(max_points=args.points, integration=args.detector)
    p1 = detect(img1, mask, harris)
    p2 = detect(img2, mask, harris)
    threshold = BOX_THRESHOLD[args.measure] if args.detector == "box" else None
    matcher = Matcher(
        MatchConfig(measure=args.measure, proximity=not args.no_proximity, threshold=threshold)
    )
    result = matcher.match(img1, p1, img2, p2)
    if args.overlay:
        _draw(args.overlay, img1, p1, p2, result.pairs)
    if args.json:
        print_json(
            {
                "points1": p1.tolist(),
                "points2": p2.tolist(),
                "matches": result.pairs.tolist(),
            }
        )
    else:
        second = int(result.second_chance.sum())
        print(
            f"{len(p1)} and {len(p2)} points, {len(result.pairs)} matches "
            f"({second} by the second chance), {args.measure.upper()}"
            f"{'' if args.no_proximity else ' with proximity'}"
        )
    return 0

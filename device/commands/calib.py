"""``omnihelm calib``: inspect, convert and use camera calibrations; find the mirror ring.

Subcommands::

    omnihelm calib show FILE [--json]                    the calibration, with the TOML's keys
    omnihelm calib convert IN OUT [--to FORMAT]          any supported format -> toml (default),
                                                         kalibr, opencv or ocamcalib
    omnihelm calib lift FILE --pixel U V [...] [--json]  pixels -> unit bearings (null: no ray)
    omnihelm calib project FILE --point X Y Z [...]      points -> pixels (null: not seen)
    omnihelm calib ring IMAGE [--calib FILE] [--json]    mirror ring (and confidence) from the image
    omnihelm calib bench [--json]                        median timings of lift/project
    omnihelm calib camera IMAGES... --board CxR --square M   calibrate from checkerboard images
    omnihelm calib imu SESSION --calib FILE [--out FILE]  camera-IMU rotation, time offset
    omnihelm calib check SESSION --calib FILE [--json]   lines, gyro-vision agreement, ring
    omnihelm calib mask SESSION --calib FILE [--out FILE] the rig's self-occlusion mask

Every command that reads a calibration takes ``--size W H`` (for files without an image size),
``--camera NAME`` (Kalibr camchain), ``--crop X0 Y0 W H`` and ``--scale F`` (the calibration of a
crop, then of a resized image: applied in that order).
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any

import numpy as np

from device.commands import _calib_camera, _calib_check, _calib_imu, _calib_mask
from device.commands._common import print_json

#: calibration used by ``calib bench`` when no file is given: the example of issue 2 (1280x1024)
BENCH_DEFAULT = {
    "size": (1280, 1024),
    "xi": 1.3217,
    "focal": (346.85, 346.78),
    "center": (644.54, 520.33),
    "distortion": (0.0731, 0.0754, 0.0006, -0.0010),
}


def _add_calib_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "file", metavar="FILE", help="calibration file (TOML, OpenCV, Kalibr, OCamCalib)"
    )
    p.add_argument(
        "--size", nargs=2, type=int, metavar=("W", "H"), help="image size if the file has none"
    )
    p.add_argument("--camera", metavar="NAME", help="camera of a Kalibr camchain (default: cam0)")
    p.add_argument(
        "--crop",
        nargs=4,
        type=int,
        metavar=("X0", "Y0", "W", "H"),
        help="give the calibration of image[Y0:Y0+H, X0:X0+W] (negative X0/Y0: un-crop)",
    )
    p.add_argument("--scale", type=float, metavar="F", help="then of the image resized by F")


def _load(args: argparse.Namespace):
    from hal.calibration import load_calibration

    calib = load_calibration(
        args.file, size=tuple(args.size) if args.size else None, camera=args.camera
    )
    if args.crop:
        calib = calib.cropped(*args.crop)
    if args.scale is not None:
        calib = calib.scaled(args.scale)
    return calib


def _fmt(values: Any) -> str:
    if values is None:
        return "-"
    if isinstance(values, list | tuple):
        return "[" + ", ".join(f"{v:.6g}" if isinstance(v, float) else str(v) for v in values) + "]"
    return f"{values:.6g}" if isinstance(values, float) else str(values)


def _rig_share(calib) -> float:
    """Share of the mirror ring's pixels its rig mask hides."""
    w, h = calib.size
    ring = calib.mirror.without_rig_mask().mask((h, w))
    return float((ring & ~calib.mirror.rig_scene(calib.size)).sum()) / max(int(ring.sum()), 1)


def _floor_in_view(calib, camera_height: float) -> list[str]:
    """The lines of ``calib show`` that say what the camera sees of the room: the band of
    elevations its lines see at every azimuth (upright), and from how far away a wall's floor
    boundary is in view at ``camera_height`` (m): a wall at distance ``d`` meets the floor at
    ``-atan(h / d)`` below the horizon, so nearer walls than ``h / tan(-lowest)`` show only their
    ceiling line, or nothing, to the layout (docs/layout.md, "The real Mei mirror")."""
    import math

    from pipeline.lines import BearingTable
    from pipeline.lis import field_of_view

    try:
        lo, hi = field_of_view(BearingTable.from_calibration(calib))
    except ValueError as exc:
        return [f"  field of view       none ({exc})"]
    seen = "" if calib.mirror is not None else " (no mirror ring: every pixel with a ray)"
    out = [f"  field of view       {lo:+.1f}..{hi:+.1f} deg of elevation at every azimuth{seen}"]
    if lo >= 0.0:
        floor = "not in view (the camera sees no elevation below the horizon at every azimuth)"
    else:
        floor = (
            f"in view from {camera_height / math.tan(math.radians(-lo)):.2f} m away at a camera "
            f"height of {camera_height:g} m (nearer walls: no floor boundary for the layout)"
        )
    return out + [f"  floor               {floor}"]


def _cmd_show(args: argparse.Namespace) -> int:
    calib = _load(args)
    doc = calib.to_dict()
    if args.json:
        print_json(doc)
        return 0
    print(f"{args.file}: {doc['model']} camera, {doc['size'][0]}x{doc['size'][1]} px")
    for key, value in doc.items():
        if key in ("model", "size", "mirror", "imu") or value is None:
            continue
        print(f"  {key:<19} {_fmt(value)}")
    mirror = doc["mirror"]
    if mirror is None:
        print("  mirror              none (estimate it: omnihelm calib ring IMAGE)")
    else:
        print(f"  mirror center       {_fmt(mirror['center'])}")
        print(f"  mirror radius       {_fmt(mirror['radius'])}")
        if "rig_mask" in mirror:
            share = _rig_share(calib)
            print(f"  mirror rig_mask     {mirror['rig_mask']} ({share:.2%} of the ring)")
    imu = doc["imu"]
    if imu is None:
        print("  imu                 none (no camera-IMU extrinsics)")
    else:
        print(f"  imu rotation        {_fmt(imu['rotation'])}  (v_cam = R v_imu + t)")
        print(f"  imu translation     {_fmt(imu['translation'])} m")
    for line in _floor_in_view(calib, args.camera_height):
        print(line)
    return 0


def _cmd_convert(args: argparse.Namespace) -> int:
    from hal.calibration import MirrorRing, format_for_path, save_calibration

    fmt = args.to or format_for_path(args.out)
    calib = _load(args)
    if args.mirror:
        cx, cy, r_min, r_max = args.mirror
        calib = calib.with_mirror(MirrorRing((cx, cy), (r_min, r_max)))
    dropped = save_calibration(calib, args.out, fmt)
    if args.json:
        print_json(
            {
                "written": str(args.out),
                "format": fmt,
                "not_written": dropped,
                "calibration": calib.to_dict(),
            }
        )
    else:
        print(f"wrote {args.out} ({fmt}: {calib.model}, {calib.size[0]}x{calib.size[1]} px)")
        for part in dropped:
            print(f"  not written: {part} (the {fmt} format has no place for it)")
    return 0


def _rows_or_none(rows: np.ndarray) -> list[list[float] | None]:
    return [None if not np.all(np.isfinite(r)) else [float(x) for x in r] for r in rows]


def _cmd_lift(args: argparse.Namespace) -> int:
    model = _load(args).camera_model()
    pixels = np.array(args.pixel, dtype=np.float64).reshape(-1, 2)
    bearings = _rows_or_none(model.lift(pixels))
    if args.json:
        print_json({"bearings": bearings})
        return 0
    for (u, v), b in zip(pixels, bearings, strict=True):
        text = "no ray" if b is None else "[{:+.9f}, {:+.9f}, {:+.9f}]".format(*b)
        print(f"pixel ({u:g}, {v:g}) -> {text}")
    return 0


def _cmd_project(args: argparse.Namespace) -> int:
    model = _load(args).camera_model()
    points = np.array(args.point, dtype=np.float64).reshape(-1, 3)
    pixels, _ = model.project(points, within_image=not args.beyond_image)
    out = _rows_or_none(pixels)
    if args.json:
        print_json({"pixels": out})
        return 0
    for p, px in zip(points, out, strict=True):
        text = "not seen" if px is None else f"({px[0]:.6f}, {px[1]:.6f})"
        print(f"point ({p[0]:g}, {p[1]:g}, {p[2]:g}) -> {text}")
    return 0


def _cmd_ring(args: argparse.Namespace) -> int:
    from hal.calibration import load_calibration
    from hal.mirror_ring import estimate_mirror_ring, read_gray

    image = read_gray(args.image)
    if args.crop:
        x0, y0, w, h = args.crop
        height, width = image.shape
        if min(x0, y0) < 0 or min(w, h) <= 0 or x0 + w > width or y0 + h > height:
            raise ValueError(f"{args.image}: --crop {args.crop} does not fit in {width}x{height}")
        image = np.ascontiguousarray(image[y0 : y0 + h, x0 : x0 + w])
    prior = None
    if args.calib:  # the calibration of the image as given (after --crop): its principal point
        size = (image.shape[1], image.shape[0])
        calib = load_calibration(args.calib, size=size)
        if tuple(calib.size) != size:
            raise ValueError(
                f"{args.calib}: calibration is for {calib.size[0]}x{calib.size[1]}, "
                f"the image is {size[0]}x{size[1]} (expected the same crop)"
            )
        prior = calib.center
    try:
        est = estimate_mirror_ring(image, prior=prior)
    except ValueError as exc:  # the estimator does not know the file: name it
        raise ValueError(f"{args.image}: {exc}") from None
    if args.json:
        print_json(est.to_dict())
        return 0
    (cx, cy), (r0, r1) = est.center, est.radius
    print(
        f"{args.image}: mirror centre ({cx:.1f}, {cy:.1f}) px, radius {r0:.1f} .. {r1:.1f} px, "
        f"confidence {est.confidence:.2f} ({est.visible:.0%} of the circle in the image)"
    )
    return 0


def _median_seconds(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _cmd_bench(args: argparse.Namespace) -> int:
    from hal.camera_model import OmniModel

    if args.repeat < 1:
        raise ValueError(f"--repeat must be >= 1, got {args.repeat}")
    if args.file:
        model = _load(args).camera_model()
    else:
        model = OmniModel(**BENCH_DEFAULT)
    w, h = model.size
    v, u = np.mgrid[0:h, 0:w]
    pixels = np.stack([u.ravel(), v.ravel()], axis=1).astype(np.float64)
    bearings = model.lift(pixels, backend="numba")  # also compiles (or loads) the kernels
    points = np.where(np.isfinite(bearings), bearings, 0.0)
    model.project(points, backend="numba")
    results = {"model": type(model).__name__, "size": [w, h], "rows": int(pixels.shape[0])}
    for backend in ("numpy", "numba"):
        results[f"lift_{backend}_s"] = _median_seconds(
            lambda b=backend: model.lift(pixels, backend=b), args.repeat
        )
        results[f"project_{backend}_s"] = _median_seconds(
            lambda b=backend: model.project(points, backend=b), args.repeat
        )
    results["repeat"] = args.repeat
    if args.json:
        print_json(results)
        return 0
    print(f"{results['model']} {w}x{h} ({results['rows']} pixels), median of {args.repeat}:")
    for key in ("lift_numpy_s", "lift_numba_s", "project_numpy_s", "project_numba_s"):
        print(f"  {key[:-2]:<16} {results[key] * 1e3:9.1f} ms")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``omnihelm calib`` and its subcommands."""
    parser = subparsers.add_parser(
        "calib",
        description=__doc__.split("\n\n")[0],
    )
    sub = parser.add_subparsers(dest="calib_command", metavar="SUBCOMMAND", required=True)

    p = sub.add_parser(
        "show",
        help="print a calibration (TOML keys)",
        description="Print a calibration file with the keys of the product's TOML format.",
    )
    _add_calib_options(p)
    p.add_argument(
        "--camera-height",
        type=float,
        default=1.75,
        metavar="M",
        help="the camera's height above the floor, m, for the floor's nearest distance in view "
        "(default 1.75: [pipeline] camera_height's)",
    )
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_show)

    p = sub.add_parser(
        "convert",
        help="convert a calibration (TOML, Kalibr, OpenCV, OCamCalib)",
        description="Read any supported calibration and write it as the product's TOML, a "
        "Kalibr camchain, OpenCV omnidir FileStorage or OCamCalib calib_results.txt (read back "
        "equal); a model the format cannot hold is refused (exit 2).",
    )
    _add_calib_options(p)
    p.add_argument("out", metavar="OUT", help="file to write")
    p.add_argument(
        "--to",
        choices=("toml", "kalibr", "opencv", "ocamcalib"),
        help="format (default from OUT's suffix: .txt ocamcalib, .xml opencv, .yaml must be "
        "named, else toml)",
    )
    p.add_argument(
        "--mirror",
        nargs=4,
        type=float,
        metavar=("CX", "CY", "RMIN", "RMAX"),
        help="set the mirror ring (e.g. from 'calib ring')",
    )
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_convert)

    p = sub.add_parser(
        "lift",
        help="pixels -> unit bearings",
        description="Lift pixels (u = column, v = row) to unit bearings in the "
        "camera frame; null where a pixel has no ray.",
    )
    _add_calib_options(p)
    p.add_argument(
        "--pixel",
        nargs=2,
        type=float,
        action="append",
        required=True,
        metavar=("U", "V"),
        help="a pixel (repeatable)",
    )
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_lift)

    p = sub.add_parser(
        "project",
        help="camera-frame points -> pixels",
        description="Project camera-frame points (x right, y down, z optical axis) "
        "to pixels; null where the point is outside the field of view or image.",
    )
    _add_calib_options(p)
    p.add_argument(
        "--point",
        nargs=3,
        type=float,
        action="append",
        required=True,
        metavar=("X", "Y", "Z"),
        help="a point (repeatable)",
    )
    p.add_argument(
        "--beyond-image", action="store_true", help="also give pixels that fall outside the image"
    )
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_project)

    p = sub.add_parser(
        "ring",
        help="estimate the mirror ring from an image",
        description="Estimate the useful ring of a catadioptric image (centre, "
        "r_min, r_max) from the image alone, with a confidence; refuse an image "
        "without a mirror (exit 2).",
    )
    p.add_argument("image", metavar="IMAGE", help="catadioptric image (any format OpenCV reads)")
    p.add_argument(
        "--crop",
        nargs=4,
        type=int,
        metavar=("X0", "Y0", "W", "H"),
        help="use image[Y0:Y0+H, X0:X0+W] (the image the calibration is for)",
    )
    p.add_argument(
        "--calib",
        metavar="FILE",
        help="calibration of that image: its principal point is the centre's prior",
    )
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_ring)

    p = sub.add_parser(
        "bench",
        help="benchmark lift/project (median timings)",
        description="Time lift and project of every pixel of an image, numpy and "
        "numba, and print the medians. Default model: the issue's 1280x1024 example.",
    )
    p.add_argument("file", metavar="FILE", nargs="?", help="calibration (default: built-in)")
    p.add_argument("--size", nargs=2, type=int, metavar=("W", "H"), help="image size if needed")
    p.add_argument("--camera", metavar="NAME", help="camera of a Kalibr camchain")
    p.add_argument("--crop", nargs=4, type=int, metavar=("X0", "Y0", "W", "H"), help="crop")
    p.add_argument("--scale", type=float, metavar="F", help="resize factor")
    p.add_argument("--repeat", type=int, default=5, help="timed runs (default 5)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_bench)

    _calib_camera.register(sub)
    _calib_imu.register(sub)
    _calib_check.register(sub)
    _calib_mask.register(sub)

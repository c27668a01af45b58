"""Render-time benchmark and realism check of the simulator: ``python -m tools.sim_bench``.

Renders frames along a building's route (helmet height, camera axis world-down) and prints the
median and 90th percentile wall time per frame as JSON. Runs on one core: numba threading is
pinned to 1 by :func:`main` before numba is imported (the kernels are serial anyway); importing
this module for its statistics changes nothing.

Options: ``--camera omni|pinhole``, ``--size WxH``, ``--frames N`` (>= 30), ``--building SEED``,
``--noise SIGMA``, ``--lines`` (also time the GT line extraction).

``--realism --real IMG --real-calib FILE [--real-crop ROWS,COLS] [--real-ring CX,CY,R0,R1]``
instead compares the look of omni frames with a real catadioptric image (:func:`realism_stats`
on both, inside the mirror ring; the real image is resampled so its ring has the simulated
ring's outer radius, the same pixels per degree) and prints both, and their ratios, as JSON.
The calibration gives the ring (its ``mirror``); ``--real-crop`` is the crop the calibration
applies to, numpy-style (``:,300:1600``: all rows, columns 300 to 1600); ``--real-ring`` gives
the ring when the calibration has none. ``--save DIR`` also writes the simulated frames and the
resampled real image there as PNG, to look at.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

#: the statistics of :func:`realism_stats`, in the order they are printed
REALISM_KEYS = (
    "spread_5_95",
    "grad_median",
    "grad_p90",
    "local_std_median",
    "flat_fraction",
    "saturated_fraction",
)


def parse_crop(text: str) -> tuple[slice, slice]:
    """``"R0:R1,C0:C1"`` (numpy-style, ends optional) -> (row slice, column slice).

    Raises
    ------
    ValueError
        Not two comma-separated ``start:stop`` ranges of integers.
    """
    parts = text.split(",")
    if len(parts) != 2:
        raise ValueError(f"--real-crop must be ROWS,COLS like ':,300:1600', got {text!r}")
    out = []
    for part in parts:
        ends = part.split(":")
        if len(ends) != 2:
            raise ValueError(f"--real-crop must be ROWS,COLS like ':,300:1600', got {text!r}")
        try:
            lo, hi = (int(e) if e.strip() else None for e in ends)
        except ValueError:
            raise ValueError(f"--real-crop must hold integers, got {text!r}") from None
        out.append(slice(lo, hi))
    return out[0], out[1]


def ring_mask(
    shape: tuple[int, int], center: tuple[float, float], radius: tuple[float, float]
) -> np.ndarray:
    """Pixels well inside a mirror ring: (H, W) bool.

    The inner 8 % and the outer 5 % of the ring width are left out (the edge of the camera's own
    reflection and the mirror's rim are not scene), and so are 4 px along the image border (a real
    ring is often cut by the sensor's edge; the Sobel and window filters need whole neighbours).
    """
    h, w = shape
    r0, r1 = float(radius[0]), float(radius[1])
    width = r1 - r0
    vv, uu = np.mgrid[0:h, 0:w]
    rr = np.hypot(uu - center[0], vv - center[1])
    mask = (rr > r0 + 0.08 * width) & (rr < r1 - 0.05 * width)
    mask[:4] = mask[-4:] = False
    mask[:, :4] = mask[:, -4:] = False
    return mask


def realism_stats(
    image: np.ndarray, center: tuple[float, float], radius: tuple[float, float]
) -> dict[str, float]:
    """Simple look statistics of a catadioptric frame inside its mirror ring.

    Parameters
    ----------
    image : (H, W) uint8
        Grayscale frame.
    center : (cx, cy) px
    radius : (r_min, r_max) px
        The mirror ring.

    Returns
    -------
    dict
        ``spread_5_95``: 95th minus 5th percentile of the gray levels (global contrast, levels);
        ``grad_median``, ``grad_p90``: median and 90th percentile of the 3x3 Sobel gradient
        magnitude (levels per px, the Sobel's factor 8 not divided out): fine texture and edges;
        ``local_std_median``: median standard deviation in 9x9 windows (local contrast, levels);
        ``flat_fraction``: share of pixels whose 9x9 window has a std below 2 levels (large
        uniform areas, which no real sensor produces); ``saturated_fraction``: share of pixels
        at 250 or above (lamps, windows, sky clipped by the sensor).
    """
    if image.ndim != 2 or image.dtype != np.uint8:
        raise ValueError(f"image must be (H, W) uint8, got {image.shape} {image.dtype}")
    import cv2

    mask = ring_mask(image.shape, center, radius)
    if not mask.any():
        raise ValueError("the mirror ring has no pixel inside the image")
    f = image.astype(np.float32)
    gx = cv2.Sobel(f, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(f, cv2.CV_32F, 0, 1, ksize=3)
    mag = np.hypot(gx, gy)[mask]
    m1 = cv2.blur(f, (9, 9))
    m2 = cv2.blur(f * f, (9, 9))
    lstd = np.sqrt(np.maximum(m2 - m1 * m1, 0.0))[mask]
    p5, p95 = np.percentile(image[mask], (5, 95))
    return {
        "spread_5_95": float(p95 - p5),
        "grad_median": float(np.median(mag)),
        "grad_p90": float(np.percentile(mag, 90)),
        "local_std_median": float(np.median(lstd)),
        "flat_fraction": float(np.mean(lstd < 2.0)),
        "saturated_fraction": float(np.mean(image[mask] >= 250)),
    }


def _needs_size(path: str) -> bool:
    """A plain K/D/xi YAML stores no image size: the crop's size is given to the reader."""
    text = Path(path).read_text(errors="replace") if Path(path).is_file() else ""
    return path.endswith((".yaml", ".yml")) and "image_width" not in text


def real_reference(
    image_path: str,
    calib_path: str,
    r_max: float,
    *,
    crop: tuple[slice, slice] = (slice(None), slice(None)),
    ring: tuple[float, float, float, float] | None = None,
) -> tuple[np.ndarray, tuple[float, float], tuple[float, float]]:
    """A real catadioptric image, cropped to what its calibration describes and resampled so
    its mirror ring's outer radius is ``r_max`` px: ``(image (H, W) uint8, center, (r0, r1))``.

    ``ring`` ``(cx, cy, r0, r1)`` (px of the crop) replaces the calibration's ring, or gives it
    when the calibration has none.

    Raises
    ------
    OSError
        The image cannot be read.
    ValueError
        The crop is empty, no ring is known, or the calibration does not fit the crop.
    hal.errors.CalibrationError
        The calibration cannot be read.
    """
    import cv2

    from hal.calibration import load_calibration

    full = cv2.imread(str(image_path), cv2.IMREAD_GRAYSCALE)
    if full is None:
        raise OSError(f"{image_path}: cannot read the real image (not an image file?)")
    img = np.ascontiguousarray(full[crop])
    if img.size == 0:
        raise ValueError(f"{image_path}: the crop leaves no pixel of its {full.shape} image")
    h, w = img.shape
    calib = load_calibration(calib_path, size=(w, h) if _needs_size(calib_path) else None)
    if tuple(calib.size) != (w, h):
        raise ValueError(
            f"{calib_path}: calibrated for {calib.size[0]}x{calib.size[1]}, the (cropped) image "
            f"is {w}x{h}: give the crop it applies to with --real-crop"
        )
    if ring is None:
        if calib.mirror is None:
            raise ValueError(f"{calib_path}: no mirror ring in the calibration: give --real-ring")
        ring = (*calib.mirror.center, *calib.mirror.radius)
    cx, cy, r0, r1 = (float(v) for v in ring)
    s = float(r_max) / r1
    small = cv2.resize(img, (round(w * s), round(h * s)), interpolation=cv2.INTER_AREA)
    # pixel centres: x_small = (x + 0.5) * s - 0.5
    center = ((cx + 0.5) * s - 0.5, (cy + 0.5) * s - 0.5)
    return small, center, (r0 * s, r1 * s)


def realism_report(
    real: tuple[np.ndarray, tuple[float, float], tuple[float, float]] | None = None,
    *,
    real_args: dict | None = None,
    building_seed: int = 1,
    frames: int = 12,
    size=(640, 480),
    save: str | None = None,
) -> dict:
    """:func:`realism_stats` of a real image and the median over ``frames`` omni frames along a
    building's route (visit 0, no extra noise), and their ratios (sim / real).

    ``real_args`` are the arguments of :func:`real_reference` but ``r_max`` (the simulated
    ring's outer radius is used).
    """
    from sim.generate import generate_building
    from sim.render import Renderer
    from sim.session import default_calibration

    calib = default_calibration("omni", size)
    ring = calib.mirror
    if real is None:
        real = real_reference(r_max=ring.radius[1], **(real_args or {}))
    building = generate_building(building_seed)
    renderer = Renderer(building, calib)
    poses = route_poses(building, frames, "omni")

    def median_stats(sensor_noise: bool) -> dict[str, float]:
        per = []
        for k, (R, t) in enumerate(poses):
            img = renderer.render(R, t, lines=False, sensor_noise=sensor_noise).image
            if save is not None and sensor_noise:
                import cv2

                cv2.imwrite(os.path.join(save, f"sim_{k:03d}.png"), img)
            per.append(realism_stats(img, ring.center, ring.radius))
        return {k: float(np.median([p[k] for p in per])) for k in REALISM_KEYS}

    if save is not None:
        import cv2

        Path(save).mkdir(parents=True, exist_ok=True)
        cv2.imwrite(os.path.join(save, "real.png"), real[0])
    sim = median_stats(True)
    quiet = median_stats(False)
    real_stats = realism_stats(*real)
    return {
        "building": building_seed,
        "frames": frames,
        "real": {k: round(v, 4) for k, v in real_stats.items()},
        "sim_median": {k: round(v, 4) for k, v in sim.items()},
        "ratio_sim_real": {k: round(sim[k] / max(real_stats[k], 1e-9), 3) for k in REALISM_KEYS},
        # the same frames without the sensor's shot and read noise: what the scene alone gives
        "sim_median_no_sensor_noise": {k: round(v, 4) for k, v in quiet.items()},
    }


def route_poses(building, n: int, camera: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` camera poses spread along the building's route (yaw turning as it goes); the omni
    camera's axis points world-down, the pinhole camera looks horizontally."""
    from sim.routes import plan_route

    route = plan_route(building, 0)
    pts = np.array([w.position for w in route])
    idx = np.linspace(0, len(pts) - 1, n).astype(int)
    out = []
    for k, i in enumerate(idx):
        yaw = 0.7 * k
        c, s = np.cos(yaw), np.sin(yaw)
        if camera == "omni":  # camera z world-down, x along the yaw direction
            R = np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])
        else:  # camera z along the yaw direction, y world-down
            R = np.array([[s, 0.0, c], [-c, 0.0, s], [0.0, -1.0, 0.0]])
        out.append((R, pts[i] + np.array([0.0, 0.0, 1.75])))
    return out


def _ring_arg(text: str) -> tuple[float, float, float, float]:
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != 4 or not all(np.isfinite(vals)) or not 0 <= vals[2] < vals[3]:
        raise argparse.ArgumentTypeError(f"expected CX,CY,R0,R1 with 0 <= R0 < R1, got {text!r}")
    return vals  # type: ignore[return-value]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.sim_bench", description=__doc__)
    ap.add_argument("--camera", default="omni", choices=("omni", "pinhole"))
    ap.add_argument("--size", default="640x480")
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--building", type=int, default=1)
    ap.add_argument("--noise", type=float, default=0.0)
    ap.add_argument("--lines", action="store_true")
    ap.add_argument("--no-people", action="store_true", help="render the building empty")
    ap.add_argument("--aa-samples", type=int, default=None, help="rays per edge pixel (1: off)")
    ap.add_argument("--realism", action="store_true", help="compare the look with a real image")
    ap.add_argument("--real", metavar="IMG", help="real catadioptric image of --realism")
    ap.add_argument("--real-calib", metavar="FILE", help="its calibration (gives the ring)")
    ap.add_argument("--real-crop", metavar="ROWS,COLS", help="crop the calibration applies to")
    ap.add_argument("--real-ring", type=_ring_arg, metavar="CX,CY,R0,R1", help="ring, px")
    ap.add_argument("--save", metavar="DIR", help="--realism: write the frames as PNG here")
    a = ap.parse_args(argv)
    if "numba" not in sys.modules:  # numba reads it when first imported, and at each compile:
        # set later (a test calling main) it makes the next compile refuse the thread pool
        # numba already launched ("Cannot set NUMBA_NUM_THREADS to a different value")
        os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    try:
        w, h = (int(v) for v in a.size.lower().split("x"))
    except ValueError:
        ap.error(f"--size must be WxH, got {a.size!r}")
    if a.realism:
        if not a.real or not a.real_calib:
            ap.error("--realism needs --real IMG and --real-calib FILE")
        from hal.errors import CalibrationError

        try:
            crop = parse_crop(a.real_crop) if a.real_crop else (slice(None), slice(None))
            real_args = {
                "image_path": a.real,
                "calib_path": a.real_calib,
                "crop": crop,
                "ring": a.real_ring,
            }
            report = realism_report(
                real_args=real_args,
                building_seed=a.building,
                frames=max(a.frames, 1),
                size=(w, h),
                save=a.save,
            )
        except (OSError, ValueError, CalibrationError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        print(json.dumps(report))
        return 0
    if a.frames < 30:
        ap.error("--frames must be >= 30 for a meaningful median")

    from sim.generate import generate_building
    from sim.render import Renderer
    from sim.session import default_calibration

    t0 = time.perf_counter()
    building = generate_building(a.building)
    t_gen = time.perf_counter() - t0
    from sim.render import LookConfig

    look = LookConfig() if a.aa_samples is None else LookConfig(aa_samples=a.aa_samples)
    renderer = Renderer(
        building, default_calibration(a.camera, (w, h)), people=not a.no_people, look=look
    )
    poses = route_poses(building, a.frames, a.camera)
    rng = np.random.default_rng(0)
    renderer.render(*poses[0], lines=a.lines)  # compile / load the kernels
    times = []
    for k, (R, t) in enumerate(poses):
        t0 = time.perf_counter()
        # 0.5 s between frames: the walkers move
        renderer.render(R, t, noise_sigma=a.noise, rng=rng, lines=a.lines, time_s=0.5 * k)
        times.append(time.perf_counter() - t0)
    ms = np.array(times) * 1e3
    print(
        json.dumps(
            {
                "camera": a.camera,
                "size": [w, h],
                "frames": a.frames,
                "building": a.building,
                "noise": a.noise,
                "lines": a.lines,
                "people": not a.no_people,
                "aa_samples": look.aa_samples,
                "traced_pixels": int(renderer._pix.size),
                "median_ms": round(float(np.median(ms)), 2),
                "p90_ms": round(float(np.percentile(ms, 90)), 2),
                "min_ms": round(float(ms.min()), 2),
                "generate_s": round(t_gen, 3),
                "numba_threads": os.environ.get("NUMBA_NUM_THREADS"),
            }
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())

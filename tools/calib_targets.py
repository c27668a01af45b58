"""The targets of ``omnihelm calib camera`` on simulated boards: ``python -m tools.calib_targets
[--images 20] [--calibrations NAME ...] [--seed 0]``.

For each calibration (:data:`CALIBRATIONS`: the helmet's 640x480, the real mirror of
``shared/data/catadioptric/outdoor_mei.yaml`` on its 1230x1000 crop, a distorted 1280x1024) it
renders ``--images`` views of an 8x6 board (:mod:`sim.checkerboard`), calibrates from the images
alone (:func:`pipeline.calibration.camera.calibrate_camera`, timed) and prints one JSON line: the
focal's and xi's relative errors (%), the centre's error (px), the largest distance between the
true and the found model's pixels of the same bearings over the ring (px,
:func:`~pipeline.calibration.camera.model_difference`), the fit's RMS and the true model's on the
same detected corners (its poses refined, its intrinsics held), their ratio.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from hal.calibration import Calibration, MirrorRing
from hal.camera_kernels import OMNI_JACOBIAN_PARAMS
from pipeline.calibration.board import board_points
from pipeline.calibration.camera import calibrate_camera, model_difference
from pipeline.calibration.refine import refine_omni
from sim.checkerboard import Board, board_views

CALIBRATIONS = ("helmet-640", "mei-1230", "distorted-1280")
#: the board: inner corners and square side (m), per calibration
BOARDS = {
    "helmet-640": Board(8, 6, 0.06),
    "mei-1230": Board(8, 6, 0.05),
    "distorted-1280": Board(8, 6, 0.05),
}
SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"


def distorted_1280() -> Calibration:
    """xi 1.32 with radial-tangential distortion, 1280x1024 (``calib bench``'s example), its
    ring from 50 to 110 degrees off the axis."""
    calib = Calibration(
        "omni",
        (1280, 1024),
        (644.54, 520.33),
        focal=(346.85, 346.78),
        xi=1.3217,
        distortion=(0.0731, 0.0754, 0.0006, -0.0010),
    )
    model = calib.camera_model()
    rays = np.array(
        [[math.sin(math.radians(a)), 0.0, math.cos(math.radians(a))] for a in (50, 110)]
    )
    pix, _ = model.project(rays, within_image=False)
    r = np.abs(pix[:, 0] - calib.center[0])
    return calib.with_mirror(MirrorRing(calib.center, (float(r[0]), float(min(r[1], 480.0)))))


def calibration(name: str, data_dir: Path) -> Calibration:
    """The true calibration called ``name``."""
    if name == "helmet-640":
        from sim.session import default_calibration

        return default_calibration("omni")
    if name == "mei-1230":
        from pipeline.eval.real_data import mei_calibration

        return mei_calibration(data_dir)
    if name == "distorted-1280":
        return distorted_1280()
    raise ValueError(f"--calibrations {name}: expected some of {', '.join(CALIBRATIONS)}")


def measure(name: str, truth: Calibration, n: int, seed: int) -> dict:
    """Render, calibrate and compare (the JSON row of ``name``)."""
    board = BOARDS[name]
    views = board_views(truth, board, n, seed=seed, noise_sigma=2.0)
    images = [(f"{name}-{i:02d}", v.image) for i, v in enumerate(views)]
    t0 = time.perf_counter()
    res = calibrate_camera(images, (board.cols, board.rows), board.square)
    seconds = time.perf_counter() - t0
    found = res.calibration
    pattern = (board.cols, board.rows)
    corners = [next(d.corners for d in res.detections if d.name == nm) for nm in res.used]
    k_true = np.array([*truth.focal, *truth.center, truth.skew, truth.xi, *truth.distortion])
    # the true model on the same corners: its poses fitted, its intrinsics held
    poses = [res.poses[nm] for nm in res.used]
    true_fit = refine_omni(
        board_points(pattern, board.square), corners, k_true, poses, fixed=OMNI_JACOBIAN_PARAMS
    )
    return {
        "calibration": name,
        "size": list(truth.size),
        "images": n,
        "used": len(res.used),
        "focal_err_pct": round(
            100 * max(abs(a / b - 1) for a, b in zip(found.focal, truth.focal, strict=True)), 3
        ),
        "center_err_px": round(float(np.hypot(*np.subtract(found.center, truth.center))), 3),
        "xi_err_pct": round(100 * abs(found.xi / truth.xi - 1), 3),
        "bearing_px": round(model_difference(truth, found), 4),
        "rms_px": round(res.rms_all, 4),
        "rms_true_px": round(true_fit.rms_all, 4),
        "rms_ratio": round(res.rms_all / true_fit.rms_all, 4),
        "ring_found": res.ring_found,
        "seconds": round(seconds, 2),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.calib_targets", description=__doc__)
    ap.add_argument("--images", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--calibrations", nargs="+", default=list(CALIBRATIONS))
    ap.add_argument("--data", type=Path, default=SHARED, help="shared/data (the real mirror)")
    a = ap.parse_args(argv)
    for name in a.calibrations:
        print(json.dumps(measure(name, calibration(name, a.data), a.images, a.seed)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

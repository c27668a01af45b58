"""A rig mask against the simulator's truth: ``python -m tools.rig_mask_iou MASK.png
[--building SEED] [--size WxH] [--json]`` (a development script, not part of the library).

The truth is the simulator's range map on the ring (``sim.render``: the rig's parts carry their
own distance, ``LookConfig.rod_range`` for the support rod, ``helmet_range`` for the visor; a pixel
is the part's where its antialiased coverage passes one half). Printed: the IoU of the mask's rig
pixels with the whole rig, with the rod alone (the mask's pixels nearer the rod than the visor),
with the visor alone, over the ring and over the lines' valid ring (inside the rim margins), and
the share of the truth the mask covers. The mask is made without the truth (``omnihelm calib
mask`` on a simulated walk's frames); this script is where the two meet.
"""

from __future__ import annotations

import argparse
import json

import cv2
import numpy as np


def _iou(a: np.ndarray, b: np.ndarray) -> float | None:
    union = int((a | b).sum())
    return None if union == 0 else round(float((a & b).sum()) / union, 3)


def measure(mask_path: str, building: int = 5, size: tuple[int, int] = (1024, 768)) -> dict:
    """The figures of the module doc for one mask file and the simulated helmet of ``size``."""
    from hal.calibration.rig_mask import read_rig_mask
    from sim.render import LookConfig
    from sim.session import SimOptions, get_session

    s = get_session(SimOptions(building=building, walk="route", frames=2, size=size))
    view = s.view()
    rng = view.render(0, lines=False).range
    look = LookConfig()
    mirror = view.calibration.mirror
    h, w = rng.shape
    ring = mirror.mask((h, w))
    margin = max(3.0, 0.02 * mirror.radius[1])
    inner = mirror.mask((h, w), margin)
    rod = ring & np.isclose(rng, look.rod_range, atol=1e-4)
    visor = ring & np.isclose(rng, look.helmet_range, atol=1e-4)
    found = ring & ~read_rig_mask(mask_path, (w, h))
    # the mask's pixels nearer the rod's truth than the visor's
    d_rod = cv2.distanceTransform((~rod).astype(np.uint8), cv2.DIST_L2, 5)
    d_visor = cv2.distanceTransform((~visor).astype(np.uint8), cv2.DIST_L2, 5)
    found_rod = found & (d_rod <= d_visor)
    found_visor = found & ~found_rod
    truth = rod | visor
    return {
        "mask": mask_path,
        "size": list(size),
        "ring_share": {
            "mask": round(float(found.sum()) / ring.sum(), 5),
            "truth": round(float(truth.sum()) / ring.sum(), 5),
        },
        "iou": {
            "rig": _iou(found, truth),
            "rod": _iou(found_rod, rod),
            "visor": _iou(found_visor, visor),
            "rig_inside_rim_margins": _iou(found & inner, truth & inner),
        },
        "truth_covered": round(float((found & truth).sum()) / max(int(truth.sum()), 1), 4),
    }


def main(argv: list[str] | None = None) -> int:
    from sim.session import parse_size

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("mask", help="rig mask PNG (omnihelm calib mask)")
    p.add_argument("--building", type=int, default=5, help="building of the frame (5)")
    p.add_argument("--size", default="1024x768", help="WIDTHxHEIGHT of the mask (1024x768)")
    p.add_argument("--json", action="store_true", help="print JSON")
    args = p.parse_args(argv)
    out = measure(args.mask, args.building, parse_size(args.size))
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for k, v in out.items():
            print(f"{k}: {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

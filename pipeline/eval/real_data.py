"""The shared real data the evals read: where it is, and the real Mei mirror's calibration.

Its own module so that the evals that use it (:mod:`pipeline.eval.real`,
:mod:`pipeline.eval.place_cameras`) take it without importing each other.
"""

from __future__ import annotations

import os
from pathlib import Path

#: the real mirror's calibration and image (``catadioptric/`` of the shared data) and the crop
#: the calibration is for (x, y, w, h: rows from 80, columns 310..1540: 1230x1000)
MEI_CALIBRATION = "catadioptric/outdoor_mei.yaml"
MEI_IMAGE = "catadioptric/outdoor_catadioptric_1920x1080.jpg"
MEI_CROP = (310, 80, 1230, 1000)


def default_data_dir() -> Path:
    """``$OMNIHELM_SHARED/data``, else ``shared/data`` beside the project's folder."""
    env = os.environ.get("OMNIHELM_SHARED")
    if env:
        return Path(env) / "data"
    return Path(__file__).resolve().parents[2].parent / "shared" / "data"


def mei_calibration(data_dir: Path):
    """The real mirror's calibration (``outdoor_mei.yaml`` on its crop) with the mirror ring
    measured on its real image."""
    from hal.calibration import load_calibration
    from hal.mirror_ring import estimate_mirror_ring, read_gray

    x0, y0, w, h = MEI_CROP
    calib = load_calibration(Path(data_dir) / MEI_CALIBRATION, size=(w, h))
    image = read_gray(Path(data_dir) / MEI_IMAGE)[y0 : y0 + h, x0 : x0 + w]
    ring = estimate_mirror_ring(image, prior=calib.center)
    return calib.with_mirror(ring.mirror)

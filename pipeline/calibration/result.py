"""What a camera calibration found (:class:`CameraCalibration`): the result of both fits,
:func:`pipeline.calibration.camera.calibrate_camera` (omni) and
:func:`pipeline.calibration.scaramuzza.calibrate_ocam` (OCam's linear estimate)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hal.calibration import Calibration
from pipeline.calibration.board import Detection


@dataclass
class CameraCalibration:
    """What :func:`calibrate_camera` found.

    Attributes
    ----------
    calibration : Calibration
        The model, with its ``[mirror]`` ring when one was found.
    detections : list of Detection
        Every image's corners or reason (the refinement's rejections included).
    used : list of str
        Names of the images the model was fitted to, in order.
    rms : dict of str -> float
        RMS reprojection error per used image, px.
    rms_all : float
        Over every corner used, px.
    std : dict of str -> float
        Standard deviations of the fitted parameters (omni: ``fx fy cx cy skew xi k1 k2 p1 p2``).
    residuals : dict of str -> (N, 2) float64
        Projection minus detection per used image, px.
    poses : dict of str -> (R (3, 3), t (3,))
        The board's pose per used image (``p_cam = R p_board + t``, m).
    ring_found : bool
        Whether the mirror ring was found on the images.
    """

    calibration: Calibration
    detections: list[Detection]
    used: list[str]
    rms: dict[str, float]
    rms_all: float
    std: dict[str, float]
    residuals: dict[str, np.ndarray] = field(repr=False)
    poses: dict[str, tuple[np.ndarray, np.ndarray]] = field(repr=False, default_factory=dict)
    ring_found: bool = True

    @property
    def failed(self) -> list[Detection]:
        """The images not used, with their reasons."""
        return [d for d in self.detections if not d.ok]

"""The camera-IMU extrinsics stored in a Luxonis OAK board's EEPROM calibration (DepthAI's
``CalibrationHandler``, from ``device.readCalibration()``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from hal.calibration.types import ImuExtrinsics
from hal.errors import CalibrationError


def imu_extrinsics_from_depthai(calibration: Any, socket: Any) -> ImuExtrinsics:
    """The IMU extrinsics of a DepthAI board's camera ``socket`` from its ``CalibrationHandler``
    (``device.readCalibration()``).

    DepthAI's ``getImuToCameraExtrinsics(socket)`` is the 4x4 transform of IMU coordinates into
    the camera's (the layout of ``getCameraExtrinsics(src, dst)``), translation in CENTIMETRES;
    an SDK without it has ``getCameraToImuExtrinsics(socket)``, the inverse.

    Raises
    ------
    CalibrationError
        The board has no IMU-camera link in its calibration (the SDK's RuntimeError), or the
        stored matrix is not a rigid transform.
    """
    try:
        if hasattr(calibration, "getImuToCameraExtrinsics"):
            M = np.array(calibration.getImuToCameraExtrinsics(socket, False), dtype=np.float64)
        else:
            M = np.linalg.inv(np.array(calibration.getCameraToImuExtrinsics(socket, False), float))
    except (RuntimeError, ValueError, np.linalg.LinAlgError) as exc:
        raise CalibrationError(f"DepthAI calibration: no IMU-to-camera extrinsics: {exc}") from None
    if M.shape != (4, 4):
        raise CalibrationError(f"DepthAI calibration: IMU extrinsics of shape {M.shape}, not 4x4")
    M[:3, 3] *= 0.01  # cm -> m
    try:
        return ImuExtrinsics.from_matrix(M)
    except CalibrationError as exc:
        text = str(exc).replace("calibration:", "DepthAI calibration:", 1)
        raise CalibrationError(text) from None

"""Base class of camera backends."""

from __future__ import annotations

from hal.device import Device
from hal.types import Frame


class Camera(Device[Frame]):
    """A source of grayscale ``uint8`` frames; ``read`` returns a :class:`hal.types.Frame`.

    Attributes
    ----------
    calibration
        The source's calibration (``hal.calibration.Calibration``) when it knows one, else None.
    imu_extrinsics
        Camera-IMU extrinsics the source itself knows (``hal.calibration.ImuExtrinsics``: a
        DepthAI board's stored calibration), else None. A calibration's own ``imu`` takes
        precedence; ``calibration.with_imu(camera.imu_extrinsics)`` fills one that has none.
    """

    calibration = None
    imu_extrinsics = None

"""Inertial measurement units, chosen by URI.

URI format::

    i2c:///dev/i2c-1?address=0x68&rate=200&gyro_range=500&accel_range=4&dlpf=42
    depthai-imu:[//MXID]?rate=200
    file:///path/to/session.mcap | file:///path/to/imu.csv
    sim:?building=SEED&walk=route

Axis frames (each backend's samples are in its sensor's own frame; the calibration's ``[imu]``
table, :attr:`hal.calibration.Calibration.imu`, turns them into the camera's):

- ``i2c:`` MPU-6050 family: the chip's axes (x, y as marked on the package, z out of its top);
- ``depthai-imu:``: DepthAI's IMU frame of the board (the chip's axes with the raw streams);
- ``file:`` CSV: the table's, as recorded; sessions: as recorded;
- ``sim:``: the simulated helmet, x forward, y left, z up.
"""

from __future__ import annotations

from hal.imu.base import Imu
from hal.uri import DeviceUri, load_backend

BACKENDS: dict[str, tuple[str, str]] = {
    "i2c": ("hal.imu.mpu6050", "Mpu6050Imu"),
    "depthai-imu": ("hal.imu.depthai", "DepthAIImu"),
    "file": ("hal.imu.file", "FileImu"),
    "sim": ("hal.imu.sim", "SimImu"),
}


def open_imu(uri: str) -> Imu:
    """Build (not yet open) the IMU that ``uri`` names.

    Raises
    ------
    DriverNotAvailableError
        Unknown scheme or missing SDK.
    ValueError
        Unknown or invalid URI option.
    """
    parsed = DeviceUri.parse(uri)
    return load_backend(BACKENDS, parsed, "imu")(parsed)


__all__ = ["BACKENDS", "Imu", "open_imu"]

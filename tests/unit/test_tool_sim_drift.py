from __future__ import annotations

from sim.session import SimOptions, SimSession
from tools.sim_drift import end_rotation_error_deg


def test_gyro_drift_grows_with_the_error_model():
    errors = {
        name: end_rotation_error_deg(SimSession(SimOptions(building=3, frames=50, imu=name)))
        for name in ("perfect", "mpu6050-calibrated", "mpu6050")
    }
    assert errors["perfect"] < 0.01  # only the integration's second-order error
    # white noise and bias random walk over a ~4 min walk: under a few degrees
    assert 0.01 < errors["mpu6050-calibrated"] < 5.0
    # an uncalibrated turn-on bias of ~1 deg/s drifts by tens of degrees
    assert errors["mpu6050"] > 10.0

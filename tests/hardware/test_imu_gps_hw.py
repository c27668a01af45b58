"""Real MPU-6050 family IMU and NMEA GPS receiver: run on the helmet with ``OMNIHELM_HW=1``.

``OMNIHELM_IMU_URI`` (default ``i2c:///dev/i2c-1?address=0x68&rate=200``) and
``OMNIHELM_GPS_URI`` (default ``/dev/ttyACM0``) name the devices. The helmet must rest still for
the IMU test; the GPS test needs NMEA output (a fix is not required).
"""

from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest

from hal.gps import open_gps
from hal.imu import open_imu

IMU_URI = os.environ.get("OMNIHELM_IMU_URI", "i2c:///dev/i2c-1?address=0x68&rate=200")
GPS_URI = os.environ.get("OMNIHELM_GPS_URI", "/dev/ttyACM0")


@pytest.mark.hardware
@pytest.mark.timeout(30)
def test_imu_at_rest_rate_gravity_temperature():
    with open_imu(IMU_URI) as imu:  # open() reads every configuration register back
        samples = [imu.read(1.0) for _ in range(400)]
        chip = getattr(imu, "chip", None)
        chip_rate, duplicates, skipped = imu.actual_rate, imu.duplicates, imu.skipped
    assert all(s is not None for s in samples)
    t = np.array([s.t_host_ns for s in samples]) / 1e9
    rate = (len(t) - 1) / (t[-1] - t[0])
    assert 180 <= rate <= 220, f"{chip}: {rate:.1f} Hz"
    assert chip_rate == 200.0
    # paced 3 % fast: about 3 % of the reads find no new sample and read again; none is missed
    # when the host keeps up (a loaded host shows here first)
    assert duplicates <= 0.1 * len(samples) and skipped <= 2, (duplicates, skipped)
    accel = np.array([s.accel for s in samples])
    gyro = np.array([s.gyro for s in samples])
    assert abs(np.linalg.norm(accel.mean(axis=0)) - 9.81) < 0.6  # at rest: gravity only
    assert np.abs(gyro.mean(axis=0)).max() < math.radians(5)  # zero-rate offset spec +-20 deg/s
    assert all(0 < s.temperature < 85 for s in samples)


@pytest.mark.hardware
@pytest.mark.timeout(60)
def test_gps_receiver_streams_epochs():
    fixes = []
    with open_gps(GPS_URI) as gps:
        until = time.monotonic() + 20
        while time.monotonic() < until and len(fixes) < 5:
            fix = gps.read(2.0)
            if fix is not None:
                fixes.append(fix)
        bad = gps.bad_sentences
    assert len(fixes) >= 5, "no NMEA epochs in 20 s: wrong port or baud rate?"
    assert bad <= sum(len(f.sentences) for f in fixes) // 10
    timed = [f.utc for f in fixes if f.utc is not None]
    assert timed == sorted(timed)


@pytest.mark.hardware
@pytest.mark.timeout(30)
def test_gps_port_is_exclusive():
    """A second opener (gpsd, ModemManager, another omnihelm) is refused with a clear error."""
    from hal.errors import DeviceInitError

    if "://" in GPS_URI and not GPS_URI.startswith("serial://"):
        pytest.skip("exclusive open applies to device nodes")
    with open_gps(GPS_URI):
        with pytest.raises(DeviceInitError, match="in use by another program"):
            open_gps(GPS_URI).open()


@pytest.mark.hardware
@pytest.mark.timeout(200)
def test_gps_time_to_first_fix():
    """Outdoors under open sky only (``OMNIHELM_GPS_SKY=1``): time from open to a 2D/3D fix.
    u-blox M8 datasheets give ~26 s cold, ~1 s hot; 180 s is the failure bar."""
    if os.environ.get("OMNIHELM_GPS_SKY") != "1":
        pytest.skip("needs open sky: set OMNIHELM_GPS_SKY=1 outdoors")
    t0 = time.monotonic()
    with open_gps(GPS_URI) as gps:
        while time.monotonic() - t0 < 180:
            fix = gps.read(2.0)
            if fix is not None and (fix.mode or 0) >= 2:
                break
        else:
            pytest.fail("no fix within 180 s under open sky")
    print(f"time to first fix: {time.monotonic() - t0:.1f} s ({fix.sats} satellites)")

"""Gyro drift of the simulated IMU over a walk: ``python -m tools.sim_drift [--building SEED]``.

Integrates the simulated gyroscope over the whole walk (:func:`sim.imu.integrate_gyro`) for
each IMU error model and prints, as JSON, the angle (degrees) between the integrated rotation and
the true one at the end of the walk: what odometry fused with the gyro must correct.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from sim.imu import integrate_gyro
from sim.session import IMU_MODELS, SimOptions, SimSession


def end_rotation_error_deg(session: SimSession) -> float:
    """Angle (deg) between the gyro-integrated and the true helmet rotation at the walk's end."""
    series = session.imu
    R_int = integrate_gyro(series.t_ns, series.gyro)[-1]
    R_true, _ = session.walk.trajectory.pose(series.t_ns[[0, -1]] * 1e-9)
    R_rel = R_true[0].T @ R_true[1]
    cos = (np.trace(R_int.T @ R_rel) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.sim_drift", description=__doc__)
    ap.add_argument("--building", type=int, default=3)
    ap.add_argument("--frames", type=int, default=300)
    a = ap.parse_args(argv)
    out: dict[str, object] = {"building": a.building}
    for name in IMU_MODELS:
        session = SimSession(SimOptions(building=a.building, frames=a.frames, imu=name))
        out["walk_s"] = round(session.t_end, 1)
        out[name] = round(end_rotation_error_deg(session), 4)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

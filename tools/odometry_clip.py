"""Odometry on the first seconds of a simulated route: ``python -m tools.odometry_clip``.

Renders the first ``--frames`` frames of building ``--building``'s route at 10 fps with the
simulator's edge antialiasing set to ``--aa-samples`` rays per edge pixel
(:class:`sim.render.LookConfig`), runs the odometry through the helmet's front end
(:class:`pipeline.frontend.FrontEnd`: the calibration's ``[imu]``, its gravity, camera height
1.75 m) on them without and with the simulated MPU-6050, and prints one JSON line per mode:
the end rotation error (deg), the largest rotation error along the clip, the median and
largest per-frame rotation error, and the distance walked against the truth (%). The 4 s clip of
``tests/unit/test_odometry.py`` is the default; ``--detector gaussian`` runs the odometry on the
Gaussian Harris points with their matching threshold instead of its box default.
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

from pipeline.eval.frames import imu_per_frame
from pipeline.features import HarrisConfig
from pipeline.frontend import FrontEnd
from pipeline.geometry import rotation_angle
from pipeline.matching import MatchConfig
from pipeline.odometry import OdometryConfig
from pipeline.settings import StageSettings
from sim.render import LookConfig, Renderer
from sim.session import SimOptions, SimSession


def run(session: SimSession, frames: list[np.ndarray], truth: list, config, with_imu: bool):
    """Odometry over ``frames``; the rotation and distance figures against ``truth``
    (``[(R_wc, t_wc), ...]``)."""
    view = session.view()
    settings = StageSettings(odometry=config, camera_height=1.75)
    fe = FrontEnd(view.calibration, settings, use_imu=with_imu)
    t_ns = session.walk.frame_t_ns
    samples = imu_per_frame(session.imu, t_ns)
    res = [
        fe.odometry(fe.prepare(image, int(t_ns[k]), samples[k], k))
        for k, image in enumerate(frames)
    ]
    R0, t0 = truth[0]
    err = [
        math.degrees(rotation_angle(r.pose[:3, :3].T @ (R0.T @ R)))
        for r, (R, _) in zip(res, truth, strict=True)
    ]
    step = [
        math.degrees(
            rotation_angle(
                (res[k - 1].pose[:3, :3].T @ res[k].pose[:3, :3]).T
                @ (truth[k - 1][0].T @ truth[k][0])
            )
        )
        for k in range(1, len(res))
    ]
    est = np.array([r.pose[:3, 3] for r in res])
    true = np.array([R0.T @ (t - t0) for _, t in truth])
    d_est = float(np.sum(np.linalg.norm(np.diff(est, axis=0), axis=1)))
    d_true = float(np.sum(np.linalg.norm(np.diff(true, axis=0), axis=1)))
    return {
        "imu": with_imu,
        "end_rotation_deg": round(err[-1], 3),
        "max_rotation_deg": round(max(err), 3),
        "step_rotation_median_deg": round(float(np.median(step)), 4),
        "step_rotation_max_deg": round(max(step), 4),
        "distance_m": round(d_est, 3),
        "true_distance_m": round(d_true, 3),
        "distance_error_pct": round(100.0 * (d_est / d_true - 1.0), 1) if d_true > 0 else None,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.odometry_clip", description=__doc__)
    ap.add_argument("--building", type=int, default=1)
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--aa-samples", type=int, default=LookConfig().aa_samples)
    ap.add_argument("--detector", choices=("box", "gaussian"), default="box")
    a = ap.parse_args(argv)
    session = SimSession(SimOptions(building=a.building, walk="route", frames=a.frames, fps=10.0))
    view = session.view()
    look = LookConfig(aa_samples=a.aa_samples)
    view._renderer = Renderer(session.building, view.calibration, visit=view.visit, look=look)
    frames = [view.render(k, lines=False).image for k in range(session.walk.n_frames)]
    truth = [view.camera_pose(k) for k in range(session.walk.n_frames)]
    config = OdometryConfig()
    if a.detector == "gaussian":
        config = OdometryConfig(harris=HarrisConfig(integration="gaussian"), match=MatchConfig())
    for with_imu in (False, True):
        row = run(session, frames, truth, config, with_imu)
        print(json.dumps({"aa_samples": a.aa_samples, "detector": a.detector, **row}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""``omnihelm eval odometry``: the odometry on simulated routes, with and without the IMU.

One simulated walk (building, route, frame rate) is rendered frame by frame and fed to two
front ends (:class:`pipeline.frontend.FrontEnd`, the helmet's wiring: the calibration's ``[imu]``
extrinsics, its gravity estimate, the configured camera height) at once, one given the simulated
MPU-6050's samples (turn-on bias included: the datasheet part, not a perfect IMU), the other
vision only. Both trajectories are compared with the simulator's truth:

- ATE RMSE after rigid alignment (no scale fix) and as a share of the distance walked;
- RPE per metre (translation RMSE over 1 m segments of the true path);
- final heading error (yaw about gravity, no alignment: both start at the true first pose) and
  final position error;
- per-part cost of the odometry (median CPU ms of the updating thread per frame; medians of
  each part taken separately) and the median wall ms of a frame (on a shared machine it
  includes waiting for a core);
- the share of frames whose translation length came from the floor, and of those whose
  vision rotation failed the chi-square test against the gyro's (``gated``).

The metrics follow evo's definitions (:mod:`pipeline.eval.trajectory`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from pipeline.eval.trajectory import ate_rmse, heading_error_deg, path_length, rpe_rmse
from pipeline.frontend import FrontEnd
from pipeline.geometry import make_pose
from pipeline.odometry import OdometryConfig
from pipeline.settings import StageSettings

#: the two runs of the eval
RUNS = ("imu", "vision")


@dataclass(frozen=True)
class OdometryEvalConfig:
    """What the eval simulates.

    Attributes
    ----------
    building
        Building seed.
    distance
        Metres of the route to walk (the walk is cut at the first frame past it).
    fps
        Frame rate of the camera fed to the odometry.
    camera
        ``omni`` or ``pinhole``.
    size
        Frame size (width, height).
    noise
        Extra Gaussian image noise, gray levels.
    imu
        Simulated IMU model (``mpu6050``: the datasheet part with its turn-on bias).
    odometry
        The odometry's tunables.
    camera_height
        The configured camera height, m (``[pipeline] camera_height``: the daemon's default).
    rig_mask
        A rig mask file (``omnihelm calib mask`` on a simulated walk of ``size``) as the
        calibration's ``[mirror] rig_mask``, or None.
    """

    building: int = 1
    distance: float = 60.0
    fps: float = 10.0
    camera: str = "omni"
    size: tuple[int, int] = (640, 480)
    noise: float = 0.0
    imu: str = "mpu6050"
    odometry: OdometryConfig = field(default_factory=OdometryConfig)
    camera_height: float = StageSettings().camera_height
    rig_mask: str | None = None


def _frames_for_distance(session, distance: float, fps: float) -> int:
    """Frames at ``fps`` until the helmet has walked ``distance`` metres (or the route ends)."""
    traj = session.walk.trajectory
    t = np.arange(0.0, traj.t_end, 0.05)
    _, p = traj.pose(t)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    k = int(np.searchsorted(s, distance))
    t_stop = t[min(k, len(t) - 1)]
    return int(math.floor(t_stop * fps)) + 1


def run(
    config: OdometryEvalConfig | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> dict:
    """Run the eval; returns a JSON-ready summary (see :func:`format_table`)."""
    from pipeline.calibration.rig_mask import with_rig_mask
    from pipeline.eval.frames import imu_per_frame
    from sim.session import SimOptions, SimSession

    cfg = config or OdometryEvalConfig()
    probe = SimSession(SimOptions(building=cfg.building, walk="route", frames=1, imu=cfg.imu))
    n = _frames_for_distance(probe, cfg.distance, cfg.fps)
    opts = SimOptions(
        building=cfg.building,
        walk="route",
        frames=n,
        fps=cfg.fps,
        camera=cfg.camera,
        size=tuple(cfg.size),
        noise=cfg.noise,
        imu=cfg.imu,
    )
    session = SimSession(opts)
    view = session.view()
    settings = StageSettings(odometry=cfg.odometry, camera_height=cfg.camera_height)
    calibration = with_rig_mask(view.calibration, cfg.rig_mask)
    runs = {
        "imu": FrontEnd(calibration, settings),
        "vision": FrontEnd(calibration, settings, use_imu=False),
    }
    imu = session.imu
    frames = session.walk.n_frames
    t_ns = session.walk.frame_t_ns
    samples = imu_per_frame(imu, t_ns)
    poses = {k: np.empty((frames, 4, 4)) for k in runs}
    timings = {k: [] for k in runs}
    cpu_t = {k: [] for k in runs}
    stats = {k: {"ok": 0, "floor": 0, "rotation": 0, "gated": 0, "inliers": []} for k in runs}
    gt = np.empty((frames, 4, 4))
    for k in range(frames):
        R_wc, t_wc = view.camera_pose(k)
        gt[k] = make_pose(R_wc, t_wc)
        image = view.render(k, cfg.noise, lines=False).image
        for name, fe in runs.items():
            res = fe.odometry(fe.prepare(image, int(t_ns[k]), samples[k], k))
            poses[name][k] = res.pose
            if k:
                timings[name].append(res.timings)
                cpu_t[name].append(res)
                st = stats[name]
                st["ok"] += int(res.ok)
                st["floor"] += int(res.scale_from == "floor")
                st["rotation"] += int(res.model == "rotation")
                st["gated"] += int(res.gated)
                st["inliers"].append(res.inliers)
        if progress is not None:
            progress(k + 1, frames)
    # truth in the first camera's frame: the odometry's world
    gt0 = np.einsum("ij,njk->nik", np.linalg.inv(gt[0]), gt)
    up0 = gt[0][:3, :3].T @ np.array([0.0, 0.0, 1.0])
    dist = path_length(gt0)
    out = {
        "building": cfg.building,
        "camera": cfg.camera,
        "size": list(cfg.size),
        "fps": cfg.fps,
        "imu_model": cfg.imu,
        "frames": frames,
        "distance_m": round(dist, 2),
        "duration_s": round(float(t_ns[-1]) * 1e-9, 2),
        "runs": {},
    }
    for name in runs:
        est = poses[name]
        ate = ate_rmse(est, gt0)
        parts = {
            part: round(float(np.median([t[part] for t in timings[name]])), 3)
            for part in ("points", "matching", "pose", "scale", "total")
        }
        st = stats[name]
        pairs = max(1, frames - 1)
        out["runs"][name] = {
            "ate_m": round(ate, 4),
            "ate_pct": round(100.0 * ate / max(dist, 1e-9), 3),
            "rpe_m_per_m": round(rpe_rmse(est, gt0, 1.0), 4),
            "final_heading_deg": round(
                abs(heading_error_deg(est[-1][:3, :3], gt0[-1][:3, :3], up0)), 3
            ),
            "final_position_m": round(float(np.linalg.norm(est[-1][:3, 3] - gt0[-1][:3, 3])), 3),
            "estimated_distance_m": round(path_length(est), 2),
            "seen_pct": round(100.0 * st["ok"] / pairs, 1),
            "floor_scale_pct": round(100.0 * st["floor"] / pairs, 1),
            "rotation_only_pct": round(100.0 * st["rotation"] / pairs, 1),
            "vision_gated_pct": round(100.0 * st["gated"] / pairs, 2),
            "median_inliers": int(np.median(st["inliers"])) if st["inliers"] else 0,
            "ms_median": parts,
            "cpu_ms_median": {
                part: round(float(np.median([t.cpu_timings[part] for t in cpu_t[name]])), 3)
                for part in ("points", "matching", "pose", "scale", "total")
            },
        }
        bias = runs[name].tracker._bias_vector()
        if bias is not None:
            true_b = imu.gyro_bias[-1]
            out["runs"][name]["gyro_bias_error_deg_s"] = round(
                float(np.degrees(np.linalg.norm(bias - true_b))), 4
            )
            out["runs"][name]["gyro_bias_true_deg_s"] = round(
                float(np.degrees(np.linalg.norm(true_b))), 4
            )
    return out


def format_table(summary: dict) -> str:
    """The summary as a plain-text table, targets beside the figures."""
    s = summary
    lines = [
        f"odometry on a simulated route: building {s['building']}, {s['camera']} "
        f"{s['size'][0]}x{s['size'][1]}, {s['fps']:g} fps, {s['frames']} frames, "
        f"{s['distance_m']:.1f} m in {s['duration_s']:.0f} s, IMU {s['imu_model']}",
        "",
        f"{'':28s}{'with IMU':>14s}{'vision only':>14s}   target (with IMU)",
    ]
    r = s["runs"]

    def row(label, key, fmt, target=""):
        vals = [fmt.format(r[k][key]) if r[k].get(key) is not None else "-" for k in RUNS]
        lines.append(f"{label:28s}{vals[0]:>14s}{vals[1]:>14s}   {target}")

    row("ATE RMSE (m)", "ate_m", "{:.3f}")
    row("ATE / distance (%)", "ate_pct", "{:.2f}", "<= 1 %")
    row("RPE (m per m)", "rpe_m_per_m", "{:.4f}")
    row("final heading error (deg)", "final_heading_deg", "{:.2f}", "<= 2 deg")
    row("final position error (m)", "final_position_m", "{:.2f}")
    row("estimated distance (m)", "estimated_distance_m", "{:.1f}")
    row("frames seen by vision (%)", "seen_pct", "{:.1f}")
    row("scale from the floor (%)", "floor_scale_pct", "{:.1f}")
    row("rotation-only frames (%)", "rotation_only_pct", "{:.1f}")
    row("vision gated out (%)", "vision_gated_pct", "{:.2f}")
    row("median inliers", "median_inliers", "{:d}")
    for part in ("points", "matching", "pose", "scale", "total"):
        vals = [f"{r[k]['cpu_ms_median'][part]:.2f}" for k in RUNS]
        tgt = "<= 15 ms (one core)" if part == "total" else ""
        lines.append(f"{'CPU ms per frame, ' + part:28s}{vals[0]:>14s}{vals[1]:>14s}   {tgt}")
    vals = [f"{r[k]['ms_median']['total']:.2f}" for k in RUNS]
    lines.append(
        f"{'wall ms per frame, total':28s}{vals[0]:>14s}{vals[1]:>14s}   "
        "(includes waiting for a shared core)"
    )
    if "gyro_bias_error_deg_s" in r["imu"]:
        lines.append(
            f"gyro bias at the end: true {r['imu']['gyro_bias_true_deg_s']:.3f} deg/s, "
            f"estimate off by {r['imu']['gyro_bias_error_deg_s']:.4f} deg/s"
        )
    return "\n".join(lines)

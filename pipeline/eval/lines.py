"""Line extraction and vertical vanishing point against the simulator's ground truth.

For every ``every``-th frame of a simulated walk, rendered with its ground-truth lines
(:class:`sim.render.LineTruth`: the visible parts of the building's 3D edges and their pixels):

- **recall**: of the GT lines with more than ``min_gt_pixels`` pixels (the issue's "longer than
  40 px"), the share *found*: at least ``cover`` of their pixels have, within ``radius_px``, a
  pixel of an extracted line whose great circle runs within ``direction_deg`` of the GT line's
  there (the angle between the two planes' normals: a GT line found in two pieces counts, a
  crossing line of another direction does not; 10 degrees tolerates the tilt a short line's fit
  may have while staying within 2 px of the GT pixels). ``recall_strict`` is the same with
  ``strict_deg`` = 2 degrees;
- **line precision**: the share of extracted lines with at least ``cover`` of their pixels within
  ``radius_px`` of some GT line pixel (a line on a texture or a curved outline is not in the GT);
- **vertical VP error**: the angle between the estimated vertical and the true world vertical in
  the camera frame, with the gravity prior (the true vertical, as from a perfect IMU) and with the
  upright prior;
- **labels**: of the found GT lines, the share of vertical ones labelled vertical and of
  horizontal ones labelled horizontal (with the upright prior).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from pipeline.geometry import angle_between
from pipeline.lines import BearingTable, LineConfig, extract_lines
from pipeline.vanishing import HORIZONTAL_1, HORIZONTAL_2, VERTICAL, VanishingConfig, classify_lines


@dataclass(frozen=True)
class LinesEvalConfig:
    """What :func:`evaluate_lines` runs on and how it matches."""

    building: int = 1
    frames: int = 300  #: frames of the route walk
    every: int = 15  #: evaluate every k-th frame
    camera: str = "omni"
    size: tuple[int, int] = (640, 480)
    noise: float = 0.0  #: extra image noise, gray levels
    visit: int = 0
    min_gt_pixels: int = 40
    radius_px: int = 2
    direction_deg: float = 10.0
    strict_deg: float = 2.0
    cover: float = 0.5


def _neighbourhood(radius: int) -> np.ndarray:
    r = np.arange(-radius, radius + 1)
    du, dv = np.meshgrid(r, r)
    return np.stack([du.ravel(), dv.ravel()], axis=1)


def match_frame(lines, labels, gt_lines, R_wc, t_wc, size, cfg: LinesEvalConfig) -> dict:
    """Per-frame matching of extracted lines against GT lines (see the module docstring)."""
    w, h = size
    det = np.full((h, w), -1, np.int64)
    px = np.rint(lines.pixels).astype(np.int64)
    det[px[:, 1], px[:, 0]] = lines.point_line()
    off = _neighbourhood(cfg.radius_px)
    cos_n = math.cos(math.radians(cfg.direction_deg))
    cos_s = math.cos(math.radians(cfg.strict_deg))
    gt_any = np.zeros((h, w), bool)
    n_long = n_found = n_strict = 0
    vert_ok = vert_n = hor_ok = hor_n = 0
    for g in gt_lines:
        gp = np.asarray(g.pixels, dtype=np.int64)
        gt_any[gp[:, 1], gp[:, 0]] = True
        if len(gp) <= cfg.min_gt_pixels:
            continue
        n_long += 1
        a = (np.asarray(g.p0) - t_wc) @ R_wc  # camera frame
        b = (np.asarray(g.p1) - t_wc) @ R_wc
        n_gt = np.cross(a, b)
        n_gt /= np.linalg.norm(n_gt)
        uu = np.clip(gp[:, 0:1] + off[None, :, 0], 0, w - 1)
        vv = np.clip(gp[:, 1:2] + off[None, :, 1], 0, h - 1)
        ids = det[vv, uu]  # (M, K)
        normals = np.where(ids[..., None] >= 0, lines.normals[np.maximum(ids, 0)], 0.0)
        cos_gt = np.abs(normals @ n_gt)
        ok = (cos_gt > cos_n) & (ids >= 0)
        if ok.any(axis=1).mean() < cfg.cover:
            continue
        n_strict += int(((cos_gt > cos_s) & (ids >= 0)).any(axis=1).mean() >= cfg.cover)
        n_found += 1
        vals, counts = np.unique(ids[ok], return_counts=True)
        lab = labels[vals[np.argmax(counts)]]
        if g.direction_class == "vertical":
            vert_n += 1
            vert_ok += int(lab == VERTICAL)
        elif g.direction_class in ("horizontal1", "horizontal2"):
            hor_n += 1
            hor_ok += int(lab in (HORIZONTAL_1, HORIZONTAL_2))
    # line precision: extracted lines near any GT pixel
    near = np.zeros((h, w), bool)
    for du, dv in off:
        near |= np.roll(np.roll(gt_any, dv, axis=0), du, axis=1)
    on_gt = near[px[:, 1], px[:, 0]].astype(np.float64)
    per_line = np.add.reduceat(on_gt, lines.offsets[:-1]) if len(lines) else np.zeros(0)
    share = per_line / np.maximum(lines.lengths, 1)
    return {
        "gt_long": n_long,
        "found": n_found,
        "found_strict": n_strict,
        "extracted": len(lines),
        "extracted_on_gt": int((share >= cfg.cover).sum()),
        "vertical_n": vert_n,
        "vertical_ok": vert_ok,
        "horizontal_n": hor_n,
        "horizontal_ok": hor_ok,
    }


def _angle_deg(v: np.ndarray, truth: np.ndarray) -> float:
    return math.degrees(float(angle_between(v, truth, axial=True)))


def evaluate_lines(
    cfg: LinesEvalConfig = LinesEvalConfig(),
    line_config: LineConfig | None = None,
    vanishing: VanishingConfig | None = None,
    progress=None,
) -> dict:
    """Run the evaluation (module docstring); returns a JSON-ready dict of the figures."""
    from sim.session import SimOptions, SimSession

    line_config = line_config or LineConfig()
    vanishing = vanishing or VanishingConfig()
    options = SimOptions(building=cfg.building, walk="route", frames=cfg.frames, camera=cfg.camera)
    session = SimSession(options)
    view = session.view(cfg.camera, cfg.size, cfg.visit)
    table = BearingTable.from_calibration(view.calibration)
    totals: dict[str, int] = {}
    err_g, err_u, line_ms = [], [], []
    frames = list(range(0, view.session.walk.n_frames, cfg.every))
    for k in frames:
        res = view.render(k, cfg.noise, lines=True)
        R_wc, t_wc = view.camera_pose(k)
        up = R_wc.T @ np.array([0.0, 0.0, 1.0])
        t0 = time.perf_counter()
        lines = extract_lines(res.image, table, line_config)
        line_ms.append(1e3 * (time.perf_counter() - t0))
        vps_u, labels = classify_lines(lines, None, vanishing)
        vps_g, _ = classify_lines(lines, up, vanishing)
        err_u.append(_angle_deg(vps_u.vertical, up))
        err_g.append(_angle_deg(vps_g.vertical, up))
        m = match_frame(lines, labels, res.lines, R_wc, t_wc, table.size, cfg)
        for key, v in m.items():
            totals[key] = totals.get(key, 0) + v
        if progress is not None:
            progress(k, m)

    def ratio(a: str, b: str) -> float | None:
        return None if totals.get(b, 0) == 0 else totals[a] / totals[b]

    return {
        "building": cfg.building,
        "camera": cfg.camera,
        "size": list(cfg.size),
        "noise": cfg.noise,
        "frames": len(frames),
        "gt_lines_longer": totals.get("gt_long", 0),
        "min_gt_pixels": cfg.min_gt_pixels,
        "recall": ratio("found", "gt_long"),
        "recall_strict": ratio("found_strict", "gt_long"),
        "line_precision": ratio("extracted_on_gt", "extracted"),
        "lines_per_frame": totals.get("extracted", 0) / max(len(frames), 1),
        "vertical_vp_error_deg": {
            "gravity_median": float(np.median(err_g)),
            "gravity_p90": float(np.percentile(err_g, 90)),
            "upright_median": float(np.median(err_u)),
            "upright_p90": float(np.percentile(err_u, 90)),
        },
        "labels": {
            "vertical_as_vertical": ratio("vertical_ok", "vertical_n"),
            "horizontal_as_horizontal": ratio("horizontal_ok", "horizontal_n"),
        },
        "lines_ms_median": float(np.median(line_ms)),
    }


__all__ = ["LinesEvalConfig", "evaluate_lines", "match_frame"]

"""The recorder's cost per frame in the daemon's thread: ``python -m tools.recorder_cost``.

Runs the daemon's stages (defaults) over the simulated walk that ``omnihelm bench`` records and
caches (640x480, 300 frames; ``--session S.mcap`` for another), keeps each frame's
:class:`device.daemon.FrameWork`, then calls :class:`device.recorder.ResultsRecorder` on each
into a real session file, as ``omnihelm run --record`` does, and prints as JSON the median (and
p90) thread CPU ms per frame of the call (``total``) and of its parts, each measured on its own
on the same frames: the frame's PNG (``frame``: :meth:`hal.recording.SessionWriter.write_frame`
into a writer with no file), the lines' annotations built (``lines_build``) and their JSON
encoded (``lines_json``); ``rest`` = total - those (``/tf``, events, floor, IMU and GPS, the
file). Then again as ``omnihelm run`` records, through :class:`device.recorder.RecorderThread`:
``daemon_thread``, the calling thread's CPU per frame (it only queues), and the writer thread's
CPU per frame (``writer_thread_cpu_ms_per_frame``). Thread CPU time (``time.thread_time_ns``)
is what a thread spends, free of the waiting that a loaded machine adds; the load is printed
beside.

Options: ``--frames N`` (default 100: the first N frames of the walk), ``--session PATH``.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np


def _ms(values: list[int]) -> dict[str, float]:
    a = np.asarray(values, dtype=float) / 1e6
    return {"median": round(float(np.median(a)), 2), "p90": round(float(np.percentile(a, 90)), 2)}


def measure(session: Path, frames: int) -> dict:
    """The figures (see the module docstring) over the first ``frames`` frames of ``session``."""
    from device import recorder as rec
    from device.commands.bench import load_walk
    from device.config import load_config
    from device.daemon import FrameWork, warm_up
    from device.stages import build_slots
    from hal.recording import SessionWriter

    calibration, bundles = load_walk(session)
    bundles = bundles[:frames]
    config = load_config()
    settings = config.stage_settings()
    slots = [s for s in build_slots(config.pipeline, calibration, settings) if s.stage]
    warm_up(slots)
    works = []
    for b in bundles:
        work = FrameWork(b.frame, tuple(b.imu), tuple(b.gps))
        for slot in slots:
            if slot.trigger == "frame" or work.place_changed:
                slot.stage.process(work)
        works.append(work)
    parts: dict[str, list[int]] = {
        "total": [],
        "frame": [],
        "lines_build": [],
        "lines_json": [],
        "daemon_thread": [],
    }
    lines_per_frame, points_per_frame = [], []
    with tempfile.TemporaryDirectory() as scratch:
        out = Path(scratch) / "cost.mcap"
        with SessionWriter(out, calibration=calibration) as writer:
            recorder = rec.ResultsRecorder(writer, calibration, settings.camera_height)
            for work in works:
                c0 = time.thread_time_ns()
                recorder(work)
                parts["total"].append(time.thread_time_ns() - c0)
        size = out.stat().st_size
        # as omnihelm run records: the loop's thread only queues, the writer thread does the rest
        with SessionWriter(Path(scratch) / "thread.mcap", calibration=calibration) as writer:
            threaded = rec.RecorderThread(
                rec.ResultsRecorder(writer, calibration, settings.camera_height)
            )
            for work in works:
                c0 = time.thread_time_ns()
                threaded(work)
                parts["daemon_thread"].append(time.thread_time_ns() - c0)
            threaded.close()
    with SessionWriter(None) as nofile:
        for work in works:
            c0 = time.thread_time_ns()
            nofile.write_frame(work.frame)
            parts["frame"].append(time.thread_time_ns() - c0)
            place = work.results.get("place")
            if place is None:
                continue
            stamp = nofile.frame_stamp(work.frame)
            c0 = time.thread_time_ns()
            msg = rec.lines_annotations(place.lines, place.labels, stamp)
            c1 = time.thread_time_ns()
            json.dumps(msg, allow_nan=False, separators=(",", ":"))
            c2 = time.thread_time_ns()
            parts["lines_build"].append(c1 - c0)
            parts["lines_json"].append(c2 - c1)
            lines_per_frame.append(len(place.lines))
            points_per_frame.append(sum(len(p["points"]) for p in msg["points"]))
    median = {k: float(np.median(v)) for k, v in parts.items() if v}
    rest = median["total"] - sum(median.get(k, 0.0) for k in ("frame", "lines_build", "lines_json"))
    return {
        "session": str(session),
        "frames": len(works),
        "load_1min": round(os.getloadavg()[0], 2),
        "thread_cpu_ms": {k: _ms(v) for k, v in parts.items() if v},
        "rest_ms_median": round(rest / 1e6, 2),
        "writer_thread_cpu_ms_per_frame": round(threaded.cpu_s * 1e3 / len(works), 2),
        "lines_per_frame_median": float(np.median(lines_per_frame)) if lines_per_frame else 0,
        "drawn_points_per_frame_median": float(np.median(points_per_frame))
        if points_per_frame
        else 0,
        "file_mb": round(size / 1e6, 2),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n", 1)[1])
    parser.add_argument("--frames", type=int, default=100, help="frames measured (100)")
    parser.add_argument("--session", type=Path, help="a recorded session (default: the bench's)")
    args = parser.parse_args(argv)
    if args.frames < 10:
        parser.error("--frames: expected at least 10")
    session = args.session
    if session is None:
        from device.commands.bench import _place_model, _session
        from device.place_model import cache_dir

        folder = cache_dir()
        folder.mkdir(parents=True, exist_ok=True)
        session = _session("640x480", 300, folder)
        _place_model("640x480")
    elif not session.is_file():
        parser.error(f"--session {session}: no such file")
    print(json.dumps(measure(session, args.frames), indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""``omnihelm bench``: the daemon's end-to-end figures (the issue's targets), measured.

1. **Throughput and latency** per image size: a simulated route is recorded once (cached), then
   replayed, in a fresh process, through every stage of this build as ``omnihelm replay`` does
   (lossless, as fast as possible), so rendering is not counted: frames/s sustained (frames /
   wall time, PNG decoding in the reader thread included), per-frame latency median and p99
   (all stages), each stage's share of the frame time (its summed time over all stages' sum).
2. **Memory and CPU**: each replay process's peak resident set size, and, in another fresh
   process, the RSS while the stages run over the session's frames again and again
   (``--memory-frames``; the issue's 50,000 would take about half an hour here), at 1/10 of the
   frames and at the end; there also the process CPU time of each stage call (the cost of a frame
   on this machine, free of the waiting that a shared machine adds to wall times).
3. **Start**: seconds from starting ``omnihelm run`` to its ``READY=1``, with an empty numba cache
   (cold) and again with the cache it filled (warm).

Targets: >= 30 frames/s, latency median <= 20 ms and p99 <= 40 ms at 640x480; RSS <= 400 MB,
<= 10 MB growth; warm start <= 3 s. The machine's load is reported beside the figures.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from device.commands._common import print_json
from device.config import load_config


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``omnihelm bench``."""
    parser = subparsers.add_parser(
        "bench",
        help="measure the daemon end to end (fps, latency, stage shares, memory, start)",
        description=__doc__.split("\n\n", 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--frames", type=int, default=300, help="frames per replay (300)")
    parser.add_argument(
        "--sizes", default="640x480,1024x768", help="image sizes (640x480,1024x768)"
    )
    parser.add_argument(
        "--memory-frames", type=int, default=3000, metavar="N", help="frames of the memory run"
    )
    parser.add_argument("--no-start", action="store_true", help="skip the start-up timing")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    parser.set_defaults(func=run)


def _rss_mb() -> float:
    with open("/proc/self/status", encoding="ascii") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def _session(size: str, frames: int, folder: Path) -> Path:
    """A recorded simulated route of ``frames`` frames at ``size`` (cached)."""
    from device.cli import main

    path = folder / f"bench-{size}-{frames}.mcap"
    if path.is_file() and _frame_count(path) != frames:  # cut short (a stop while recording)
        path.unlink()
    if not path.is_file():
        uri = f"sim:?building=1&walk=route&frames={frames}&fps=10&size={size}&rate=0"
        tmp = path.with_suffix(".tmp.mcap")
        with contextlib.redirect_stdout(sys.stderr):  # record's summary is not the bench's
            code = main(
                [
                    "record",
                    "--camera",
                    uri,
                    "--imu",
                    uri,
                    "--gps",
                    uri,
                    "--out",
                    str(tmp),
                    "--force",
                    "--json",
                ]
            )
        if code != 0:
            raise RuntimeError(f"recording the bench session {path} failed")
        os.replace(tmp, path)
    return path


def _frame_count(path: Path) -> int:
    from hal.recording import SessionReader

    with SessionReader(path) as reader:
        return sum(1 for _ in reader.messages(["/camera/image/compressed"], decode=False))


def _stats(values: list[float]) -> dict[str, float]:
    a = np.asarray(values, dtype=float)
    return {
        "median": round(float(np.median(a)), 2),
        "p99": round(float(np.percentile(a, 99)), 2),
        "mean": round(float(a.mean()), 2),
    }


def replay_figures(path: Path) -> dict[str, Any]:
    """Replay ``path`` through the stages; the throughput, latency and stage figures (run it in
    a fresh interpreter, :func:`_in_child`, for its own RSS)."""
    from device.runtime import run as run_daemon

    uri = f"file://{path}?rate=0"
    config = load_config(
        {
            ("devices", "camera"): uri,
            ("devices", "imu"): uri,
            ("devices", "gps"): uri,
            ("sinks", "stdout"): False,
            ("speech", "enabled"): False,
        }
    )
    session = run_daemon(config, live=False, health_events=False)
    s = session.stats
    # a stage's share of the frame time: its time summed over the run (layout runs only on place
    # changes) over all stages' summed time
    sums = {k: float(np.sum(v)) for k, v in s.stage_ms.items()}
    total = sum(sums.values()) or 1.0
    return {
        "frames": s.frames,
        "fps": round(s.frames / s.wall_s, 2) if s.wall_s else None,
        "latency_ms": _stats(s.latency_ms) if s.latency_ms else None,
        "stage_ms": {k: _stats(v) for k, v in s.stage_ms.items()},
        "stage_share": {k: round(m / total, 3) for k, m in sums.items()},
        "stage_runs": {k: len(v) for k, v in s.stage_ms.items()},
        "stages_not_run": {x.name: x.reason for x in session.slots if x.stage is None},
    }


def memory_figures(path: Path, frames: int) -> dict[str, Any]:
    """RSS while every stage runs over the session's frames, decoded again on every pass, until
    ``frames`` frames (in this process: call it in a fresh one, see :func:`_in_child`)."""
    from device.daemon import FrameWork
    from device.stages import build_slots
    from hal.camera import open_camera
    from hal.types import Frame

    with open_camera(f"file://{path}?rate=0") as camera:
        calibration = camera.calibration
    slots = [s for s in build_slots(load_config().pipeline, calibration) if s.stage is not None]
    marks: dict[int, float] = {}
    cpu: dict[str, list[float]] = {}
    t_ns, k = 1_000_000_000, 0
    while k < frames:
        with open_camera(f"file://{path}?rate=0") as camera:
            for frame in camera:
                t_ns += 100_000_000  # time goes on across passes (the odometry needs it)
                work = FrameWork(Frame(frame.image, k, t_ns))
                for slot in slots:
                    if slot.trigger == "frame" or work.place_changed:
                        c0 = time.process_time()
                        slot.stage.process(work)
                        cpu.setdefault(slot.name, []).append((time.process_time() - c0) * 1e3)
                k += 1
                if k in (frames // 10, frames):
                    marks[k] = round(_rss_mb(), 1)
                if k >= frames:
                    break
    first, last = min(marks), max(marks)
    every_frame = [cpu[s.name] for s in slots if s.trigger == "frame" and s.name in cpu]
    per_frame = [sum(v) for v in zip(*every_frame, strict=True)] if every_frame else []
    return {
        "frames": frames,
        "rss_mb": marks,
        "growth_mb": round(marks[last] - marks[first], 1),
        # process CPU time (all its threads) per stage call: what a stage costs the machine
        # whatever else runs on it (nothing else runs in this process meanwhile)
        "stage_cpu_ms": {name: _stats(v) for name, v in cpu.items()},
        "cpu_ms_per_frame": _stats(per_frame) if per_frame else None,
    }


def _in_child(function: str, *args: str) -> dict[str, Any]:
    """Run ``function(*args)`` of this module in a fresh interpreter (so that its RSS is its own)
    and return its result, with the child's peak RSS in MB."""
    code = (
        "import json, resource, sys\n"
        "from pathlib import Path\n"
        f"from device.commands.bench import {function} as f\n"
        "out = f(Path(sys.argv[1]), *map(int, sys.argv[2:]))\n"
        "out['peak_rss_mb'] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)\n"
        "print('BENCH-RESULT ' + json.dumps(out))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=7200
    )
    for line in proc.stdout.splitlines():
        if line.startswith("BENCH-RESULT "):
            return json.loads(line[len("BENCH-RESULT ") :])
    raise RuntimeError(f"bench {function} failed: {proc.stderr.strip()[-2000:]}")


def start_figures(path: Path) -> dict[str, Any]:
    """Seconds to READY=1 of ``omnihelm run`` on the session, cold and then warm numba cache."""
    out: dict[str, Any] = {}
    uri = f"file://{path}?rate=0"
    with tempfile.TemporaryDirectory(prefix="omnihelm-bench-") as tmp:
        for label in ("cold", "warm"):
            sock_path = Path(tmp) / f"notify-{label}.sock"
            sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
            sock.bind(str(sock_path))
            env = dict(
                os.environ,
                NOTIFY_SOCKET=str(sock_path),
                NUMBA_CACHE_DIR=str(Path(tmp) / "numba"),
                OMNIHELM_SINKS_SPEECH="0",
            )
            t0 = time.monotonic()
            proc = subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "device",
                    "run",
                    "--camera",
                    uri,
                    "--imu",
                    uri,
                    "--gps",
                    uri,
                    "--max-frames",
                    "5",
                    "--json",
                ],
                env=env,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
            sock.settimeout(600)
            try:
                while b"READY=1" not in sock.recv(4096):
                    pass
                out[f"{label}_s"] = round(time.monotonic() - t0, 2)
            finally:
                proc.wait(600)
                sock.close()
    return out


def run(args: argparse.Namespace) -> int:
    """Run ``omnihelm bench``."""
    from device.place_model import cache_dir

    if args.frames < 10 or args.memory_frames < 10:
        raise ValueError("--frames and --memory-frames: expected at least 10")
    sizes = [s.strip() for s in args.sizes.split(",") if s.strip()]
    folder = cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    report: dict[str, Any] = {
        "machine": {
            "cpus": os.cpu_count(),
            "load_1min": round(os.getloadavg()[0], 2),
            "platform": sys.platform,
        },
        "sizes": {},
    }
    sessions = {}
    for size in sizes:
        sessions[size] = _session(size, args.frames, folder)
        report["sizes"][size] = _in_child("replay_figures", str(sessions[size]))
        _say(args, f"{size}: {json.dumps(report['sizes'][size])}")
    report["memory"] = _in_child("memory_figures", str(sessions[sizes[0]]), str(args.memory_frames))
    _say(args, f"memory: {json.dumps(report['memory'])}")
    if not args.no_start:
        report["start"] = start_figures(sessions[sizes[0]])
    report["machine"]["load_1min_end"] = round(os.getloadavg()[0], 2)
    if args.json:
        print_json(report)
    else:
        _table(report)
    return 0


def sizes_first(report: dict[str, Any]) -> str:
    return next(iter(report["sizes"]), "?")


def _say(args, text: str) -> None:
    print(f"bench: {text}", file=sys.stderr)


def _table(report: dict[str, Any]) -> None:
    print(f"machine: {report['machine']}")
    for size, r in report["sizes"].items():
        lat = r["latency_ms"] or {}
        print(
            f"{size}: {r['fps']} frames/s over {r['frames']} frames, latency median "
            f"{lat.get('median')} ms, p99 {lat.get('p99')} ms"
        )
        for name, share in r["stage_share"].items():
            print(f"  {name:10s} {share * 100:5.1f} %  median {r['stage_ms'][name]['median']} ms")
        for name, why in r["stages_not_run"].items():
            print(f"  {name:10s} not run: {why}")
    m = report["memory"]
    peaks = ", ".join(f"{k} {r['peak_rss_mb']} MB" for k, r in report["sizes"].items())
    print(
        f"peak RSS of each replay: {peaks}; memory run {m['rss_mb']} MB, growth "
        f"{m['growth_mb']} MB over {m['frames']} frames (peak {m['peak_rss_mb']} MB)"
    )
    cpu = m.get("cpu_ms_per_frame") or {}
    print(
        f"CPU time per frame ({sizes_first(report)}): median {cpu.get('median')} ms, p99 "
        f"{cpu.get('p99')} ms; per stage: "
        + ", ".join(f"{k} {v['median']} ms" for k, v in m.get("stage_cpu_ms", {}).items())
    )
    if "start" in report:
        print(f"start to READY=1: {report['start']}")

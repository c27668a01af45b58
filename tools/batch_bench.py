"""The figures of ``omnihelm batch replay`` (docs/fleet.md), measured side by side in one run.

    python -m tools.batch_bench [--sessions 8] [--frames 300] [--size 640x480] [--workers 2]
                                [--overhead-sessions 1000] [--work DIR] [--json]

1. Speed-up: ``--sessions`` simulated sessions of ``--frames`` frames (buildings 1, 2, ...;
   made with ``omnihelm sim`` into ``--work`` unless there), replayed by that many serial
   ``omnihelm replay`` processes one after the other, then by one ``omnihelm batch replay
   --workers N`` (a LocalCluster); the two wall times, their ratio, and whether every
   ``events.jsonl`` and ``trajectory.tum`` is byte-identical.
2. Per-session overhead: ``--overhead-sessions`` sessions of 5 frames (hard links to one
   session: the same work each) in one batch; ``(wall x workers - the sum of the sessions' own
   replay times) / sessions``, the stages built once per worker.

3. Memory: ``--long-frames`` frames (a session made by looping the first session's frames and
   IMU samples, times shifted; 0: skip) replayed by a batch of one worker: the worker's peak
   RSS (``ru_maxrss``) after it, against the 300-frame sessions' (the reader streams, so it
   should not grow with the length).

The machine's load average is printed before and after: on a shared machine the figures move
with it. Every command runs with ``OMNIHELM_CONFIG`` of ``--config`` (default: none, the
simulated helmet's default place model).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OMNIHELM = [sys.executable, "-m", "device"]


def _children_cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _run(argv: list[str], env: dict) -> tuple[float, str, float]:
    """Run ``argv``: its wall time (s), its stdout and the CPU time (user + sys, s) of it and
    of the processes it waited for (a batch's local workers)."""
    t0, c0 = time.perf_counter(), _children_cpu()
    proc = subprocess.run(argv, env=env, cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    cpu = _children_cpu() - c0
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["?"])[-1]
        raise SystemExit(f"batch_bench: {' '.join(argv[2:5])}...: exit {proc.returncode}: {tail}")
    return wall, proc.stdout, cpu


def make_session(path: Path, building: int, frames: int, size: str, env: dict) -> None:
    """A simulated session (``omnihelm sim``), unless ``path`` is there."""
    if path.is_file():
        return
    argv = ["sim", "--building", str(building), "--frames", str(frames), "--fps", "10"]
    _run([*OMNIHELM, *argv, "--size", size, "--no-range", "--out", str(path)], env)


def speedup(work: Path, n: int, frames: int, size: str, workers: int, env: dict) -> dict:
    sessions = [work / f"b{b}-{size}-{frames}.mcap" for b in range(1, n + 1)]
    for b, s in enumerate(sessions, start=1):
        make_session(s, b, frames, size, env)
    serial = work / "serial"
    t_serial = cpu_serial = 0.0
    for s in sessions:
        wall, _, cpu = _run([*OMNIHELM, "replay", str(s), "--out", str(serial / s.stem)], env)
        t_serial += wall
        cpu_serial += cpu
    out = work / "batch"
    argv = [*OMNIHELM, "batch", "replay", *map(str, sessions), "--out", str(out), "--force"]
    t_batch, stdout, cpu_batch = _run([*argv, "--workers", str(workers), "--json"], env)
    rows = json.loads(stdout)
    same = all(
        (out / s.stem / f).read_bytes() == (serial / s.stem / f).read_bytes()
        for s in sessions
        for f in ("events.jsonl", "trajectory.tum")
    )
    return {
        "sessions": n,
        "frames": frames,
        "size": size,
        "workers": workers,
        "serial_s": round(t_serial, 1),
        "batch_s": round(t_batch, 1),
        "speedup": round(t_serial / t_batch, 2),
        "serial_cpu_s": round(cpu_serial, 1),
        "batch_cpu_s": round(cpu_batch, 1),
        "sessions_cpu_s": round(sum(r["cpu_s"] or 0.0 for r in rows), 1),
        "identical": same,
        "failed": sum(r["status"] != "replayed" for r in rows),
        "peak_rss_mb": max(r["peak_rss_mb"] or 0 for r in rows),
    }


def overhead(work: Path, n: int, size: str, workers: int, env: dict) -> dict:
    one = work / f"b1-{size}-5.mcap"
    make_session(one, 1, 5, size, env)
    folder = work / f"many-{n}"
    folder.mkdir(exist_ok=True)
    names = [folder / f"s{i:05d}.mcap" for i in range(n)]
    for p in names:
        if not p.exists():
            os.link(one, p)
    out = work / f"many-{n}-out"
    argv = [*OMNIHELM, "batch", "replay", str(folder), "--out", str(out), "--force"]
    wall, stdout, _ = _run([*argv, "--workers", str(workers), "--json"], env)
    rows = json.loads(stdout)
    own = sum(r["wall_s"] or 0.0 for r in rows)
    return {
        "sessions": n,
        "frames": 5,
        "workers": workers,
        "wall_s": round(wall, 1),
        "own_s": round(own, 1),
        "overhead_ms": round(1e3 * (wall * workers - own) / n, 1),
        "stages_built": sum(bool(r["stages_built"]) for r in rows),
        "failed": sum(r["status"] != "replayed" for r in rows),
    }


def make_long_session(source: Path, path: Path, frames: int) -> None:
    """``frames`` frames of ``source`` looped (camera and IMU; times shifted by the loop's
    length, sequence numbers running on), with its calibration; unless ``path`` is there."""
    from dataclasses import replace

    from hal.camera import open_camera
    from hal.imu import open_imu
    from hal.recording import SessionWriter

    if path.is_file():
        return
    with open_camera(f"file://{source}?rate=0") as camera:
        calibration = camera.calibration
        images = list(camera)
    with open_imu(f"file://{source}?rate=0") as imu:
        samples = list(imu)
    span = images[-1].t_host_ns - images[0].t_host_ns + (images[1].t_host_ns - images[0].t_host_ns)
    tmp = path.with_suffix(".tmp.mcap")
    with SessionWriter(tmp, calibration=calibration) as writer:
        k, loop = 0, 0
        while k < frames:
            shift = loop * span
            imu_loop = iter(samples)
            pending = next(imu_loop, None)
            for f in images:
                if k >= frames:
                    break
                t = f.t_host_ns + shift
                while pending is not None and pending.t_host_ns + shift <= t:
                    writer.write_imu(
                        replace(pending, t_host_ns=pending.t_host_ns + shift, t_device_ns=None)
                    )
                    pending = next(imu_loop, None)
                writer.write_frame(replace(f, seq=k, t_host_ns=t, t_device_ns=None))
                k += 1
            loop += 1
    os.replace(tmp, path)


def memory(work: Path, first: Path, frames: int, env: dict) -> dict:
    long = work / f"long-{frames}.mcap"
    make_long_session(first, long, frames)
    out = work / "long-out"
    argv = [*OMNIHELM, "batch", "replay", str(long), "--out", str(out), "--force"]
    wall, stdout, _ = _run([*argv, "--workers", "1", "--json"], env)
    row = json.loads(stdout)[0]
    return {
        "frames": row["frames"],
        "status": row["status"],
        "peak_rss_mb": row["peak_rss_mb"],
        "wall_s": round(wall, 1),
        "ms_per_frame": row["ms_per_frame"],
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.batch_bench", description=__doc__)
    ap.add_argument("--sessions", type=int, default=8)
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--size", default="640x480")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--overhead-sessions", type=int, default=1000, metavar="N", help="0: skip")
    ap.add_argument("--long-frames", type=int, default=5000, metavar="N", help="0: skip")
    ap.add_argument("--work", type=Path, default=Path("/tmp/omnihelm-batch-bench"))
    ap.add_argument("--config", type=Path, help="OMNIHELM_CONFIG of the runs (default: none)")
    ap.add_argument(
        "--parts",
        default="speedup,overhead,memory",
        help="which of speedup, overhead, memory to measure (all)",
    )
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    parts = set(a.parts.split(","))
    if not parts <= {"speedup", "overhead", "memory"}:
        ap.error(f"--parts {a.parts}: expected some of speedup,overhead,memory")
    a.work.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env["OMNIHELM_CONFIG"] = str(a.config or a.work / "none.toml")
    report: dict = {"load_before": [round(x, 2) for x in os.getloadavg()], "cpus": os.cpu_count()}
    if "speedup" in parts:
        report["speedup"] = speedup(a.work, a.sessions, a.frames, a.size, a.workers, env)
    if a.overhead_sessions and "overhead" in parts:
        report["overhead"] = overhead(a.work, a.overhead_sessions, a.size, a.workers, env)
    if a.long_frames and "memory" in parts:
        first = a.work / f"b1-{a.size}-{a.frames}.mcap"
        make_session(first, 1, a.frames, a.size, env)
        report["memory"] = memory(a.work, first, a.long_frames, env)
    report["load_after"] = [round(x, 2) for x in os.getloadavg()]
    if a.json:
        print(json.dumps(report))
        return 0
    print(f"load average before {report['load_before']}, after {report['load_after']}")
    s = report.get("speedup")
    if s:
        print(
            f"{s['sessions']} sessions x {s['frames']} frames ({s['size']}): serial replays "
            f"{s['serial_s']} s, batch of {s['workers']} workers {s['batch_s']} s: "
            f"{s['speedup']}x; identical: {s['identical']}; worker peak RSS {s['peak_rss_mb']} MB"
        )
        print(
            f"CPU (user + sys): serial replays {s['serial_cpu_s']} s, batch {s['batch_cpu_s']} s "
            f"(of which the sessions' tasks {s['sessions_cpu_s']} s)"
        )
    if "overhead" in report:
        o = report["overhead"]
        print(
            f"{o['sessions']} sessions x 5 frames, {o['workers']} workers: wall {o['wall_s']} s, "
            f"own {o['own_s']} s: {o['overhead_ms']} ms per session; stages built "
            f"{o['stages_built']} times"
        )
    if "memory" in report:
        m = report["memory"]
        print(
            f"a session of {m['frames']} frames, 1 worker: peak RSS {m['peak_rss_mb']} MB "
            f"({m['ms_per_frame']} ms per frame, {m['wall_s']} s)"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())

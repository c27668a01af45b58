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

``--live`` runs each replay of 1. again with the live view on (``[live]`` defaults, a free port
on 127.0.0.1) and a WebSocket client in the same process subscribed to every channel from the
first frame on, and once more with ``--record`` to a scratch file and no live view (the session
writer's own cost, which the live view shares: it is the writer's listener): the figures beside
those without, and what the client received.

``--cores 1,2`` measures instead the helmet's board budget: for each N, a fresh process pinned to
N cores (``os.sched_setaffinity``) loads the recorded walk (640x480 by default, the first of
``--sizes``; decoded before the clock starts), then runs the daemon's stages over it twice on
fresh stage objects: one after the other on one thread (the daemon's loop of today), and
pipelined by :class:`device.scheduler.Pipeline` (a thread per stage, frame k + 1's odometry beside
frame k's place). Reported per run: frames/s (frames / wall), latency (submit to the end of the
last stage; fed as fast as it takes them, a pipelined frame also waits in the stages' inboxes:
up to two frames per stage), and per stage its median thread CPU ms and wall ms per call and
how many frames it ran on (layout runs on place changes only: its figures are of those frames);
the process CPU per frame (every thread's, numba's and OpenCV's included) and the cores' worth
the process got (process CPU / wall: on a shared machine, fewer than it was pinned to).

Targets: >= 30 frames/s, latency median <= 20 ms and p99 <= 40 ms at 640x480; RSS <= 400 MB,
<= 10 MB growth; warm start <= 3 s; with ``--cores 2``: every stage's median CPU <= 11 ms per
frame and >= 80 frames/s pipelined. The machine's load is reported beside the figures.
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
    parser.add_argument(
        "--cores",
        metavar="N[,N...]",
        help="measure the stages serial and pipelined, pinned to N cores each (e.g. 1,2)",
    )
    parser.add_argument(
        "--live",
        action="store_true",
        help="each replay again with the live view on and a client subscribed (beside)",
    )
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


def _place_model(size: str) -> None:
    """The simulated helmet's place model at ``size`` (the daemon only loads it), made once."""
    from device.config import Config
    from device.place_model import make_default_model
    from sim.session import default_calibration, parse_size

    place = Config().stage_settings().place  # the bench's daemon runs on the defaults
    make_default_model(default_calibration("omni", parse_size(size)), place)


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


def replay_figures(path: Path, mode: int = 0) -> dict[str, Any]:
    """Replay ``path`` through the stages; the throughput, latency and stage figures (run it in
    a fresh interpreter, :func:`_in_child`, for its own RSS). ``mode`` 1: with the live view on
    (``[live]`` defaults, any free port) and a client in this process subscribed to every
    channel from the first frame on, its figures under ``live``; 2: recording (``--record``)
    to a scratch file instead, what the session writer costs without the live view."""
    if mode == 1:
        return _with_live_client(path)
    if mode == 2:
        with tempfile.TemporaryDirectory() as scratch:
            return _replay(path, record=Path(scratch) / "bench-record.mcap")
    return _replay(path)


def _replay(
    path: Path, run_kwargs: dict[str, Any] | None = None, record: Path | None = None
) -> dict[str, Any]:
    from device.runtime import run as run_daemon

    uri = f"file://{path}?rate=0"
    config = load_config(
        {
            ("devices", "camera"): uri,
            ("devices", "imu"): uri,
            ("devices", "gps"): uri,
            ("sinks", "stdout"): False,
            ("speech", "enabled"): False,
            ("live", "listen"): "",  # the live view only as the caller passes it
            ("record", "path"): None if record is None else str(record),
        }
    )
    session = run_daemon(config, health_events=False, **(run_kwargs or {}))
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


def _with_live_client(path: Path) -> dict[str, Any]:
    """:func:`replay_figures` with the live view and a client (``bench --live``)."""
    from device.live import LiveClient, open_live

    config = load_config({("live", "listen"): "127.0.0.1:0"})
    live = open_live(config.live)
    client = LiveClient(f"ws://127.0.0.1:{live.port}", keep=False)
    subscribed = {}

    def on_progress(frames: int) -> None:
        if frames == 1:  # the first frame made the channels; the client subscribes to them
            subscribed["ok"] = live.wait_subscribed(30.0)

    try:
        out = _replay(path, {"live": live, "on_progress": on_progress})
        t0 = time.monotonic()
        live.wait_drained(30.0)
        sent = sum(live.sent.values())
        client.wait(lambda c: c.count >= sent, 30.0)  # what the sender handed on, received
        drain_s = time.monotonic() - t0
    finally:
        client.close()
        live.close()
    out["live"] = {
        "subscribed": subscribed.get("ok", False),
        "sent": dict(live.sent),
        "images_skipped": dict(live.skipped),
        "dropped": dict(live.dropped),
        "client_messages": client.count,
        "client_mb": round(client.bytes / 1e6, 2),
        "drain_s": round(drain_s, 3),
        # CPU of the live view's sender thread and of the client's (in this process: a laptop's
        # client costs the helmet nothing)
        "sender_cpu_s": round(live.sender_cpu_s, 2),
        "client_cpu_s": round(client.cpu_s, 2),
        "max_image_hz": config.live.max_image_hz,
    }
    return out


def memory_figures(path: Path, frames: int) -> dict[str, Any]:
    """RSS while every stage runs over the session's frames, decoded again on every pass, until
    ``frames`` frames (in this process: call it in a fresh one, see :func:`_in_child`)."""
    from device.stages import build_slots
    from device.work import FrameWork
    from hal.camera import open_camera
    from hal.types import Frame

    with open_camera(f"file://{path}?rate=0") as camera:
        calibration = camera.calibration
    config = load_config()
    slots = build_slots(config.pipeline, calibration, config.stage_settings())
    slots = [s for s in slots if s.stage is not None]
    marks: dict[int, float] = {}
    cpu: dict[str, list[float]] = {}
    t_ns, k = 1_000_000_000, 0
    while k < frames:
        with open_camera(f"file://{path}?rate=0") as camera:
            for frame in camera:
                t_ns += 100_000_000  # time goes on across passes (the odometry needs it)
                work = FrameWork(Frame(frame.image, k, t_ns, exposure_s=frame.exposure_s))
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


def _in_child(function: str, *args: str, cores: int | None = None) -> dict[str, Any]:
    """Run ``function(*args)`` of this module in a fresh interpreter (so that its RSS is its own)
    and return its result, with the child's peak RSS in MB. ``cores``: the child pins itself to
    the first ``cores`` CPUs it may run on before it imports anything else (numpy's, numba's and
    OpenCV's thread pools then size themselves to them)."""
    pin = ""
    if cores is not None:
        pin = (
            f"import os\nos.sched_setaffinity(0, sorted(os.sched_getaffinity(0))[:{int(cores)}])\n"
        )
    code = pin + (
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


def load_walk(path: Path) -> tuple[Any, list]:
    """The calibration and every frame bundle (:class:`hal.stream.FrameBundle`: the frame, the
    IMU samples and fixes since the previous one) of the recorded session, decoded in memory."""
    from hal.camera import open_camera
    from hal.gps import open_gps
    from hal.imu import open_imu
    from hal.stream import SensorStream

    uri = f"file://{path}?rate=0"
    with open_camera(uri) as camera, open_imu(uri) as imu, open_gps(uri) as gps:
        with SensorStream(camera, imu, gps, live=False) as stream:
            return camera.calibration, list(stream.frames())


class _Timed:
    """A slot's stage as a per-frame callable (a ``place_change`` slot runs only on the frames
    whose place changed) that keeps the thread CPU and wall ms of each frame it ran on."""

    def __init__(self, slot) -> None:
        from device.daemon import FRAME

        self.name = slot.name
        self._process = slot.stage.process
        self._every_frame = slot.trigger == FRAME
        self.cpu_ms: list[float] = []
        self.wall_ms: list[float] = []

    def __call__(self, work) -> None:
        if not (self._every_frame or work.place_changed):
            return
        c0, w0 = time.thread_time_ns(), time.perf_counter_ns()
        self._process(work)
        self.cpu_ms.append((time.thread_time_ns() - c0) / 1e6)
        self.wall_ms.append((time.perf_counter_ns() - w0) / 1e6)


def run_stages(bundles: list, slots: list, pipelined: bool) -> dict[str, Any]:
    """Every bundle through the filled ``slots`` (:class:`device.daemon.StageSlot`), one after
    the other on this thread, or ``pipelined`` (:class:`device.scheduler.Pipeline`, a thread per
    stage); the figures of the run (see the module docstring)."""
    from device.scheduler import Pipeline
    from device.work import FrameWork

    stages = [_Timed(slot) for slot in slots if slot.stage is not None]
    latency: list[float] = []
    started: dict[int, int] = {}

    def done(work) -> None:
        latency.append((time.perf_counter_ns() - started.pop(id(work))) / 1e6)

    works = [FrameWork(b.frame, tuple(b.imu), tuple(b.gps)) for b in bundles]
    c0, w0 = time.process_time(), time.perf_counter()
    if pipelined:
        with Pipeline([(s.name, s) for s in stages], sink=done) as runner:
            for work in works:
                started[id(work)] = time.perf_counter_ns()
                runner.submit(work)
    else:
        for work in works:
            started[id(work)] = time.perf_counter_ns()
            for stage in stages:
                stage(work)
            done(work)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    return {
        "fps": round(len(works) / wall, 1) if wall > 0 else None,
        "wall_s": round(wall, 2),
        "latency_ms": _stats(latency),
        "process_cpu_ms_per_frame": round(cpu * 1e3 / max(len(works), 1), 2),
        # the CPUs' worth the process got (process CPU / wall): below the pinned count on a
        # machine that others share, whatever the stages could do
        "cores_used": round(cpu / wall, 2) if wall > 0 else None,
        "stages": {
            s.name: {
                "frames": len(s.cpu_ms),
                "cpu_ms": _stats(s.cpu_ms) if s.cpu_ms else None,
                "wall_ms": _stats(s.wall_ms) if s.wall_ms else None,
            }
            for s in stages
        },
    }


def core_figures(path: Path, cores: int) -> dict[str, Any]:
    """The stages over the recorded walk ``path``, serial then pipelined, each on fresh stage
    objects, in this process (pinned to ``cores`` CPUs by :func:`_in_child`)."""
    from device.daemon import warm_up
    from device.stages import build_slots

    calibration, bundles = load_walk(path)
    out: dict[str, Any] = {
        "cores": cores,
        "affinity": sorted(os.sched_getaffinity(0)),
        "frames": len(bundles),
        "load_1min": round(os.getloadavg()[0], 2),
    }
    for mode in ("serial", "pipelined"):
        config = load_config()
        slots = build_slots(config.pipeline, calibration, config.stage_settings())
        warm_up(slots)
        out[mode] = run_stages(bundles, slots, pipelined=mode == "pipelined")
        out["stages_not_run"] = {x.name: x.reason for x in slots if x.stage is None}
    out["load_1min_end"] = round(os.getloadavg()[0], 2)
    return out


def _parse_cores(text: str) -> list[int]:
    allowed = len(os.sched_getaffinity(0))
    try:
        cores = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        cores = []
    if not cores or not all(1 <= n <= allowed for n in cores):
        raise ValueError(
            f"--cores {text!r}: expected core counts from 1 to {allowed} (the CPUs this process "
            "may run on), comma-separated, e.g. 1,2"
        )
    return cores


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
                OMNIHELM_SPEECH_ENABLED="0",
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
    cores = _parse_cores(args.cores) if args.cores is not None else None
    sizes = [s.strip() for s in args.sizes.split(",") if s.strip()]
    folder = cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    if cores is not None:
        return _run_cores(args, cores, sizes[0], folder)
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
        _place_model(size)
        report["sizes"][size] = _in_child("replay_figures", str(sessions[size]))
        _say(args, f"{size}: {json.dumps(report['sizes'][size])}")
        if args.live:  # the live view, and the recording alone: what the writer costs
            for key, mode in (("with_live", "1"), ("with_record", "2")):
                report["sizes"][size][key] = _in_child("replay_figures", str(sessions[size]), mode)
                _say(args, f"{size} {key}: {json.dumps(report['sizes'][size][key])}")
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


def _run_cores(args: argparse.Namespace, cores: list[int], size: str, folder: Path) -> int:
    """``omnihelm bench --cores``: :func:`core_figures` per core count, each in a pinned child."""
    _place_model(size)  # all three stages run (the daemon only loads the model)
    path = _session(size, args.frames, folder)
    report: dict[str, Any] = {
        "machine": {
            "cpus": os.cpu_count(),
            "load_1min": round(os.getloadavg()[0], 2),
            "platform": sys.platform,
        },
        "size": size,
        "cores": {},
    }
    for n in cores:
        report["cores"][str(n)] = _in_child("core_figures", str(path), str(n), cores=n)
        _say(args, f"{n} cores: {json.dumps(report['cores'][str(n)])}")
    report["machine"]["load_1min_end"] = round(os.getloadavg()[0], 2)
    if args.json:
        print_json(report)
    else:
        _cores_table(report)
    return 0


def _cores_table(report: dict[str, Any]) -> None:
    runs = report["cores"]
    m = report["machine"]
    print(
        f"machine: {m['cpus']} CPUs, load (1 min) {m['load_1min']} -> {m['load_1min_end']}; "
        f"{report['size']}, {next(iter(runs.values()))['frames']} frames, medians"
    )
    cols = [(n, mode) for n in runs for mode in ("serial", "pipelined")]
    head = "".join(
        f"{f'{n} core' + ('s' if n != '1' else '') + ' ' + mode:>22s}" for n, mode in cols
    )
    print(f"{'':24s}{head}")

    def row(label: str, cell) -> None:
        print(f"{label:24s}" + "".join(f"{cell(runs[n][mode]):>22s}" for n, mode in cols))

    row("frames/s", lambda r: f"{r['fps']}")
    row("latency ms (p99)", lambda r: f"{r['latency_ms']['median']} ({r['latency_ms']['p99']})")
    row("process CPU ms/frame", lambda r: f"{r['process_cpu_ms_per_frame']}")
    row("cores used (CPU / wall)", lambda r: f"{r['cores_used']}")
    names = next(iter(runs.values()))["serial"]["stages"]
    for name in names:

        def cell(r, name=name) -> str:
            s = r["stages"][name]
            if not s["frames"]:
                return "not run"
            return f"{s['cpu_ms']['median']} / {s['wall_ms']['median']} [{s['frames']}]"

        row(f"{name} CPU / wall ms", cell)
    print("  stage cells: median thread CPU ms / wall ms per call [frames it ran on]")
    for n, r in runs.items():
        print(f"  {n} cores: CPUs {r['affinity']}, load {r['load_1min']} -> {r['load_1min_end']}")
        for name, why in r.get("stages_not_run", {}).items():
            print(f"  {name}: not run: {why}")


def sizes_first(report: dict[str, Any]) -> str:
    return next(iter(report["sizes"]), "?")


def _say(args, text: str) -> None:
    print(f"bench: {text}", file=sys.stderr)


def _live_row(base: dict[str, Any], r: dict[str, Any], rec: dict[str, Any]) -> None:
    """The replay with the live view and a client beside the one without, and the one with
    ``--record`` alone (the session writer's own cost, which the live view shares)."""
    for label, x in (("with --live and a client", r), ("with --record, no live view", rec)):
        lat = x["latency_ms"] or {}
        print(
            f"  {label}: {x['fps']} frames/s, latency median {lat.get('median')} ms, "
            f"p99 {lat.get('p99')} ms, peak RSS {x.get('peak_rss_mb')} MB"
        )
    v = r["live"]
    images = sum(n for t, n in v["sent"].items() if t.startswith("/camera"))
    print(
        f"  live: {v['client_messages']} messages ({v['client_mb']} MB, {images} images at most "
        f"{v['max_image_hz']} Hz) received, {sum(v['images_skipped'].values())} images skipped, "
        f"dropped {v['dropped'] or 'none'}; subscribed from frame 1: {v['subscribed']}; CPU "
        f"of the sender {v['sender_cpu_s']} s, of the in-process client {v['client_cpu_s']} s"
    )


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
        if "with_live" in r:
            _live_row(r, r["with_live"], r["with_record"])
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

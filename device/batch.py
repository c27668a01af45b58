"""A fleet's recordings on Dask: the tasks and the client side of ``omnihelm batch``.

Imported only by ``omnihelm batch`` (never by the helmet's daemon): it needs the ``cluster``
extra (``dask`` + ``distributed``). The scheduler and the workers are Dask's: a
:class:`distributed.LocalCluster` on this machine's cores, or a running cluster given by its
scheduler's address. The workers must see the same files as the client (a shared file system,
as a cluster's home or scratch is): the sessions, the output folder, the place model.

Replay: one task per session (:func:`replay_task`), which runs
:func:`device.commands.replay.replay_session`, the function ``omnihelm replay`` runs. The stages
are built once per worker thread (:func:`worker_slots`, keyed by the pipeline's configuration and
the calibration) and reset between sessions, so each session's events are those of a fresh
build. A session is streamed through the HAL's session devices (the reader holds a chunk of the
file at a time), never loaded whole.

A session is not cut into chunks of frames: the place filter (a fixed-lag HMM over seconds of
frames), the announced place, the layout trigger (on place changes) and the odometry's
trajectory (every pose is relative to the session's first frame) carry state from frame to
frame, so a chunk started cold would give other events than the whole session. Sessions are the
unit of parallel work.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import logging
import os
import pickle
import resource
import sys
import threading
import time
import uuid
from collections import OrderedDict
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from device.config import Config

#: per worker thread: the stage slots of the last few pipelines built (key -> slots)
_local = threading.local()
#: the pipelines a worker thread keeps built (a fleet replays one or two configurations)
KEEP_PIPELINES = 2

#: the columns of the results table (``results.csv``; ``--json`` prints the rows)
COLUMNS = (
    "session",
    "status",
    "frames",
    "places",
    "layouts",
    "dropped",
    "ms_per_frame",
    "wall_s",
    "cpu_s",
    "task_s",
    "stages_built",
    "peak_rss_mb",
    "error",
)


# ------------------------------------------------------------------ sessions
def expand_sessions(items: Sequence[str | Path]) -> list[Path]:
    """The session files named by ``items``: ``.mcap`` files, folders (every ``.mcap`` under
    them, sorted) and text files listing them (one a line; ``#`` comments and blank lines
    skipped; relative to the list's folder). Absolute, in order, duplicates dropped.

    Raises
    ------
    ValueError
        An item that does not exist, an empty folder or list, or no session at all.
    """
    out: list[Path] = []

    def add(p: Path, where: str) -> None:
        if p.suffix == ".mcap":
            out.append(p.resolve())  # a missing or corrupt one is its own row's error
        elif p.is_dir():
            found = sorted(p.rglob("*.mcap"))
            if not found:
                raise ValueError(f"{where}: folder {p} has no .mcap session")
            out.extend(f.resolve() for f in found)
        elif p.is_file():
            if where != "SESSIONS":
                raise ValueError(f"{where}: {p} is not a .mcap session")
            listed = [
                line.strip()
                for line in p.read_text(encoding="utf-8").splitlines()
                if line.strip() and not line.lstrip().startswith("#")
            ]
            if not listed:
                raise ValueError(f"session list {p}: no sessions in it")
            for line in listed:
                q = Path(line)
                add(q if q.is_absolute() else p.parent / q, f"session list {p}")
        else:
            raise ValueError(f"{where}: {p}: no such file or folder")

    for item in items:
        add(Path(item), "SESSIONS")
    if not out:
        raise ValueError("SESSIONS: no session given")
    return list(dict.fromkeys(out))


def output_names(sessions: Sequence[Path]) -> list[str]:
    """A folder name per session: its file name without ``.mcap``, with 8 hex digits of its
    path's digest where two sessions share a name."""
    stems = [s.stem for s in sessions]
    seen: dict[str, int] = {}
    for stem in stems:
        seen[stem] = seen.get(stem, 0) + 1
    return [
        stem if seen[stem] == 1 else f"{stem}-{hashlib.sha1(str(s).encode()).hexdigest()[:8]}"
        for stem, s in zip(stems, sessions, strict=True)
    ]


# ------------------------------------------------------------------ worker side
def _pipeline_key(config: Config, calibration: Any) -> bytes:
    """What the stages are built from: the pipeline section, the stages' settings, the
    calibration and the place model file (its path and modification time)."""
    model = config.pipeline.place_model
    stamp = None
    if model is not None and Path(model).is_file():
        stamp = (str(model), Path(model).stat().st_mtime_ns)
    cal = None if calibration is None else calibration.to_dict()
    return hashlib.sha256(
        pickle.dumps((config.pipeline, config.settings, cal, stamp), protocol=4)
    ).digest()


def worker_slots(config: Config, calibration: Any) -> tuple[list, bool]:
    """The stage slots of ``config`` and ``calibration`` for this worker thread, built on the
    first call and kept for the next sessions (:data:`KEEP_PIPELINES` configurations at most);
    and whether they were built by this call."""
    from device.daemon import warm_up as warm_up_slots
    from device.stages import build_slots

    cache: OrderedDict[bytes, list] = getattr(_local, "slots", None) or OrderedDict()
    _local.slots = cache
    key = _pipeline_key(config, calibration)
    if key in cache:
        cache.move_to_end(key)
        return cache[key], False
    slots = build_slots(config.pipeline, calibration, config.stage_settings())
    warm_up_slots(slots)
    cache[key] = slots
    while len(cache) > KEEP_PIPELINES:
        cache.popitem(last=False)
    return slots, True


def one_line(exc: BaseException) -> str:
    """An exception as the one line a results table shows."""
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def _peak_rss_mb() -> float:
    return round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1)


def _row(session: Path, status: str, summary: dict | None, **extra) -> dict[str, Any]:
    row: dict[str, Any] = dict.fromkeys(COLUMNS)
    row.update(session=str(session), status=status, error="")
    if summary is not None:
        events = summary.get("events", {})
        frames = int(summary["frames"])
        wall = float(summary["wall_s"])
        row.update(
            frames=frames,
            places=int(events.get("place", 0)),
            layouts=int(events.get("layout", 0)),
            dropped=int(summary["dropped"]),
            wall_s=wall,
            ms_per_frame=round(1e3 * wall / frames, 2) if frames else None,
        )
    row.update(extra)
    return row


def replay_task(config: Config, session: str, out: str, force: bool = False) -> dict[str, Any]:
    """Replay one session into ``out`` on a worker (:func:`device.commands.replay.replay_session`
    with this worker's stages); its row of the results table. Never raises for the session's
    own faults (a missing or corrupt file, a bad calibration): the row says it in one line.

    A session whose ``out/summary.json`` is there was replayed already: skipped unless
    ``force``.
    """
    from device.commands.replay import check_session, replay_session, session_config
    from device.runtime import probe_calibration

    t0, c0 = time.perf_counter(), time.process_time()
    path, folder = Path(session), Path(out)
    summary_path = folder / "summary.json"
    if summary_path.is_file() and not force:
        try:
            summary = json.loads(summary_path.read_text(encoding="utf-8"))
            return _row(path, "skipped", summary, task_s=round(time.perf_counter() - t0, 3))
        except (OSError, ValueError, KeyError):
            pass  # unreadable: replay it again
    try:
        damage = check_session(path)
        calibration = probe_calibration(session_config(config, path))
        slots, built = worker_slots(config, calibration)
        result, summary = replay_session(
            config, path, folder, damage=damage, slots=slots, signals=False
        )
    except Exception as exc:  # noqa: BLE001 - one session's fault is its row, the batch goes on
        return _row(
            path,
            "failed",
            None,
            error=one_line(exc),
            task_s=round(time.perf_counter() - t0, 3),
            peak_rss_mb=_peak_rss_mb(),
        )
    status = "replayed" if result.stats.exit_status == 0 else "failed"
    error = "" if status == "replayed" else f"stopped: {result.stats.reason}"
    if damage and not error:
        error = damage
    return _row(
        path,
        status,
        summary,
        error=error,
        stages_built=built,
        cpu_s=round(time.process_time() - c0, 3),
        task_s=round(time.perf_counter() - t0, 3),
        peak_rss_mb=_peak_rss_mb(),
    )


# ------------------------------------------------------------------ client side
#: Dask settings of the local workers, measured on replays of 640x480 sessions: glibc's
#: ``MALLOC_TRIM_THRESHOLD_`` (which the nanny sets by default) makes every frame-sized array an
#: mmap and its page faults (+50 % per frame); the statistical profiler samples every thread's
#: stack every 10 ms (the stage threads' GIL). Neither helps a replay.
WORKER_CONFIG = {
    "distributed.nanny.pre-spawn-environ": {
        "OMP_NUM_THREADS": 1,
        "MKL_NUM_THREADS": 1,
        "OPENBLAS_NUM_THREADS": 1,
    },
    "distributed.worker.profile.enabled": False,
}


@contextlib.contextmanager
def open_client(scheduler: str | None = None, workers: int | None = None) -> Iterator[Any]:
    """A :class:`distributed.Client` of the cluster at ``scheduler`` (``tcp://HOST:PORT``), or of
    a :class:`distributed.LocalCluster` of ``workers`` processes (default: the cores), one
    thread each; closed (and the local cluster stopped) on exit. Dask's own log says only
    warnings (``-v`` on the command line: everything)."""
    if logging.getLogger().getEffectiveLevel() >= logging.WARNING:
        # the local workers are new processes: they read Dask's configuration from the env
        os.environ.setdefault("DASK_LOGGING__DISTRIBUTED", "warning")
        logging.getLogger("distributed").setLevel(logging.WARNING)
    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        with Client(scheduler, timeout=30) as client:
            yield client
        return
    if workers is not None and workers < 1:
        raise ValueError(f"--workers {workers}: expected >= 1")
    n = workers or os.cpu_count() or 1
    with (
        dask.config.set(WORKER_CONFIG),
        LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",
        ) as cluster,
        Client(cluster) as client,
    ):
        yield client


def dashboard_line(client) -> str | None:
    """``dashboard: URL`` when the scheduler serves one (it needs bokeh), else None."""
    services = client.scheduler_info().get("services", {})
    if "dashboard" not in services:
        return None
    return f"dashboard: {client.dashboard_link}"


def _bar(total: int, what: str, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, unit=f" {what}", file=sys.stderr, disable=not enabled or None)


def dask_mapper(client, *, what: str = "tasks", progress: bool = True) -> Callable:
    """A :data:`pipeline.tasks.Mapper` running each call as a task on ``client``'s cluster
    (results in call order; a task's exception is raised here)."""
    from distributed import as_completed

    def mapper(fn, calls):
        futures = [client.submit(fn, *args, pure=False) for args in calls]
        bar = _bar(len(futures), what, progress)
        try:
            for _ in as_completed(futures):
                bar.update(1)
        finally:
            bar.close()
        return client.gather(futures)

    return mapper


def run_replay(
    client,
    config: Config,
    sessions: Sequence[Path],
    out: Path,
    *,
    force: bool = False,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """Replay ``sessions`` on ``client``'s cluster into ``out/NAME`` (:func:`output_names`); the
    rows of the results table, in the order of ``sessions``, also written as ``out/results.csv``
    and ``out/results.json``."""
    from distributed import as_completed

    out.mkdir(parents=True, exist_ok=True)
    names = output_names(sessions)
    run = uuid.uuid4().hex[:8]  # keys of their own: a re-run in the same client is new work
    # the config goes with each task, not scattered: scattered data has no lineage, so a
    # worker killed while holding it failed every session (Dask: "lost scattered data, which
    # can't be recovered"); a task that carries it is simply run again elsewhere
    futures = {
        client.submit(
            replay_task, config, str(s), str(out / name), force, key=f"replay-{name}-{run}"
        ): i
        for i, (s, name) in enumerate(zip(sessions, names, strict=True))
    }
    rows: list[dict | None] = [None] * len(sessions)
    bar = _bar(len(futures), "sessions", progress)
    try:
        for future in as_completed(futures):
            i = futures[future]
            try:
                rows[i] = future.result()
            except Exception as exc:  # noqa: BLE001 - e.g. a task killed past Dask's retries
                rows[i] = _row(sessions[i], "failed", None, error=f"task: {one_line(exc)}")
            bar.update(1)
    finally:
        bar.close()
    done = [r for r in rows if r is not None]
    write_table(done, out)
    return done


def write_table(rows: Sequence[dict], out: Path) -> None:
    """``out/results.csv`` and ``out/results.json`` (the rows, :data:`COLUMNS`)."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=COLUMNS, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    (out / "results.csv").write_text(buf.getvalue(), encoding="utf-8")
    (out / "results.json").write_text(json.dumps(list(rows), indent=2) + "\n", encoding="utf-8")


def format_table(rows: Sequence[dict]) -> str:
    """The results as a text table, one line per session, then the totals."""

    def f(v, fmt=""):
        return "-" if v is None else format(v, fmt)

    lines = [
        f"{'session':<28} {'status':<8} {'frames':>6} {'places':>6} {'layouts':>7} "
        f"{'drops':>5} {'ms/frame':>8}  error"
    ]
    for r in rows:
        name = Path(r["session"]).name
        lines.append(
            f"{name[-28:]:<28} {r['status']:<8} {f(r['frames']):>6} {f(r['places']):>6} "
            f"{f(r['layouts']):>7} {f(r['dropped']):>5} {f(r['ms_per_frame'], '.1f'):>8}  "
            f"{r['error'] or ''}"
        )
    counts: dict[str, int] = {}
    for r in rows:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    frames = sum(r["frames"] or 0 for r in rows)
    lines.append(
        f"{len(rows)} sessions ("
        + ", ".join(f"{n} {k}" for k, n in sorted(counts.items()))
        + f"), {frames} frames"
    )
    return "\n".join(lines) + "\n"


__all__ = [
    "COLUMNS",
    "dask_mapper",
    "expand_sessions",
    "format_table",
    "open_client",
    "output_names",
    "replay_task",
    "run_replay",
    "worker_slots",
]

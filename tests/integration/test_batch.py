"""``omnihelm batch`` on Dask: the same replays, models and eval figures as the serial commands,
faults as a cluster has them (a corrupt session, a killed worker), re-runs, and the command
without Dask. Small forms: sessions of a few 160x120 frames, in-process clusters where they
can be; one test runs a scheduler and a worker as separate processes."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("distributed")

import cloudpickle  # noqa: E402
from distributed import Client, LocalCluster, WorkerPlugin  # noqa: E402

from device import batch  # noqa: E402
from device.cli import build_parser, main  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
#: summary.json keys that are timings (they differ run to run)
TIMINGS = ("latency_ms", "stage_ms", "wall_s", "out", "session")


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    """The configuration every run here uses: none but a tiny place model (160x120)."""
    from device.place_model import train_sim_model
    from pipeline.place import PlaceConfig
    from sim.session import default_calibration

    folder = tmp_path_factory.mktemp("fleet")
    model = folder / "place.npz"
    calibration = default_calibration("omni", (160, 120))
    train_sim_model(calibration, "omni", PlaceConfig(), frames=24, buildings=(2,)).save(model)
    values = {
        "OMNIHELM_CONFIG": str(folder / "none.toml"),
        "OMNIHELM_PIPELINE_PLACE_MODEL": str(model),
    }
    saved = {k: os.environ.get(k) for k in values}
    os.environ.update(values)
    yield folder
    for k, v in saved.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


@pytest.fixture(scope="module")
def sessions(env):
    """Three simulated sessions of 8 frames (three buildings: other places, other events)."""
    out = []
    for b in (1, 2, 3):
        path = env / f"walk{b}.mcap"
        argv = ["sim", "--building", str(b), "--frames", "8", "--fps", "4", "--size", "160x120"]
        assert main([*argv, "--no-range", "--out", str(path)]) == 0
        out.append(path)
    return out


@pytest.fixture(scope="module")
def serial(env, sessions):
    """``omnihelm replay`` of each session: its output folder."""
    outs = {}
    for s in sessions:
        out = env / "serial" / s.stem
        assert main(["replay", str(s), "--out", str(out), "--json"]) == 0
        outs[s.stem] = out
    return outs


@pytest.fixture(scope="module")
def client():
    with (
        (
            LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None)
        ) as cluster,
        Client(cluster) as c,
    ):
        yield c


def _config():
    from device.config import load_config

    return load_config({("sinks", "json"): False, ("sinks", "stdout"): False})


def _same_as_serial(out: Path, serial_out: Path) -> None:
    for name in ("events.jsonl", "trajectory.tum"):
        assert (out / name).read_bytes() == (serial_out / name).read_bytes(), name
    a, b = (json.loads((d / "summary.json").read_text()) for d in (out, serial_out))
    for key in TIMINGS:
        a.pop(key), b.pop(key)
    assert a == b


def test_batch_replay_is_replay_session_by_session(env, sessions, serial, client, capsys):
    bad = env / "corrupt.mcap"
    bad.write_bytes(os.urandom(2048))
    listing = env / "list.txt"
    listing.write_text("# the fleet\nwalk3.mcap\ncorrupt.mcap\n")
    items = batch.expand_sessions([str(sessions[0]), str(sessions[1]), str(listing)])
    assert [p.name for p in items] == ["walk1.mcap", "walk2.mcap", "walk3.mcap", "corrupt.mcap"]
    out = env / "batch"
    rows = batch.run_replay(client, _config(), items, out, progress=False)
    assert [r["status"] for r in rows] == ["replayed"] * 3 + ["failed"]
    assert rows[3]["error"] == f"session {bad}: not an MCAP file (bad magic bytes)"
    for s in sessions:
        _same_as_serial(out / s.stem, serial[s.stem])
    # the stages are built once per worker (2), not once per session (3)
    assert sum(bool(r["stages_built"]) for r in rows[:3]) <= 2
    assert all(r["frames"] == 8 and r["ms_per_frame"] > 0 for r in rows[:3])
    table = (out / "results.csv").read_text().splitlines()
    assert table[0].split(",")[:3] == ["session", "status", "frames"] and len(table) == 5

    # a re-run skips what is done (the corrupt one is tried again); --force redoes
    again = batch.run_replay(client, _config(), items, out, progress=False)
    assert [r["status"] for r in again] == ["skipped"] * 3 + ["failed"]
    assert [r["frames"] for r in again[:3]] == [r["frames"] for r in rows[:3]]
    forced = batch.run_replay(client, _config(), items[:1], out, force=True, progress=False)
    assert forced[0]["status"] == "replayed"
    _same_as_serial(out / "walk1", serial["walk1"])


class KillFirstTask(WorkerPlugin):
    """Kills its worker's process (SIGKILL) as the first replay task starts executing there,
    once in the whole cluster (a marker file says it was done)."""

    def __init__(self, marker: str) -> None:
        self.marker = marker

    def transition(self, key, start, finish, **kwargs):
        if finish == "executing" and str(key).startswith("replay-"):
            try:
                fd = os.open(self.marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                return
            os.write(fd, str(key).encode())
            os.close(fd)
            os.kill(os.getpid(), signal.SIGKILL)


def test_a_worker_killed_mid_task_is_retried_and_the_results_are_complete(env, sessions, serial):
    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the plugin, on the workers
    marker = env / "killed"
    out = env / "killed-batch"
    with (
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        Client(cluster) as c,
    ):
        c.register_plugin(KillFirstTask(str(marker)))
        rows = batch.run_replay(c, _config(), sessions, out, progress=False)
    assert marker.is_file()  # a worker was killed, during the task named there
    assert [r["status"] for r in rows] == ["replayed"] * 3
    for s in sessions:
        _same_as_serial(out / s.stem, serial[s.stem])


def test_stages_reused_give_the_events_of_fresh_ones(env, sessions, serial):
    """One set of slots through every session (a worker's), in another order."""
    for s in reversed(sessions):
        row = batch.replay_task(_config(), str(s), str(env / "one-thread" / s.stem))
        assert row["status"] == "replayed", row
        _same_as_serial(env / "one-thread" / s.stem, serial[s.stem])


def test_batch_train_writes_the_serial_model(env, sessions, client, capsys):
    from device.commands import train

    data = env / "dataset"
    argv = ["sim", "--building", "2", "--frames", "6", "--size", "160x120", "--out", str(data)]
    assert main(argv) == 0
    argv = ["train", "--session", str(sessions[0]), "--session", str(data), "--every", "2"]
    argv += ["--session", str(sessions[1])]
    assert main([*argv, "--out", str(env / "serial.npz")]) == 0
    args = build_parser("train").parse_args([*argv, "--out", str(env / "batch.npz")])
    args.mapper = batch.dask_mapper(client, progress=False)
    assert train.run(args) == 0
    assert (env / "batch.npz").read_bytes() == (env / "serial.npz").read_bytes()
    capsys.readouterr()


def test_batch_eval_layout_gives_the_serial_figures(client):
    from pipeline.eval.layout import LayoutEvalConfig
    from pipeline.eval.layout import run as evaluate

    cfg = LayoutEvalConfig(buildings=(1,), frames=6, size=(320, 240))
    serial_out = evaluate(cfg)
    batch_out = evaluate(cfg, mapper=batch.dask_mapper(client, progress=False))

    def figures(out):
        for mode in out["rows"].values():
            for row in mode:
                row.pop("ms")
        for mode in out["summary"].values():
            for row in mode:
                row.pop("median_ms")
        return out

    assert figures(batch_out) == figures(serial_out)
    assert serial_out["rows"]["estimated"]


def test_render_walk_on_the_cluster_gives_the_same_frames(client):
    import numpy as np

    from pipeline.eval.frames import render_walk
    from sim.session import SimOptions

    opts = SimOptions(building=3, walk="route", frames=10, size=(160, 120))
    a = render_walk("test", opts)
    b = render_walk("test", opts, mapper=batch.dask_mapper(client, progress=False))
    assert np.array_equal(a.images, b.images) and np.array_equal(
        a.gravity_cam, b.gravity_cam, equal_nan=True
    )


def test_without_dask_batch_says_how_to_install_it(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed fails
    assert main(["batch", "replay", "x.mcap", "--out", "o"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install 'omnihelm[cluster]'" in err[0]


def test_the_helmet_never_imports_dask():
    code = (
        "import sys, device.daemon, device.runtime, device.stages, device.cli, "
        "device.commands.run, device.commands.replay, device.commands.train\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed'))\n"
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True, timeout=300)


def test_batch_replay_against_a_scheduler_of_separate_processes(env, sessions, serial, capsys):
    dask = Path(sys.executable).with_name("dask")
    file = env / "scheduler.json"
    penv = dict(os.environ, PYTHONPATH=str(ROOT))
    scheduler = subprocess.Popen(
        [str(dask), "scheduler", "--host", "127.0.0.1", "--port", "0"]
        + ["--dashboard-address", "127.0.0.1:0", "--scheduler-file", str(file)],
        env=penv,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    worker = None
    try:
        worker = subprocess.Popen(
            [str(dask), "worker", "--scheduler-file", str(file), "--nworkers", "1"]
            + ["--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard"],
            env=penv,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        with Client(scheduler_file=str(file), timeout=120) as c:  # waits for the file
            c.wait_for_workers(1, timeout=300)
            address = c.scheduler.address
        out = env / "remote"
        argv = ["batch", "replay", *map(str, sessions[:2]), "--out", str(out), "--json"]
        assert main([*argv, "--scheduler", address]) == 0
        rows = json.loads(capsys.readouterr().out)
        assert [r["status"] for r in rows] == ["replayed", "replayed"]
        for s in sessions[:2]:
            _same_as_serial(out / s.stem, serial[s.stem])
    finally:
        for proc in (worker, scheduler):
            if proc is not None:
                proc.terminate()
                proc.wait(timeout=60)

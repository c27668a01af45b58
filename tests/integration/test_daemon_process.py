"""``omnihelm run`` / ``replay`` as processes and commands: sd_notify, signals while recording,
a stalled socket client, deterministic replay, corrupt sessions."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from device.cli import main
from hal.errors import RecordingError
from hal.recording import SessionReader

ROOT = Path(__file__).resolve().parents[2]
LIVE = "sim:?building=1&walk=route&frames=600&fps=10&size=160x120&rate=1"
UNPACED = "sim:?building=1&walk=route&frames=40&fps=10&size=160x120&rate=0"


def _env(tmp_path, **extra):
    env = dict(os.environ)
    env.update(
        OMNIHELM_CONFIG=str(tmp_path / "none.toml"),
        OMNIHELM_SPEECH_ENABLED="0",
        PYTHONPATH=str(ROOT),
        NOTIFY_SOCKET=str(tmp_path / "notify.sock"),
    )
    env.update(extra)
    return env


class Manager:
    """systemd's side of sd_notify: a datagram socket collecting the daemon's notifications."""

    def __init__(self, path: Path):
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(str(path))
        self.messages: list[dict[str, str]] = []

    def wait_for(self, key: str, count: int = 1, timeout: float = 120.0) -> None:
        end = time.monotonic() + timeout
        while sum(key in m for m in self.messages) < count:
            left = end - time.monotonic()
            if left <= 0:
                raise AssertionError(f"no {count} x {key} in {timeout} s: {self.messages[-5:]}")
            self.sock.settimeout(left)
            data = self.sock.recv(4096).decode()
            self.messages.append(dict(x.split("=", 1) for x in data.split("\n") if "=" in x))

    def close(self):
        self.sock.close()


def _start(tmp_path, *args, **env):
    manager = Manager(tmp_path / "notify.sock")
    proc = subprocess.Popen(
        [sys.executable, "-m", "device", "run", *args],
        cwd=ROOT,
        env=_env(tmp_path, **env),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    return proc, manager


@pytest.mark.slow
def test_sigterm_while_recording_leaves_a_complete_file_and_stalled_client_blocks_nothing(
    tmp_path,
):
    rec = tmp_path / "run.mcap"
    sock_path = tmp_path / "events.sock"
    proc, manager = _start(
        tmp_path,
        "--camera",
        LIVE,
        "--imu",
        LIVE,
        "--gps",
        LIVE,
        "--record",
        str(rec),
        "--socket",
        str(sock_path),
        "--json",
        OMNIHELM_PIPELINE_STAGES="",
    )
    try:
        manager.wait_for("READY")
        stalled = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        stalled.connect(str(sock_path))  # never reads
        manager.wait_for("WATCHDOG", 20)  # 20 frames processed with the stalled client on
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
        manager.wait_for("STOPPING", timeout=5)
    finally:
        if proc.poll() is None:
            proc.kill()
        manager.close()
    assert proc.returncode == 0, err.decode()
    assert "stopped: stopped by a signal" in err.decode()
    assert not sock_path.exists()  # removed at exit
    with SessionReader(rec) as reader:
        assert reader.complete and reader.damage is None
        topics = [m.topic for m in reader.messages()]
    assert topics.count("/camera/image/compressed") >= 20
    assert topics.count("/imu/data_raw") >= 100


@pytest.mark.slow
def test_sigkill_while_recording_leaves_a_readable_file(tmp_path):
    rec = tmp_path / "run.mcap"
    proc, manager = _start(
        tmp_path,
        "--camera",
        LIVE,
        "--imu",
        LIVE,
        "--gps",
        "",
        "--record",
        str(rec),
        OMNIHELM_PIPELINE_STAGES="",
    )
    try:
        manager.wait_for("READY")
        manager.wait_for("WATCHDOG", 20)
        # chunks are flushed every 0.5 s of the writer's time: on a loaded machine wait (with a
        # deadline) until a dozen frames are on disk, then kill
        deadline = time.monotonic() + 60
        while _frames_on_disk(rec) < 12 and time.monotonic() < deadline:
            time.sleep(0.2)
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
        manager.close()
    assert proc.returncode == -signal.SIGKILL
    with SessionReader(rec) as reader:
        assert not reader.complete
        frames = [m for m in reader.messages(errors="ignore") if m.topic.startswith("/camera")]
    # what was flushed before the kill is readable
    assert len(frames) >= 12
    seqs = [m.sequence for m in frames]
    assert seqs == sorted(seqs)


def _frames_on_disk(path) -> int:
    """Camera frames readable in a recording being written (0 while it has none)."""
    try:
        with SessionReader(path) as reader:
            return sum(m.topic.startswith("/camera") for m in reader.messages(errors="ignore"))
    except (RecordingError, OSError):  # not yet a readable file: nothing on disk
        return 0


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory):
    """A real place model for the 160x120 simulated camera (40 frames of building 2)."""
    from device.place_model import train_sim_model
    from pipeline.place import PlaceConfig
    from sim.session import default_calibration

    path = tmp_path_factory.mktemp("model") / "place.npz"
    calibration = default_calibration("omni", (160, 120))
    train_sim_model(calibration, "omni", PlaceConfig(), frames=40, buildings=(2,)).save(path)
    return path


@pytest.fixture(scope="module")
def session_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("session") / "walk.mcap"
    assert (
        main(
            ["record", "--camera", UNPACED, "--imu", UNPACED, "--gps", UNPACED, "--out", str(path)]
        )
        == 0
    )
    return path


def test_replay_gives_identical_events_twice(
    session_file, tiny_model, tmp_path, monkeypatch, capsys
):
    monkeypatch.setenv("OMNIHELM_CONFIG", str(tmp_path / "none.toml"))
    monkeypatch.setenv("OMNIHELM_PIPELINE_PLACE_MODEL", str(tiny_model))
    outs = []
    for run in range(2):
        out = tmp_path / f"replay{run}"
        assert main(["replay", str(session_file), "--out", str(out), "--json"]) == 0
        outs.append(out)
    capsys.readouterr()
    a, b = ((o / "events.jsonl").read_bytes() for o in outs)
    assert a == b
    events = [json.loads(x) for x in a.splitlines()]
    kinds = {e["type"] for e in events}
    assert "place" in kinds and "gps" in kinds and "health" not in kinds
    summary = json.loads((outs[0] / "summary.json").read_text())
    assert summary["frames"] == 40 and summary["dropped"] == 0
    assert summary["stage_ms"]["place"]["n"] == 40
    assert (outs[0] / "trajectory.tum").read_text() == (outs[1] / "trajectory.tum").read_text()
    if "pose" in kinds:  # with the odometry stage in this build
        rows = (outs[0] / "trajectory.tum").read_text().splitlines()
        assert len([r for r in rows if not r.startswith("#")]) == 40


def test_corrupt_session_is_exit_2_one_line(tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(os.urandom(4096))
    proc = subprocess.run(
        [sys.executable, "-m", "device", "replay", str(bad)],
        cwd=ROOT,
        env=_env(tmp_path),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f"omnihelm replay: error: session {bad}: not an MCAP file (bad magic bytes)"
    ]


def test_cut_session_replays_up_to_the_damage(session_file, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("OMNIHELM_CONFIG", str(tmp_path / "none.toml"))
    monkeypatch.setenv("OMNIHELM_PIPELINE_STAGES", "")
    from hal.camera import open_camera
    from hal.recording import SessionWriter

    small_chunks = tmp_path / "chunks.mcap"  # as a long live recording is: many chunks
    camera = open_camera(f"file://{session_file}?rate=0")
    with (
        camera,
        SessionWriter(small_chunks, calibration=camera.calibration, chunk_size=20_000) as writer,
    ):
        for frame in camera:
            writer.write_frame(frame)
    cut = tmp_path / "cut.mcap"
    data = small_chunks.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    assert main(["replay", str(cut), "--out", str(tmp_path / "out")]) == 0
    captured = capsys.readouterr()
    warnings = [x for x in captured.err.splitlines() if x.startswith("omnihelm replay: warning")]
    assert len(warnings) == 1 and str(cut) in warnings[0] and "replaying up to it" in warnings[0]
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert 0 < summary["frames"] < 40


def test_warm_up_builds_the_stages_and_exits(tiny_model, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("OMNIHELM_CONFIG", str(tmp_path / "none.toml"))
    monkeypatch.setenv("OMNIHELM_PIPELINE_PLACE_MODEL", str(tiny_model))
    monkeypatch.setenv("OMNIHELM_CAMERA", UNPACED)
    monkeypatch.setenv("OMNIHELM_IMU", "")
    monkeypatch.setenv("OMNIHELM_GPS", "")
    assert main(["warm-up"]) == 0
    out = capsys.readouterr().out
    assert "stage odometry: warm" in out and "stage place: warm" in out
    assert "stage layout: warm" in out and "warmed up in" in out


def test_without_its_model_the_simulated_helmet_starts_with_the_place_slot_empty(
    tmp_path, monkeypatch, capsys
):
    # nothing is trained on the start path: the daemon says which command makes the model
    monkeypatch.setenv("OMNIHELM_CONFIG", str(tmp_path / "none.toml"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "empty-cache"))
    monkeypatch.delenv("CACHE_DIRECTORY", raising=False)
    argv = ["run", "--camera", UNPACED, "--imu", "", "--gps", "", "--max-frames", "2"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "2 frames" in out
    assert "stage place: not run (no place model at " in out
    assert "make it with 'omnihelm train --sim --size 160x120'" in out
    assert not (tmp_path / "empty-cache").exists()


def test_bad_place_model_is_exit_2(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("OMNIHELM_CONFIG", str(tmp_path / "none.toml"))
    bad = tmp_path / "model.npz"
    bad.write_bytes(b"not a model")
    monkeypatch.setenv("OMNIHELM_PIPELINE_PLACE_MODEL", str(bad))
    assert main(["run", "--camera", UNPACED, "--imu", "", "--gps", "", "--max-frames", "2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(bad) in err[0]


def test_record_holds_sensors_and_results_for_foxglove(tiny_model, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("OMNIHELM_CONFIG", str(tmp_path / "none.toml"))
    monkeypatch.setenv("OMNIHELM_PIPELINE_PLACE_MODEL", str(tiny_model))
    rec = tmp_path / "out.mcap"
    assert (
        main(
            [
                "run",
                "--camera",
                UNPACED,
                "--imu",
                UNPACED,
                "--gps",
                UNPACED,
                "--record",
                str(rec),
                "--json",
            ]
        )
        == 0
    )
    events = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    with SessionReader(rec) as reader:
        assert reader.complete
        msgs = list(reader.messages())
    by_topic: dict[str, list] = {}
    for m in msgs:
        by_topic.setdefault(m.topic, []).append(m)
    assert len(by_topic["/camera/image/compressed"]) == 40
    assert len(by_topic["/imu/data_raw"]) > 700
    places = [e for e in events if e["type"] == "place"]
    recorded = [dict(m.message) for m in by_topic["/pipeline/place"]]
    assert all(isinstance(r.pop("category_index"), int) for r in recorded)  # for the plot panel
    assert recorded == places
    lines = by_topic["/pipeline/lines"]
    assert len(lines) == 40 and lines[0].schema == "foxglove.ImageAnnotations"
    drawn = [p for m in lines for p in m.message["points"]]
    # LINE_LIST (4), as the schema says: point pairs
    assert drawn and all(p["type"] == 4 and len(p["points"]) % 2 == 0 for p in drawn)
    assert len(by_topic["/tf"]) == 40  # world <- camera per pose, camera <- imu
    if any(e["type"] == "layout" and e.get("floor_polygon") for e in events):
        assert by_topic["/pipeline/floor"][0].schema == "foxglove.SceneUpdate"
    # every result of a frame on the frame's log time and stamp
    frame_time = {m.log_time: m.publish_time for m in by_topic["/camera/image/compressed"]}
    for topic in (
        "/tf",
        "/pipeline/pose",
        "/pipeline/lines",
        "/pipeline/place",
        "/pipeline/layout",
    ):
        for m in by_topic.get(topic, []):
            assert frame_time[m.log_time] == m.publish_time, topic
    image_stamps = [m.publish_time for m in by_topic["/camera/image/compressed"]]
    ann = lines[0].message["points"][0]["timestamp"] if lines[0].message["points"] else None
    if ann is not None:  # drawn over the image of the same stamp
        assert ann["sec"] * 10**9 + ann["nsec"] in image_stamps
    poses = by_topic.get("/pipeline/pose", [])
    if poses:  # with the odometry stage in this build
        assert poses[0].schema == "geometry_msgs/msg/PoseStamped"
        assert len(poses) == 40 and poses[0].message.header.frame_id == "world"

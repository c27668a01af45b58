"""device.retention: [record] keep_days and max_gb over the recordings' folder (the oldest removed
first, never the one being written, applied at the start and at most every prune_interval_min:
the clocks injected); and [record] images = false in both recorders."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from mcap.writer import Writer

from device.config import RecordConfig
from device.retention import DAY_S, GB, Retention, is_omnihelm_session, sessions, to_remove

NOW = 1_800_000_000.0  # wall clock of the test, s


def _session(
    folder: Path, name: str, age_days: float, size: int, library: str = "omnihelm-session/3"
) -> Path:
    """A session file: an MCAP start (magic and header, as the writer makes it), ``size`` bytes
    (sparse: the size counts, not the disk), ``age_days`` old."""
    path = folder / name
    with open(path, "wb") as fh:
        Writer(fh).start(profile="ros2", library=library)
        fh.truncate(max(size, fh.tell()))
    t = NOW - age_days * DAY_S
    os.utime(path, (t, t))
    return path


class _Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_old_sessions_go_first_and_the_current_one_never(tmp_path):
    old = _session(tmp_path, "a.mcap", 40, 10)
    oldest = _session(tmp_path, "b.mcap", 45, 10)
    recent = _session(tmp_path, "c.mcap", 2, 10)
    current = _session(tmp_path, "now.mcap", 50, 10)  # an old mtime: still the one being written
    (tmp_path / "notes.txt").write_text("not a session")
    _session(tmp_path, "x.txt", 90, 1)
    (tmp_path / "sub").mkdir()
    _session(tmp_path / "sub", "deep.mcap", 90, 1)
    retention = Retention(current, keep_days=30, max_gb=0, prune_interval_min=10, clock=lambda: NOW)
    assert retention.apply() == [oldest, old]
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "c.mcap",
        "notes.txt",
        "now.mcap",
        "sub",
        "x.txt",
    ]
    assert recent.exists() and (tmp_path / "sub" / "deep.mcap").exists()


def test_size_limit_removes_the_oldest_until_the_folder_fits(tmp_path):
    a = _session(tmp_path, "a.mcap", 3, int(0.8 * GB))
    b = _session(tmp_path, "b.mcap", 2, int(0.8 * GB))
    _session(tmp_path, "c.mcap", 1, int(0.8 * GB))
    current = _session(tmp_path, "d.mcap", 0, int(0.5 * GB))
    found = sessions(tmp_path)
    assert [s.path.name for s in found] == ["a.mcap", "b.mcap", "c.mcap", "d.mcap"]
    gone = to_remove(found, keep_days=0, max_gb=2.0, current=current, now=NOW)
    assert [s.path for s in gone] == [a, b]  # 2.9 GB -> 1.3 GB
    # the one being written alone over the limit: every other goes, it stays
    gone = to_remove(found, keep_days=0, max_gb=0.1, current=current, now=NOW)
    assert current not in [s.path for s in gone] and len(gone) == 3
    # 0 and 0: no limit at all
    assert to_remove(found, keep_days=0, max_gb=0, current=current, now=NOW) == []


def test_applied_at_most_every_interval_and_removal_errors_skipped(tmp_path):
    current = _session(tmp_path, "now.mcap", 0, 10)
    mono = _Clock()
    removed: list[Path] = []

    def remove(path: Path) -> None:
        if path.name == "locked.mcap":
            raise PermissionError(13, "Permission denied")
        removed.append(path)
        path.unlink()

    retention = Retention.of(
        current,
        RecordConfig(keep_days=1, max_gb=0, prune_interval_min=10),
        clock=lambda: NOW,
        monotonic=mono,
        remove=remove,
    )
    assert retention.apply() == []
    stale = _session(tmp_path, "stale.mcap", 5, 10)
    _session(tmp_path, "locked.mcap", 6, 10)
    mono.t = 599.0
    assert retention.due() == [] and stale.exists()  # 10 min not passed
    mono.t = 600.0
    assert retention.due() == [stale] and removed == [stale]
    assert (tmp_path / "locked.mcap").exists()  # logged, skipped
    assert retention.removed == [stale]


def test_the_daemon_recorder_keeps_no_image_with_images_false(tmp_path):
    from device.recorder import ResultsRecorder
    from device.work import FrameWork
    from hal.recording import SessionWriter
    from hal.types import Frame, ImuSample

    mono = _Clock()
    current = tmp_path / "s.mcap"
    old = _session(tmp_path, "old.mcap", 40, 10)
    writer = SessionWriter(current)
    retention = Retention(
        current, keep_days=30, max_gb=0, prune_interval_min=1, clock=lambda: NOW, monotonic=mono
    )
    retention.apply()
    assert not old.exists()
    recorder = ResultsRecorder(writer, images=False, retention=retention)
    late = _session(tmp_path, "late.mcap", 31, 10)  # aged past the limit during the recording
    for k in range(3):
        mono.t = 30.0 * k
        frame = Frame(np.zeros((8, 8), np.uint8), k, 1_000 + k)
        imu = [ImuSample(t_host_ns=900 + k, gyro=(0.0, 0.0, 0.0), accel=(0.0, 0.0, 9.8))]
        event = {"type": "place", "t_ns": 1_000 + k, "category": "corridor", "confidence": 0.9}
        recorder(FrameWork(frame=frame, imu=tuple(imu), events=[event]))
    writer.close()
    assert not late.exists()  # the second due() (60 s) removed it
    topics = dict(writer.counts)
    assert "/pipeline/place" in topics and topics["/pipeline/place"] == 3
    assert not any("image" in t for t in topics), topics
    assert any("imu" in t for t in topics), topics


def test_omnihelm_record_writes_no_frame_with_images_false(tmp_path):
    from device.commands.record import record_session
    from hal.recording import SessionWriter
    from hal.recording import schemas as sch
    from tests.unit.test_record_merge import MS, Synthetic, frame, imu

    old = _session(tmp_path, "old.mcap", 3, int(1.5 * GB))
    current = tmp_path / "s.mcap"
    writer = SessionWriter(current)
    retention = Retention(
        current, keep_days=0, max_gb=1.0, prune_interval_min=10, clock=lambda: NOW
    )
    devices = {
        "camera": Synthetic(frame, 10, 33 * MS, realtime=False),
        "imu": Synthetic(imu, 50, 5 * MS, realtime=False, offset=1),
    }
    for d in devices.values():
        d.open()
    summary = record_session(devices, writer, images=False, retention=retention)
    writer.close()
    assert summary.read == {"camera": 10, "imu": 50}
    assert sch.TOPIC_IMAGE not in summary.messages and summary.messages[sch.TOPIC_IMU] == 50
    assert not old.exists()  # 1.5 GB over the 1 GB limit: removed from the loop's first turn


def test_only_omnihelm_sessions_are_candidates(tmp_path):
    """An MCAP file of another tool, or a file that only ends in .mcap, is never a session: a
    folder shared with other recordings loses nothing but omnihelm's old sessions."""
    ours = _session(tmp_path, "ours.mcap", 40, 10)
    foreign = _session(tmp_path, "rosbag.mcap", 40, 10, library="mcap-ros2-support 0.5")
    (tmp_path / "notes.mcap").write_text("not an mcap file")
    assert is_omnihelm_session(ours) and not is_omnihelm_session(foreign)
    assert not is_omnihelm_session(tmp_path / "notes.mcap")
    assert [s.path.name for s in sessions(tmp_path)] == ["ours.mcap"]
    found = sessions(tmp_path)
    gone = to_remove(found, keep_days=30, max_gb=0, current=None, now=NOW)
    assert [s.path.name for s in gone] == ["ours.mcap"]

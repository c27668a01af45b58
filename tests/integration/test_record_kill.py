"""Power loss: a recording process killed with SIGKILL loses at most the last second.

A child process runs the real record loop (``device.commands.record.record_session``: one thread
per device, bounded buffers, the real ``SessionWriter``) on synthetic devices that produce samples
at a fixed rate (30 Hz frames of 160x120 noise, 200 Hz IMU, 5 Hz GPS), stamped with the host's
monotonic clock. Each device writes its last sample's number and stamp into a small shared file
(an ``mmap``: it survives the SIGKILL, the kernel's page cache holds it), and so does the writer
for the last sample it was given. Once 3 s of frames are made the parent sends SIGKILL, then reads
the file back: every sample up to its last one is there, frames bit-identical, and the loss is
measured in the recording's own clock: the stamp of the last sample made before the kill minus the
stamp of the last one in the file (what was still queued for the writer plus what it had not
flushed yet).

Not the parent's wall time: on a loaded machine the kill comes late after a wait, or the child's
threads did not run, and that time is no data lost. Frames of 160x120, not 320x240: at load 15-17
on 2 cores the writer thread did not keep up with 30 fps of 320x240 noise (its PNG), fell up to
1 s behind (its buffer full) and the loss was that backlog (1.3 s once), a matter of the machine's
CPU share and not of the file's crash safety; at 160x120 it stays within 0.13 s of the devices.
"""

from __future__ import annotations

import os
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hal.errors import RecordingError
from hal.recording import SessionCamera, SessionGps, SessionImu, SessionReader

ROOT = Path(__file__).resolve().parents[2]

CHILD = r"""
import mmap, os, struct, sys, time
import numpy as np
from device.commands.record import record_session
from hal.camera.base import Camera
from hal.gps.base import Gps
from hal.imu.base import Imu
from hal.recording import SessionWriter
from hal.types import Frame, GpsFix, ImuSample


#: per device (its slot): the number and host stamp of the last sample made, two int64; then
#: (slots 3-5) the same of the last sample given to the writer
MADE = mmap.mmap(os.open(sys.argv[2], os.O_RDWR), 96)


class Paced:
    period_ns = 0
    slot = 0
    def _open(self):
        self.n = 0
        self.next_ns = time.monotonic_ns()
    def _close(self):
        pass
    def _read(self, timeout):
        wait = (self.next_ns - time.monotonic_ns()) / 1e9
        if timeout is not None and wait > timeout:
            time.sleep(timeout)
            return None
        if wait > 0:
            time.sleep(wait)
        self.next_ns += self.period_ns
        t = time.monotonic_ns()
        sample = self.make(self.n, t)
        struct.pack_into("<qq", MADE, 16 * self.slot, self.n, t)
        self.n += 1
        return sample


class Cam(Paced, Camera):
    period_ns = 33_333_333
    def make(self, n, t):
        image = np.random.default_rng(n).integers(0, 256, (120, 160), dtype=np.uint8)
        return Frame(image, n, t, t + 7)


class Accel(Paced, Imu):
    period_ns = 5_000_000
    slot = 1
    def make(self, n, t):
        return ImuSample((n * 1e-3, 0.0, 0.0), (0.0, 0.0, 9.81), t, n * 5_000_000, 35.0)


class Nav(Paced, Gps):
    period_ns = 200_000_000
    slot = 2
    def make(self, n, t):
        return GpsFix(t, lat=48.0 + n * 1e-6, lon=11.0, mode=3, sats=n, sentences=("$GPGGA*00",))


devices = {"camera": Cam(), "imu": Accel(), "gps": Nav()}
for d in devices.values():
    d.open()
class Writer(SessionWriter):
    def write_frame(self, frame):
        struct.pack_into("<qq", MADE, 48, frame.seq, frame.t_host_ns)
        return super().write_frame(frame)

    def write_imu(self, sample):
        struct.pack_into("<qq", MADE, 64, round(sample.t_device_ns / 5_000_000), sample.t_host_ns)
        return super().write_imu(sample)

    def write_gps(self, fix):
        struct.pack_into("<qq", MADE, 80, fix.sats, fix.t_host_ns)
        return super().write_gps(fix)


record_session(devices, Writer(sys.argv[1]))
"""


#: the slots of the child's shared file
MADE_SLOTS = ("camera", "imu", "gps")


def _made(path: Path, given: bool = False) -> dict[str, tuple[int, int]]:
    """The child's shared file: per device, (number, host stamp) of its last sample made (or
    ``given`` to the writer), or (-1, 0) before its first."""
    raw = path.read_bytes()
    out = {}
    for k, name in enumerate(MADE_SLOTS):
        n, t = struct.unpack_from("<qq", raw, 16 * (k + (3 if given else 0)))
        out[name] = (n, t) if t else (-1, 0)
    return out


def test_sigkill_loses_less_than_one_second(tmp_path, capsys):
    out, made_path = tmp_path / "killed.mcap", tmp_path / "made"
    made_path.write_bytes(bytes(2 * 16 * len(MADE_SLOTS)))
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(out), str(made_path)], cwd=ROOT)
    try:
        # 3 s of the recording's own clock: 90 frames made (a frame waits for its time, so
        # the 90th is at least 89 periods after the first); 60 s only guards against a hang
        until = time.monotonic() + 60.0
        while _made(made_path)["camera"][0] < 90:
            assert child.poll() is None, f"the recorder ended with status {child.returncode}"
            assert time.monotonic() < until, f"no 90 frames made in 60 s: {_made(made_path)}"
            time.sleep(0.05)
        os.kill(child.pid, signal.SIGKILL)
    finally:
        child.kill()
        child.wait(10)
    assert child.returncode == -signal.SIGKILL
    made, given = _made(made_path), _made(made_path, given=True)  # the child is dead: final

    with SessionReader(out) as reader:
        assert not reader.complete
    with pytest.raises(RecordingError, match="killed.mcap"):  # the cut is reported...
        with SessionReader(out) as reader:
            for _ in reader.messages(decode=False):
                pass
    frames = _replay(SessionCamera(out, rate=0))  # ...and everything before it replays
    imu = _replay(SessionImu(out, rate=0))
    fixes = _replay(SessionGps(out, rate=0))

    losses, queued = {}, {}
    for name, samples, key in (
        ("camera", frames, lambda f: f.seq),
        ("imu", imu, lambda s: round(s.t_device_ns / 5_000_000)),
        ("gps", fixes, lambda g: g.sats),
    ):
        assert [key(s) for s in samples] == list(range(len(samples))), f"{name}: a gap"
        last_n, last_ns = made[name]
        assert len(samples) <= last_n + 1  # nothing in the file that was not made
        losses[name] = (last_ns - samples[-1].t_host_ns) / 1e9
        queued[name] = (last_ns - given[name][1]) / 1e9  # made, not yet given to the writer
    for f in frames[:: max(1, len(frames) // 5)]:  # bit-identical frames
        want = np.random.default_rng(f.seq).integers(0, 256, (120, 160), dtype=np.uint8)
        assert np.array_equal(f.image, want) and f.t_device_ns == f.t_host_ns + 7
    assert all(s.temperature == 35.0 for s in imu)
    # every sample made more than 1 s before the last one made is there: the file's last one
    # is less than 1 s older than the last made (GPS comes every 0.2 s: its own period is added
    # to the bound, as its last sample in the file can be that much before the cut)
    assert losses["camera"] < 1.0 and losses["imu"] < 1.0 and losses["gps"] < 1.2, (losses, queued)
    with capsys.disabled():
        print(
            f"\nSIGKILL after {(made['camera'][1] - frames[0].t_host_ns) / 1e9:.2f} s of"
            " recording: "
            + ", ".join(f"{k} {v:.3f} s lost ({queued[k]:.3f} queued)" for k, v in losses.items())
            + f" ({len(frames)} frames, {len(imu)} IMU, {len(fixes)} fixes recovered)"
        )


def _replay(device) -> list:
    with device:
        return list(device)


SIM = "sim:?frames=8&fps=8&size=160x120&rate=0"


def test_sim_session_recorded_and_replayed_through_file_is_identical(tmp_path, capsys):
    """``omnihelm record`` of the sim: backends, replayed through the file: backends."""
    import json

    from device.cli import main
    from hal.camera import open_camera
    from hal.gps import open_gps
    from hal.imu import open_imu

    out = tmp_path / "sim.mcap"
    # devices open at the same time share the sim's host-clock origin: these "live" twins make
    # the recorded t_host_ns comparable
    live = {"imu": open_imu(SIM), "gps": open_gps(SIM), "camera": open_camera(SIM)}
    for device in live.values():
        device.open()
    argv = ["record", "--imu", SIM, "--gps", SIM, "--camera", SIM, "--out", str(out), "--json"]
    status = main(argv)
    summary = json.loads(capsys.readouterr().out)
    live_samples = {kind: _replay(device) for kind, device in live.items()}
    assert status == 0 and summary["dropped"] == {} and summary["faults"] == {}, summary
    replay = f"file://{out}?rate=0"
    recorded_imu = _replay(open_imu(replay))
    recorded_gps = _replay(open_gps(replay))
    live_imu, live_gps = live_samples["imu"], live_samples["gps"]
    assert recorded_imu == live_imu and len(live_imu) > 100
    assert recorded_gps == live_gps and len(live_gps) > 0
    recorded_frames, live_frames = _replay(open_camera(replay)), live_samples["camera"]
    assert len(recorded_frames) == len(live_frames) == 8
    for got, want in zip(recorded_frames, live_frames, strict=True):
        assert np.array_equal(got.image, want.image) and got.image.dtype == np.uint8
        assert (got.seq, got.t_host_ns, got.t_device_ns) == (
            want.seq,
            want.t_host_ns,
            want.t_device_ns,
        )
    with SessionReader(out) as reader:
        assert reader.complete and reader.calibration_toml is not None


def test_record_command_stops_cleanly_on_sigterm(tmp_path):
    """``omnihelm record`` (a real process) ends on SIGTERM with a complete file and a summary."""
    import json

    from hal.recording import SessionWriter
    from hal.types import Frame

    src, out = tmp_path / "src.mcap", tmp_path / "out.mcap"
    rng = np.random.default_rng(3)
    with SessionWriter(src) as writer:
        for i in range(30):
            image = rng.integers(0, 256, (48, 64), dtype=np.uint8)
            writer.write_frame(Frame(image, i, 10**9 + i * 33_333_333, None))
    cmd = [sys.executable, "-m", "device.cli", "record", "--camera", f"file://{src}?rate=0.2"]
    child = subprocess.Popen(
        cmd + ["--out", str(out), "--json"], cwd=ROOT, stdout=subprocess.PIPE, text=True
    )
    try:
        # a 5 s replay, interrupted once it records: a fixed sleep would signal a child still
        # importing on a loaded machine (before its handler is set, so SIGTERM kills it)
        _wait_for_first_chunk(out, child, timeout=30.0)
        child.send_signal(signal.SIGTERM)
        stdout, _ = child.communicate(timeout=20)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait(10)
    assert child.returncode == 0
    summary = json.loads(stdout)
    with SessionReader(out) as reader:
        assert reader.complete and reader.damage is None
        seqs = [m.sequence for m in reader.messages()]
    assert 0 < len(seqs) < 30 and seqs == list(range(len(seqs)))
    assert summary["messages"] == {"/camera/image/compressed": len(seqs)}


def _wait_for_first_chunk(path: Path, child: subprocess.Popen, timeout: float) -> None:
    """Return once ``path`` holds a readable message: ``omnihelm record`` sets its signal
    handlers right after it creates the file, and flushes its first chunk 0.5 s later."""
    until = time.monotonic() + timeout
    while time.monotonic() < until:
        assert child.poll() is None, f"record ended early with status {child.returncode}"
        try:
            with SessionReader(path) as reader:
                if next(reader.messages(decode=False, errors="ignore"), None) is not None:
                    return
        except RecordingError:  # not created yet, or its header not written yet
            pass
        time.sleep(0.05)
    raise AssertionError(f"{path}: no message recorded within {timeout} s")

"""file: backends of the IMU (CSV tables, sessions) and of the GPS (NMEA logs, sessions)."""

from __future__ import annotations

import datetime as dt
import json
import math
import time

import pytest

from device.cli import main
from hal.gps import open_gps
from hal.imu import open_imu
from hal.imu.file import load_imu_csv
from hal.types import GpsFix, ImuSample
from tests.fakes import fake_clock

G = 9.80665


def imu_cli(capsys, *args: str) -> list[dict]:
    assert main(["imu", *args, "--json"]) == 0
    return [json.loads(line) for line in capsys.readouterr().out.splitlines()]


def test_real_imu_csv_in_si_units(shared_data, capsys):
    path = shared_data / "imu" / "sensor_data.csv"
    rows = [line.split(",") for line in path.read_text().splitlines()[1:6]]
    got = imu_cli(capsys, "--source", f"file://{path}?rate=0", "--count", "5")
    assert len(got) == 5
    for row, sample in zip(rows, got, strict=True):
        assert sample["t_ns"] == round(float(row[0]) * 1e9) == sample["t_device_ns"]
        assert sample["gyro"] == pytest.approx([float(x) * math.pi / 180 for x in row[1:4]])
        assert sample["accel"] == pytest.approx([float(x) * G for x in row[4:7]])
        assert sample["temperature"] is None
    assert 9.7 < got[0]["accel"][2] < 9.9  # at rest, z up: +1 g


def test_whole_real_file_reads_to_its_end(shared_data):
    t_ns, gyro, accel, temp = load_imu_csv(shared_data / "imu" / "sensor_data.csv")
    assert t_ns.shape == (13514,) and gyro.shape == accel.shape == (13514, 3) and temp is None
    with open_imu(f"file://{shared_data}/imu/sensor_data.csv?rate=0") as imu:
        assert sum(1 for _ in imu) == 13514


OURS = (
    "t_ns,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z,temperature\n"
    "0,0.1,-0.2,0.3,0.0,0.0,9.81,25.5\n"
    "5000000,0.11,-0.21,0.31,0.01,0.02,9.8,25.6\n"
    "10000000,0.12,-0.22,0.32,0.02,0.03,9.79,25.7\n"
)


def test_our_csv_layout(tmp_path, capsys):
    path = tmp_path / "imu.csv"
    path.write_text(OURS)
    got = imu_cli(capsys, "--source", f"file://{path}?rate=0")
    assert [s["t_ns"] for s in got] == [0, 5_000_000, 10_000_000]
    assert got[1]["gyro"] == [0.11, -0.21, 0.31] and got[1]["accel"] == [0.01, 0.02, 9.8]
    assert got[2]["temperature"] == 25.7


def test_recorded_pace_and_read_timeout(tmp_path, monkeypatch):
    clock = fake_clock.install(monkeypatch)  # the pace clock: the schedule is checked exactly
    # 0, then 200, 220, ... 280 ms
    times = [0] + [200_000_000 + k * 20_000_000 for k in range(5)]
    rows = "".join(f"{t},0,0,0,0,0,9.8\n" for t in times)
    path = tmp_path / "imu.csv"
    path.write_text("t_ns,gx,gy,gz,ax,ay,az\n" + rows)
    with open_imu(f"file://{path}?rate=1") as imu:
        start = clock()
        assert imu.read(1.0).t_host_ns == 0
        assert imu.read(0.001) is None  # the next one is due in 200 ms: the timeout runs out
        assert clock() - start == pytest.approx(0.001)
        handed = []
        for _ in range(5):
            assert imu.read(1.0) is not None
            handed.append(clock() - start)
        with pytest.raises(EOFError):
            imu.read(1.0)
    # each at its time in the table, at recorded pace
    assert handed == pytest.approx([0.2, 0.22, 0.24, 0.26, 0.28])
    slept = len(clock.slept)
    with open_imu(f"file://{path}?rate=0") as fast:
        assert len(list(fast)) == 6
    assert len(clock.slept) == slept  # not paced: no wait at all


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("a,b,c\n1,2,3\n", "is not an IMU table; expected t_ns,gyro_x"),
        ("", "empty"),
        (OURS + "15000000,0.1,oops,0.3,0,0,9.8,25\n", "line 5: expected 8 numbers"),
        (OURS + "1,0,0,0,0,0,9.8,25\n", "line 5: time goes backwards"),
    ],
    ids=["header", "empty", "bad-number", "backwards"],
)
def test_bad_csv_is_one_clear_line(tmp_path, capsys, text, message):
    path = tmp_path / "imu.csv"
    path.write_text(text)
    assert main(["imu", "--source", f"file://{path}", "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""  # nothing half-loaded
    err = captured.err.strip()
    assert err.count("\n") == 0 and str(path) in err and message in err


def test_missing_file_and_unknown_option(tmp_path, capsys):
    assert main(["imu", "--source", f"file://{tmp_path}/none.csv"]) == 2  # bad input
    assert "no such file" in capsys.readouterr().err
    with pytest.raises(ValueError, match="unknown option"):
        open_imu(f"file://{tmp_path}/x.csv?speed=2")


@pytest.mark.parametrize("opener", [open_imu, open_gps], ids=["imu", "gps"])
def test_two_slash_file_uri_is_refused_not_read_from_another_path(opener):
    # file://data/imu.csv parses as host "data", path "/imu.csv": never open /imu.csv silently
    with pytest.raises(ValueError, match=r"'file://data/imu.csv': expected file:///absolute"):
        opener("file://data/imu.csv")


# ---------------------------------------------------------------------------- sessions
def _session(tmp_path):
    from hal.recording.writer import SessionWriter

    path = tmp_path / "s.mcap"
    samples = [
        ImuSample(
            (0.01 * k, -0.02, 0.03), (0.1, 0.2, 9.8), 1_000_000_000 + k * 5_000_000, None, 30.0
        )
        for k in range(4)
    ]
    fixes = [
        GpsFix(
            t_host_ns=1_000_000_000 + k * 1_000_000_000,
            utc=dt.datetime(2026, 12, 13, 3, 0, k, tzinfo=dt.UTC),
            lat=48.1,
            lon=11.5,
            alt=520.0,
            mode=3,
            sats=9,
            hdop=0.9,
        )
        for k in range(2)
    ]
    with SessionWriter(path) as writer:
        for s in samples:
            writer.write_imu(s)
        for f in fixes:
            writer.write_gps(f)
    return path, samples, fixes


def test_imu_and_gps_from_a_recorded_session(tmp_path, capsys):
    path, samples, fixes = _session(tmp_path)
    got = imu_cli(capsys, "--source", f"file://{path}?rate=0")
    assert [s["t_ns"] for s in got] == [s.t_host_ns for s in samples]
    assert [s["gyro"] for s in got] == [list(s.gyro) for s in samples]
    assert all(s["temperature"] == 30.0 for s in got)
    assert main(["gps", "--source", f"file://{path}?rate=0", "--json"]) == 0
    gps = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [g["utc"] for g in gps] == ["2026-12-13T03:00:00.000Z", "2026-12-13T03:00:01.000Z"]
    assert gps[0]["mode"] == 3 and gps[0]["sats"] == 9 and gps[0]["alt"] == 520.0


# ---------------------------------------------------------------------------- NMEA logs
def test_nmea_log_at_its_pace(shared_data, monkeypatch):
    log = shared_data / "nmea" / "ublox-lea-4s.log"
    clock = fake_clock.install(monkeypatch)  # the pace clock
    with open_gps(f"file://{log}?rate=20") as gps:  # 1 s epochs at 20x: 50 ms apart
        start = clock()
        fixes = list(gps)
        elapsed = clock() - start
    timed = [f for f in fixes if f.utc is not None]
    span = (timed[-1].utc - timed[0].utc).total_seconds()
    assert span == 3.0 and elapsed == pytest.approx(span / 20)


def test_gps_command_count_duration_and_text(shared_data, capsys):
    log = shared_data / "nmea" / "ublox-8.log"
    assert main(["gps", "--source", f"file://{log}?rate=0", "--count", "2", "--json"]) == 0
    lines = capsys.readouterr().out.splitlines()
    first = json.loads(lines[0])
    assert len(lines) == 2 and set(first) >= {"utc", "lat", "lon", "alt", "mode", "sats", "hdop"}
    assert first["utc"] == "2017-01-10T00:09:41.000Z" and first["mode"] == 3
    assert main(["gps", "--source", f"file://{log}?rate=0", "--count", "1"]) == 0
    assert capsys.readouterr().out.startswith("2017-01-10T00:09:41.000Z 3D")
    start = time.monotonic()
    assert main(["gps", "--source", f"file://{log}?rate=1", "--duration", "0.3"]) == 0
    # the duration ended it, not the log (71 s at its pace); generous: a loaded machine
    assert time.monotonic() - start < 10.0
    assert main(["gps", "--source", f"file://{log}", "--count", "0"]) == 2
    assert "--count 0" in capsys.readouterr().err


def test_simulator_imu_csv_round_trip(tmp_path, capsys):
    """The simulator's own writer (sim/dataset.py) -> file: backend -> the same samples."""
    from types import SimpleNamespace

    import numpy as np

    from sim.dataset import write_imu_csv
    from sim.imu import simulate_imu
    from sim.walk import rotation_trajectory

    trajectory, _ = rotation_trajectory(np.zeros(3), 3)
    series = simulate_imu(trajectory, rate_hz=200.0, t_end=0.2, seed=3)
    path = tmp_path / "imu.csv"
    write_imu_csv(SimpleNamespace(imu=series), path)
    got = imu_cli(capsys, "--source", f"file://{path}?rate=0")
    assert [s["t_ns"] for s in got] == series.t_ns.tolist()
    assert np.allclose([s["gyro"] for s in got], series.gyro, rtol=1e-8, atol=1e-12)
    assert np.allclose([s["accel"] for s in got], series.accel, rtol=1e-8, atol=1e-12)

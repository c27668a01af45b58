"""Errors as the README promises: exit 2 and ONE line on stderr naming the thing for bad input,
exit 1 for a runtime fault (a device failing mid-read, a full disk). One test per case of
issue 7 item 5 (the mirror ring's are with ``calib ring``)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from device.cli import main
from hal.errors import DeviceIOError, SourceError

ROOT = Path(__file__).resolve().parents[2]


def one_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def nmea(body: str) -> str:
    checksum = 0
    for ch in body:
        checksum ^= ord(ch)
    return f"${body}*{checksum:02X}\r\n"


@pytest.mark.parametrize("command", ["gps", "imu", "record"])
@pytest.mark.parametrize("what", ["missing", "directory"])
def test_missing_file_or_directory_is_bad_input(tmp_path, capsys, command, what):
    path = tmp_path / "none.dat" if what == "missing" else tmp_path
    uri = f"file://{path}?rate=0"
    if command == "record":
        argv = ["record", "--imu", uri, "--out", str(tmp_path / "o.mcap")]
    else:
        argv = [command, "--source", uri]
    assert main(argv) == 2
    line = one_line(capsys)
    assert line.startswith(f"omnihelm {command}: error: ") and str(path) in line
    assert ("no such file" in line.lower()) if what == "missing" else ("directory" in line)


def test_record_camera_missing_folder_is_bad_input(tmp_path, capsys):
    argv = ["record", "--camera", f"file://{tmp_path}/frames", "--out", str(tmp_path / "o.mcap")]
    assert main(argv) == 2
    line = one_line(capsys)
    assert "no such file or folder" in line and f"{tmp_path}/frames" in line
    assert not (tmp_path / "o.mcap").exists()  # nothing half-made


def test_imu_csv_that_is_not_text_names_the_file(tmp_path, capsys):
    path = tmp_path / "imu.csv"
    path.write_bytes(b"t_ns,gx,gy,gz,ax,ay,az\n" + bytes(range(128, 256)) * 4)
    assert main(["imu", "--source", f"file://{path}?rate=0"]) == 2
    line = one_line(capsys)
    assert str(path) in line and "not a text CSV" in line


def test_runtime_os_error_is_exit_1(tmp_path):
    # a full disk while printing (stdout is /dev/full): a runtime fault, not bad input
    path = tmp_path / "imu.csv"
    path.write_text("t_ns,gx,gy,gz,ax,ay,az\n" + "".join(f"{i},0,0,0,0,0,9.8\n" for i in range(99)))
    with open("/dev/full", "w") as full:
        done = subprocess.run(
            [sys.executable, "-m", "device", "imu", "--source", f"file://{path}?rate=0", "--json"],
            cwd=ROOT,
            stdout=full,
            stderr=subprocess.PIPE,
            text=True,
            timeout=60,
        )
    err = done.stderr.strip().splitlines()
    assert done.returncode == 1, done.stderr
    assert len(err) == 1 and "No space left on device" in err[0]


def test_runtime_os_error_from_a_device_is_exit_1(monkeypatch, capsys):
    from device.commands import imu as imu_command

    def failing(args):
        raise OSError(5, "Input/output error", "/dev/i2c-1")

    monkeypatch.setattr(imu_command, "run", failing)
    assert main(["imu", "--source", "i2c:///dev/i2c-1"]) == 1
    assert "Input/output error" in one_line(capsys)


def test_nmea_source_of_pure_garbage_is_bad_input(tmp_path, capsys):
    path = tmp_path / "noise.nmea"
    path.write_bytes(np.random.default_rng(1).integers(0, 256, 4000, dtype=np.uint8).tobytes())
    assert main(["gps", "--source", f"file://{path}?rate=0", "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0] and "no valid NMEA epoch" in err[0]
    assert "bad sentences skipped" in err[0]


def test_nmea_bad_sentences_are_counted_on_stderr(tmp_path, capsys):
    good = nmea("GPRMC,120000.00,A,4807.0380,N,01131.0000,E,0.5,54.7,191120,,,A")
    path = tmp_path / "log.nmea"
    path.write_text(good + "$GPRMC,120001.00,A,48*00\r\n" + "garbage line\r\n")
    assert main(["gps", "--source", f"file://{path}?rate=0", "--json"]) == 0
    captured = capsys.readouterr()
    assert len(captured.out.splitlines()) == 1
    err = captured.err.strip().splitlines()
    assert err == [f"omnihelm gps: warning: file://{path}?rate=0: 2 bad NMEA sentences skipped"]


def test_empty_nmea_log_says_so(tmp_path, capsys):
    path = tmp_path / "empty.nmea"
    path.write_text("")
    assert main(["gps", "--source", f"file://{path}?rate=0"]) == 0
    assert "no NMEA sentence" in one_line(capsys)


def _folder_with_a_truncated_jpeg(tmp_path: Path) -> Path:
    folder = tmp_path / "frames"
    folder.mkdir()
    rng = np.random.default_rng(2)
    for i in range(4):
        image = cv2.GaussianBlur(rng.integers(0, 256, (48, 64), dtype=np.uint8), (9, 9), 3)
        cv2.imwrite(str(folder / f"{i}.jpg"), image)
    data = (folder / "2.jpg").read_bytes()
    (folder / "2.jpg").write_bytes(data[: int(len(data) * 0.7)])  # a copy cut short
    return folder


def test_truncated_jpeg_is_refused_naming_the_file(tmp_path):
    from hal.camera import open_camera

    folder = _folder_with_a_truncated_jpeg(tmp_path)
    with open_camera(f"file://{folder}?rate=0") as cam:
        assert [cam.read().seq for _ in range(2)] == [0, 1]
        with pytest.raises(DeviceIOError, match=r"image 2 .*2\.jpg does not decode.*truncated"):
            cam.read()


def test_truncated_jpeg_is_skipped_with_a_warning_and_counted(tmp_path, capsys, caplog):
    folder = _folder_with_a_truncated_jpeg(tmp_path)
    out = tmp_path / "o.mcap"
    argv = ["record", "--camera", f"file://{folder}?rate=0&skip_bad=1", "--out", str(out)]
    assert main([*argv, "--json"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["read"] == {"camera": 3}
    warnings = [r.getMessage() for r in caplog.records if "2.jpg" in r.getMessage()]
    assert len(warnings) == 1 and "truncated" in warnings[0] and "skipped (1 so far)" in warnings[0]


def test_whole_jpeg_with_trailing_bytes_or_a_thumbnail_is_not_truncated(tmp_path):
    from hal.camera import open_camera

    folder = _folder_with_a_truncated_jpeg(tmp_path)
    (folder / "2.jpg").unlink()
    data = (folder / "1.jpg").read_bytes()
    (folder / "1.jpg").write_bytes(data + b"\x00\x00TRAILER")  # a camera's trailer after EOI
    # an APP1 segment holding a whole thumbnail (its own EOI) before the main image's scans...
    thumb = (folder / "0.jpg").read_bytes()
    app1 = b"\xff\xe1" + (len(thumb) + 2).to_bytes(2, "big") + thumb
    (folder / "3.jpg").write_bytes(data[:2] + app1 + data[2:])
    with open_camera(f"file://{folder}?rate=0") as cam:
        assert [cam.read().seq for _ in range(3)] == [0, 1, 2]
    # ...does not make the main image whole when it is cut
    (folder / "3.jpg").write_bytes((data[:2] + app1 + data[2:])[: len(app1) + len(data) // 2])
    with open_camera(f"file://{folder}?rate=0") as cam:
        cam.read(), cam.read()
        with pytest.raises(DeviceIOError, match=r"3\.jpg does not decode.*truncated"):
            cam.read()


def test_truncated_jpeg_without_skip_bad_ends_that_device_with_exit_1(tmp_path, capsys):
    folder = _folder_with_a_truncated_jpeg(tmp_path)
    out = tmp_path / "o.mcap"
    argv = ["record", "--camera", f"file://{folder}?rate=0", "--out", str(out), "--json"]
    assert main(argv) == 1  # a device fault: the recording keeps what came before it
    summary = json.loads(capsys.readouterr().out)
    assert summary["read"] == {"camera": 2} and "2.jpg" in summary["faults"]["camera"]


def test_source_error_is_a_value_error_and_a_device_init_error():
    from hal.errors import DeviceInitError

    assert issubclass(SourceError, ValueError) and issubclass(SourceError, DeviceInitError)


CAMERA_TOML = """[camera]
model = "omni"
size = {size}
xi = 1.3217
focal = [346.85, 346.78]
center = [644.54, 520.33]
distortion = {distortion}
"""


@pytest.mark.parametrize(
    "size, distortion, match",
    [
        ("[99999999, 99999999]", "[0.0731, 0.0754, 0.0006, -0.001]",
         r"key 'size': expected at most 32768 pixels per side, got \[99999999, 99999999\]"),
        ("[1280, 1024]", "[1e300, 1e300, 0, 0]",
         r"key 'distortion': expected coefficients that keep the model usable over the image"),
        ("[1280, 1024]", "[-5.0, 0, 0, 0]",
         r"key 'distortion': expected coefficients that keep the model usable .* only \d+% of"),
        ("[1280, 1024]", "[nan, 0, 0, 0]", r"key 'camera.distortion': expected .*finite"),
    ],
)  # fmt: skip
def test_calib_show_refuses_an_absurd_size_or_distortion(tmp_path, capsys, size, distortion, match):
    path = tmp_path / "calibration.toml"
    path.write_text(CAMERA_TOML.format(size=size, distortion=distortion))
    assert main(["calib", "show", str(path)]) == 2
    line = one_line(capsys)
    assert str(path) in line
    assert re.search(match, line), line
    assert main(["calib", "bench", str(path)]) == 2  # never a 142 PiB allocation
    assert str(path) in one_line(capsys)


def test_calib_show_keeps_a_strong_but_usable_distortion(tmp_path, capsys):
    path = tmp_path / "calibration.toml"
    path.write_text(CAMERA_TOML.format(size="[1280, 1024]", distortion="[-0.3, 0.1, 0, 0]"))
    assert main(["calib", "show", str(path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["distortion"] == [-0.3, 0.1, 0.0, 0.0]


@pytest.mark.parametrize(
    "argv",
    [
        ["lines", "IMG", "--calib", "CALIB"],
        ["layout", "IMG", "--calib", "CALIB", "--camera-height", "1.7"],
        ["match", "IMG", "IMG"],
        ["sim", "--building", "1"],
    ],
)
@pytest.mark.parametrize(
    "out, needle",
    [
        ("x.jpgg", "cannot write '.jpgg' images; expected .png or .jpg"),
        ("x", "cannot write a name without an extension"),
        ("none/x.png", "no folder"),
    ],
)
def test_an_image_to_write_is_checked_before_the_work(tmp_path, capsys, argv, out, needle):
    # the files are not even read: the output is checked first (exit 2, one line, no traceback)
    option = "--preview" if argv[0] == "sim" else "--overlay"
    target = str(tmp_path / out)
    argv = [a.replace("IMG", str(tmp_path / "a.png")).replace("CALIB", "c.toml") for a in argv]
    assert main([*argv, option, target]) == 2
    line = one_line(capsys)
    assert line.startswith(f"omnihelm {argv[0]}: error: {option} {target}: ") and needle in line

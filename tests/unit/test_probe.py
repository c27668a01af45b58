"""``omnihelm probe``: on this machine, and on a fake /dev + /sys tree with fake buses and ports."""

from __future__ import annotations

import errno
import glob
import json
import sys
from types import SimpleNamespace

import pytest

from device.cli import main
from hal.probe import (
    list_audio,
    list_depthai,
    list_i2c,
    list_serial,
    list_v4l2,
    probe_all,
    query_capture,
)
from tests.fakes import fake_depthai

MXID = "14442C10D13EABCE00"


def test_probe_json_on_this_machine(capfd):
    assert main(["probe", "--json"]) == 0
    out, err = capfd.readouterr()
    found = json.loads(out)  # stdout is exactly one JSON document, SDK chatter went to stderr
    assert set(found) == {"v4l2", "depthai", "i2c", "serial", "input", "audio", "notes"}
    # what is there is listed, nothing more (this container has no camera, board or I2C bus)
    assert [n["path"] for n in found["v4l2"]] == sorted(
        p for p in glob.glob("/dev/video*") if p[len("/dev/video") :].isdigit()
    )
    assert [b["path"] for b in found["i2c"]] == sorted(
        p for p in glob.glob("/dev/i2c-*") if p[len("/dev/i2c-") :].isdigit()
    )
    from serial.tools import list_ports

    assert [p["device"] for p in found["serial"]] == sorted(p.device for p in list_ports.comports())
    assert all(p["uri"] == f"serial://{p['device']}" for p in found["serial"])
    assert isinstance(found["depthai"], list)


def test_probe_text_on_this_machine(capsys):
    assert main(["probe"]) == 0
    out = capsys.readouterr().out
    for header in ("V4L2 video nodes:", "DepthAI boards:", "I2C buses:", "Serial ports:"):
        assert header in out


class FakeBus:
    """An I2C bus answering ``read_byte_data`` from a {address: {register: value}} map."""

    def __init__(self, chips):
        self.chips = chips
        self.reads = []
        self.closed = False

    def read_byte_data(self, address, register, force=None):
        self.reads.append((address, register))
        if self.chips.get(address) == "busy":
            raise OSError(errno.EBUSY, "Device or resource busy")
        if address not in self.chips:
            raise OSError(errno.EREMOTEIO, "Remote I/O error")
        return self.chips[address][register]

    def write_byte_data(self, *args, **kwargs):
        raise AssertionError("a probe must not write to a device")

    def close(self):
        self.closed = True


@pytest.fixture
def fake_tree(tmp_path):
    dev, sysfs = tmp_path / "dev", tmp_path / "sys"
    (dev / "v4l" / "by-id").mkdir(parents=True)
    for name in ("video10", "video0", "video1", "videoX"):
        (dev / name).write_bytes(b"")
        (sysfs / name).mkdir(parents=True)
    (sysfs / "video0" / "name").write_text("HD USB Camera\n")
    (sysfs / "video1" / "name").write_text("HD USB Camera\n")
    (sysfs / "video10" / "name").write_text("bcm2835-isp\n")
    (dev / "v4l" / "by-id" / "usb-HD_Camera-video-index0").symlink_to("../../video0")
    for name in ("i2c-1", "i2c-20", "i2c-3"):
        (dev / name).write_bytes(b"")
    return dev, sysfs


def test_v4l2_nodes_with_names_links_and_capture(fake_tree):
    dev, sysfs = fake_tree
    caps = {"video0": True, "video1": False, "video10": None}
    nodes = list_v4l2(dev, sysfs, querycap=lambda path: caps[path.rsplit("/", 1)[1]])
    assert [n["path"] for n in nodes] == [str(dev / f"video{i}") for i in (0, 1, 10)]
    assert nodes[0] == {
        "path": str(dev / "video0"),
        "name": "HD USB Camera",
        "capture": True,
        "by_id": [str(dev / "v4l" / "by-id" / "usb-HD_Camera-video-index0")],
        "uri": f"v4l2://{dev}/video0",
    }
    assert nodes[1]["capture"] is False and nodes[2]["name"] == "bcm2835-isp"


def test_i2c_buses_report_the_answering_imu_and_the_unopenable_bus(fake_tree):
    dev, _ = fake_tree
    buses = {}

    def open_bus(path):
        name = path.rsplit("/", 1)[1]
        if name == "i2c-20":
            raise OSError(errno.EACCES, "Permission denied")
        chips = {"i2c-1": {0x68: {0x75: 0x70}}, "i2c-3": {0x69: {0x75: 0x12}}}[name]
        buses[name] = FakeBus(chips)
        return buses[name]

    notes = []
    found = list_i2c(dev, open_bus, notes)
    assert [b["path"] for b in found] == [str(dev / n) for n in ("i2c-1", "i2c-3", "i2c-20")]
    assert found[0]["imus"] == [
        {"address": "0x68", "chip": "MPU-6500", "uri": f"i2c://{dev}/i2c-1?address=0x68"}
    ]
    assert found[1]["imus"] == []  # something answers at 0x69, but not an MPU-6050 family chip
    assert found[2] == {"path": str(dev / "i2c-20"), "imus": [], "error": "Permission denied"}
    assert any("i2c-20" in n and "'i2c' group" in n for n in notes)
    assert buses["i2c-1"].reads == [(0x68, 0x75), (0x69, 0x75)]  # one WHO_AM_I read per address
    assert all(b.closed for b in buses.values())


def test_serial_ports_with_usb_ids():
    ports = [
        SimpleNamespace(
            device="/dev/ttyACM0",
            description="u-blox GNSS receiver",
            hwid="USB VID:PID=1546:01A8",
            vid=0x1546,
            pid=0x01A8,
            serial_number=None,
            manufacturer="u-blox AG",
            product="GNSS receiver",
        ),
        SimpleNamespace(
            device="/dev/ttyS0",
            description="n/a",
            hwid="n/a",
            vid=None,
            pid=None,
            serial_number=None,
            manufacturer=None,
            product=None,
        ),
    ]
    found = list_serial(lambda: ports)
    assert found[0]["uri"] == "serial:///dev/ttyACM0" and found[0]["vid"] == 0x1546
    assert found[1]["description"] is None and found[1]["device"] == "/dev/ttyS0"


def test_depthai_boards_from_the_fake_sdk_and_a_missing_sdk(monkeypatch):
    dai = fake_depthai.make([fake_depthai.Board(MXID)])
    boards = list_depthai(dai)
    assert boards[0]["device_id"] == MXID
    assert (
        boards[0]["uri"] == f"depthai://{MXID}" and boards[0]["imu_uri"] == f"depthai-imu://{MXID}"
    )
    monkeypatch.setitem(sys.modules, "depthai", None)
    notes = []
    assert list_depthai(None, notes) == [] and "DepthAI SDK is not importable" in notes[0]


def test_probe_all_on_the_fake_tree(fake_tree):
    dev, sysfs = fake_tree
    found = probe_all(
        dev,
        sysfs,
        querycap=lambda path: True,
        dai_module=fake_depthai.make([]),
        open_bus=lambda path: FakeBus({}),
        serial_lister=lambda: [],
        asound_root=_fake_asound(dev),
        which=lambda name: f"/usr/bin/{name}",
    )
    json.dumps(found, allow_nan=False)
    assert len(found["v4l2"]) == 3 and found["depthai"] == [] and found["serial"] == []
    assert [b["imus"] for b in found["i2c"]] == [[], [], []] and found["notes"] == []


def test_cli_with_fake_roots(fake_tree, capsys):
    dev, sysfs = fake_tree
    assert main(["probe", "--dev-root", str(dev), "--sys-root", str(sysfs)]) == 0
    out = capsys.readouterr().out
    assert f"{dev}/video0  HD USB Camera" in out
    # a regular file is no V4L2 node and no I2C adapter: the real ioctls say so, nothing breaks
    assert "[not queried]" in out
    assert f"{dev}/i2c-1: cannot open (Inappropriate ioctl for device)" in out


def test_query_capture_on_non_devices(tmp_path):
    plain = tmp_path / "video0"
    plain.write_bytes(b"")
    assert query_capture(str(plain)) is None  # ENOTTY
    assert query_capture(str(tmp_path / "absent")) is None


# ------------------------------------------------------------------ issue 12: delivered rates
def test_measure_rates_of_a_camera_a_board_and_an_i2c_imu(fake_tree, monkeypatch):
    """probe streams what it found: the V4L2 camera's one-buffer mode delivers half its 30 fps,
    the BNO08x board's IMU runs its accelerometer at 250 Hz and its calibrated gyroscope at
    100 Hz for the default 200, the MPU-6500 converts at 200 Hz."""
    import hal.camera.v4l2 as v4l2
    from hal.depthai_board import DepthAISession
    from hal.imu import mpu6050 as mpu
    from hal.probe import measure_rates
    from tests.fakes.fake_i2c import FakeClock, FakeI2CAdapter, FakeMpu6050
    from tests.unit.test_camera_v4l2 import FakeCapture, _bgr

    dev, sysfs = fake_tree
    fake = FakeCapture([_bgr(i) for i in range(40)])
    monkeypatch.setattr(v4l2, "CAPTURE_FACTORY", lambda path, api: fake)
    dai = fake_depthai.make([fake_depthai.Board(MXID, imu="BNO086")])
    monkeypatch.setitem(sys.modules, "depthai", dai)
    clock = FakeClock()
    monkeypatch.setattr(mpu, "CLOCK", clock)
    monkeypatch.setattr(mpu, "SLEEP", clock.sleep)
    chip = FakeMpu6050([((0, 0, 0), (0, 0, 9.8), 25.0)] * 400, who_am_i=0x70, clock=clock)
    FakeI2CAdapter(str(dev / "i2c-1"), {0x68: chip}).install(monkeypatch)
    imu_uri = f"i2c://{dev}/i2c-1?address=0x68"
    found = {
        "v4l2": [
            {"uri": f"v4l2://{dev}/video0?buffers=1", "capture": True},
            {"uri": f"v4l2://{dev}/video1", "capture": False},
        ],  # fmt: skip
        "depthai": [{"uri": f"depthai://{MXID}", "imu_uri": f"depthai-imu://{MXID}"}],
        "i2c": [{"path": str(dev / "i2c-1"), "imus": [{"uri": imu_uri}]}],
        "notes": [],
    }
    measure_rates(found, 1.0, i2c=True)
    json.dumps(found, allow_nan=False)
    cam = found["v4l2"][0]["rates"]
    assert cam["mode_fps"] == 30.0 and cam["delivered_fps"] == pytest.approx(15.0, rel=1e-3)
    assert "rates" not in found["v4l2"][1]  # not a capture node: not opened
    board = found["depthai"][0]["rates"]
    assert board["delivered_fps"] == pytest.approx(30.0, rel=1e-3)
    assert board["imu_rate_hz"] == pytest.approx(100.0, rel=1e-3)
    assert board["accel_rate_hz"] == pytest.approx(250.0, rel=1e-3)
    imu = found["i2c"][0]["imus"][0]["rates"]
    assert imu["chip"] == "MPU-6500" and imu["chip_rate_hz"] == 200.0
    assert imu["read_rate_hz"] == pytest.approx(200.0, rel=0.02) and imu["skipped"] == 0
    assert found["notes"] == [] and DepthAISession._registry == {}


def test_a_device_that_cannot_open_gets_a_rate_error(fake_tree):
    from hal.probe import measure_rates

    dev, _ = fake_tree
    found = {"v4l2": [{"uri": f"v4l2://{dev}/video7", "capture": True}], "notes": []}
    measure_rates(found, 0.5)
    assert found["v4l2"][0]["rates"] is None
    assert "no such device" in found["v4l2"][0]["rate_error"]
    assert found["notes"] and "rates not measured" in found["notes"][0]


def test_cli_open_i2c_needs_measure(capsys):
    assert main(["probe", "--open-i2c"]) == 2
    assert "--open-i2c: expected together with --measure" in capsys.readouterr().err


def test_cli_streams_a_camera_only_with_measure(fake_tree, monkeypatch, capsys):
    """A plain probe lists; --measure opens the capture node and prints its delivered rate."""
    import hal.camera.v4l2 as v4l2
    import hal.probe as probe
    from tests.unit.test_camera_v4l2 import FakeCapture, _bgr

    dev, sysfs = fake_tree
    opened = []

    def factory(path, api):
        opened.append(path)
        return FakeCapture([_bgr(i) for i in range(40)])

    monkeypatch.setattr(v4l2, "CAPTURE_FACTORY", factory)
    real = probe.probe_all
    is_capture = {"querycap": lambda path: path.endswith("video0")}  # the node is a file here
    monkeypatch.setattr(probe, "probe_all", lambda *a, **kw: real(*a, **is_capture, **kw))
    roots = ["--dev-root", str(dev), "--sys-root", str(sysfs)]
    assert main(["probe", "--json", *roots]) == 0
    plain = json.loads(capsys.readouterr().out)
    assert opened == [] and "rates" not in plain["v4l2"][0]
    assert main(["probe", "--json", "--measure", *roots]) == 0
    measured = json.loads(capsys.readouterr().out)
    assert opened == [f"{dev}/video0"]
    rates = measured["v4l2"][0]["rates"]
    assert rates["mode_fps"] == 30.0 and rates["delivered_fps"] == pytest.approx(30.0, rel=1e-3)


def test_a_booted_board_is_not_opened():
    from hal.probe import measure_rates

    def no_open(uri):
        raise AssertionError(f"{uri} opened")

    found = {"depthai": [{"uri": f"depthai://{MXID}", "state": "X_LINK_BOOTED"}], "notes": []}
    measure_rates(found, open_camera=no_open, open_imu=no_open)
    assert found["depthai"][0]["rates"] is None
    assert "in use by another program" in found["depthai"][0]["rate_error"]


def test_an_imu_held_by_a_kernel_driver_is_listed_as_busy(fake_tree):
    dev, _ = fake_tree
    notes = []
    found = list_i2c(dev, lambda path: FakeBus({0x68: "busy"}), notes)
    assert found[0]["imus"] == [
        {"address": "0x68", "chip": None, "busy": True, "uri": f"i2c://{dev}/i2c-1?address=0x68"}
    ]
    assert any("kernel driver" in n for n in notes)


def _fake_asound(dev):
    """A /proc/asound with one card (two playback nodes, one capture node) beside ``dev``."""
    asound = dev.parent / "asound"
    asound.mkdir(exist_ok=True)
    (asound / "cards").write_text(
        " 0 [Headphones     ]: bcm2835_headpho - bcm2835 Headphones\n"
        "                      bcm2835 Headphones\n"
    )
    (dev / "snd").mkdir(exist_ok=True)
    for name in ("pcmC0D0p", "pcmC0D1p", "pcmC0D0c", "controlC0"):
        (dev / "snd" / name).touch()
    return asound


def test_audio_outputs_and_speech_programs(tmp_path):
    dev = tmp_path / "dev"
    dev.mkdir()
    asound = _fake_asound(dev)
    notes = []
    found = list_audio(asound, dev, notes, which=lambda n: None if n == "pw-play" else f"/b/{n}")
    assert [(o["path"].rsplit("/", 1)[1], o["output"]) for o in found["outputs"]] == [
        ("pcmC0D0p", "plughw:CARD=Headphones,DEV=0"),
        ("pcmC0D1p", "plughw:CARD=Headphones,DEV=1"),
    ]
    assert found["outputs"][0]["name"] == "bcm2835_headpho - bcm2835 Headphones"
    assert found["programs"] == {"espeak-ng": "/b/espeak-ng", "aplay": "/b/aplay", "pw-play": None}
    assert notes == []
    none = list_audio(tmp_path / "nowhere", dev, notes, which=lambda n: None)
    assert none["outputs"] == [] and any("no ALSA sound card" in n for n in notes)
    assert any("apt-get install espeak-ng" in n for n in notes)

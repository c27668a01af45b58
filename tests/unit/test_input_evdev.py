"""hal.input: the kernel's input_event layout read from a pipe, a file and device nodes."""

from __future__ import annotations

import errno
import os
import struct

import pytest

from device.config import SupervisorConfig
from device.supervisor import OK, REOPENING, SupervisedDevice
from hal.errors import DeviceInitError, DeviceIOError, DriverNotAvailableError
from hal.input import open_input
from hal.input.codes import EV_KEY, EV_SYN, KEYS, SYN_REPORT, key_code, key_name
from hal.input.evdev import EVENT, EvdevInput, pack_event, unpack_events

PLAY = KEYS["KEY_PLAYPAUSE"]


def _press(code, value, t_ns):
    """A key event and its SYN_REPORT, as the kernel queues them."""
    return pack_event(EV_KEY, code, value, t_ns) + pack_event(EV_SYN, SYN_REPORT, 0, t_ns)


def test_the_layout_is_the_kernels_64_bit_one():
    # struct timeval (2 x 8) + u16 type + u16 code + s32 value, no padding
    assert EVENT.size == 24 == struct.calcsize("qqHHi")
    raw = struct.pack("qqHHi", 12, 345_678, EV_KEY, 164, 1)
    assert pack_event(EV_KEY, 164, 1, 12_345_678_000) == raw
    (event,), rest = unpack_events(raw + raw[:5], t_host_ns=7)
    assert (event.type, event.code, event.value) == (EV_KEY, 164, 1)
    assert event.t_device_ns == 12_345_678_000 and event.t_host_ns == 7
    assert rest == raw[:5]


def test_negative_values_keep_their_sign():
    (event,), _ = unpack_events(pack_event(3, 0, -200, 0), 0)
    assert event.value == -200


@pytest.fixture
def fifo(tmp_path):
    path = tmp_path / "button"
    os.mkfifo(path)
    return path


def test_a_pipe_of_events_is_read_whole_even_when_cut(fifo):
    dev = open_input(str(fifo))
    assert isinstance(dev, EvdevInput)
    with dev:
        w = os.open(fifo, os.O_WRONLY)
        try:
            data = _press(PLAY, 1, 5_000_000_000)
            os.write(w, data[:30])  # one whole event and 6 bytes of the next
            first = dev.read(1.0)
            assert (first.type, first.code, first.value) == (EV_KEY, PLAY, 1)
            assert first.t_device_ns == 5_000_000_000
            assert dev.read(0) is None  # the cut event waits for its rest
            os.write(w, data[30:])
            second = dev.read(1.0)
            assert (second.type, second.code) == (EV_SYN, SYN_REPORT)
        finally:
            os.close(w)
        with pytest.raises(DeviceIOError, match="ready but empty"):
            dev.read(1.0)  # the writer went away: a disconnect


def test_a_file_of_events_ends_with_eof(tmp_path):
    path = tmp_path / "events.bin"
    path.write_bytes(_press(PLAY, 1, 1) + _press(PLAY, 0, 2))
    with open_input(f"evdev://{path}") as dev:
        events = list(dev)
    assert [(e.type, e.value) for e in events] == [(EV_KEY, 1), (EV_SYN, 0), (EV_KEY, 0), (0, 0)]


def test_a_missing_device_says_what_to_check(tmp_path):
    dev = open_input(str(tmp_path / "event9"))
    with pytest.raises(DeviceInitError, match="no such device.*omnihelm probe") as info:
        dev.open()
    assert info.value.errno == errno.ENOENT


@pytest.mark.skipif(os.geteuid() == 0, reason="root opens any file")
def test_a_device_the_user_may_not_open_names_the_group(tmp_path):
    path = tmp_path / "event0"
    path.write_bytes(b"")
    path.chmod(0)
    with pytest.raises(DeviceInitError, match="input group"):
        open_input(str(path)).open()


def test_a_character_device_that_is_no_event_device_is_refused():
    # /dev/null is a character device: EVIOCGNAME fails with ENOTTY, a real ioctl
    with pytest.raises(DeviceInitError, match="not an input event device") as info:
        open_input("/dev/null").open()
    assert info.value.errno == errno.ENOTTY


def test_a_directory_is_refused(tmp_path):
    with pytest.raises(DeviceInitError, match="not an event device"):
        open_input(str(tmp_path)).open()


@pytest.mark.parametrize(
    ("uri", "message"),
    [("evdev:///dev/input/event0?speed=2", "unknown option"), ("evdev:", "no device path")],
)
def test_bad_uris(uri, message):
    with pytest.raises(ValueError, match=message):
        open_input(uri)


def test_unknown_scheme():
    with pytest.raises(DriverNotAvailableError, match="expected one of evdev:"):
        open_input("hid:///dev/hidraw0")


@pytest.mark.parametrize(
    ("text", "code"), [("KEY_PLAYPAUSE", 164), ("key_volumeup", 115), ("0x100", 256), ("28", 28)]
)
def test_key_names_and_numbers(text, code):
    assert key_code(text) == code


def test_bad_keys():
    with pytest.raises(ValueError, match="not a key name"):
        key_code("KEY_PLAYPAUZE")
    with pytest.raises(ValueError, match="1..767"):
        key_code("0")
    assert key_name(164) == "KEY_PLAYPAUSE" and key_name(700) == "700"


class Clock:
    def __init__(self):
        self.t = 10.0

    def __call__(self):
        return self.t

    def sleep(self, s):
        self.t += s


def test_the_supervisor_reopens_a_button_that_went_away(fifo):
    """A quiet button is not a failure (no silence limit), an unplug is: it is reopened."""
    clock = Clock()
    errors = []
    config = SupervisorConfig(silence_s=float("inf"), max_failures=0, backoff_initial_s=0.5)
    dev = SupervisedDevice(
        "button",
        lambda: open_input(str(fifo)),
        config,
        clock=clock,
        sleep=clock.sleep,
        on_error=lambda kind, message: errors.append(message),
    )
    dev.open()
    w = os.open(fifo, os.O_WRONLY)
    os.write(w, _press(PLAY, 1, 1))
    assert dev.read(1.0).code == PLAY
    clock.t += 3600.0  # an hour without a press
    assert dev.read(1.0).type == EV_SYN and dev.state == OK
    os.close(w)
    assert dev.read(1.0) is None
    assert dev.state == REOPENING and "ready but empty" in errors[0]
    w = os.open(fifo, os.O_RDWR)  # the bridge is back (O_RDWR: no reader needed to open)
    try:
        assert dev.read(1.0) is None  # waits out the backoff on the fake clock, reopens
        assert dev.state == OK
        os.write(w, _press(PLAY, 0, 2))
        assert dev.read(1.0).value == 0
    finally:
        os.close(w)
        dev.close()


def test_probe_lists_buttons_and_rumble_motors(tmp_path, capsys):
    from device.commands.probe import format_text
    from hal.probe import list_inputs

    dev, sysfs = tmp_path / "dev", tmp_path / "sys"
    (dev / "input" / "by-id").mkdir(parents=True)

    def node(n, name, key="", ff=""):
        caps = sysfs / f"event{n}" / "device" / "capabilities"
        caps.mkdir(parents=True)
        (sysfs / f"event{n}" / "device" / "name").write_text(name + "\n")
        (caps / "key").write_text(key + "\n")
        (caps / "ff").write_text(ff + "\n")
        (dev / "input" / f"event{n}").write_bytes(b"")

    # the kernel's bitmaps: hex C longs (64 bits here), most significant first
    media = (1 << 164) | (1 << 115) | (1 << 114) | (1 << 163)
    words = [(media >> (64 * i)) & (2**64 - 1) for i in range(3)][::-1]
    node(10, "USB media button", " ".join(f"{w:x}" for w in words))
    node(2, "vibrator", "0", "10000 0")  # FF_RUMBLE (0x50): bit 16 of the second word
    node(3, "lid switch", "0")
    (dev / "input" / "by-id" / "usb-Media_Button-event-kbd").symlink_to(dev / "input" / "event10")
    (dev / "omnihelm-button").symlink_to(dev / "input" / "event10")
    found = list_inputs(dev, sysfs)
    assert [f["path"] for f in found] == [f"{dev}/input/event2", f"{dev}/input/event10"]
    vib, button = found
    assert vib["rumble"] and vib["keys"] == 0 and not vib["button"]
    assert button["media_keys"] == [
        "KEY_PLAYPAUSE",
        "KEY_VOLUMEUP",
        "KEY_VOLUMEDOWN",
        "KEY_NEXTSONG",
    ]
    assert button["button"] and button["by_id"] == [f"{dev}/input/by-id/usb-Media_Button-event-kbd"]
    assert button["uri"] == f"evdev://{dev}/input/event10"
    text = format_text(
        {"v4l2": [], "depthai": [], "i2c": [], "serial": [], "input": found, "notes": []}
    )
    assert "event10  USB media button  [KEY_PLAYPAUSE, KEY_VOLUMEUP" in text
    assert "= /dev/omnihelm-button" in text and "vibrator  [0 keys, rumble]" in text

"""device.wearer_input: commands, key tables, press decoding, and a button through a pipe."""

from __future__ import annotations

import os

import pytest

from device.wearer_input import (
    QUEUE_SIZE,
    Command,
    InputConfig,
    PressDecoder,
    WearerInput,
    parse_command,
    parse_key_map,
)
from hal.device import Device
from hal.input import open_input
from hal.input.base import InputEvent
from hal.input.codes import EV_KEY, EV_SYN, KEYS, SYN_DROPPED, SYN_REPORT
from hal.input.evdev import pack_event

PLAY, UP, DOWN, NEXT = (
    KEYS[k] for k in ("KEY_PLAYPAUSE", "KEY_VOLUMEUP", "KEY_VOLUMEDOWN", "KEY_NEXTSONG")
)
S = 1_000_000_000


class FakeAnnouncer:
    """Records the calls the commands make (the Announcer's six methods)."""

    def __init__(self):
        self.calls: list[tuple] = []

    def repeat(self):
        self.calls.append(("repeat",))

    def where_am_i(self):
        self.calls.append(("where_am_i",))

    def mute(self):
        self.calls.append(("mute",))

    def unmute(self):
        self.calls.append(("unmute",))

    def volume(self, delta):
        self.calls.append(("volume", delta))

    def verbosity(self, delta):
        self.calls.append(("verbosity", delta))


@pytest.mark.parametrize(
    ("line", "command"),
    [
        ("repeat", Command("repeat")),
        ("  WHERE \r\n", Command("where")),
        ("mute", Command("mute")),
        ("unmute", Command("unmute")),
        ("volume +1", Command("volume", 1)),
        ("volume -3", Command("volume", -3)),
        ("verbose -1", Command("verbose", -1)),
    ],
)
def test_commands_parse(line, command):
    assert parse_command(line) == command
    assert parse_command(str(command)) == command


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ("louder", "unknown command 'louder'; expected one of: repeat, where"),
        ("", "unknown command"),
        ("repeat twice", "takes no argument"),
        ("volume 1", r"expected volume \+N or volume -N"),
        ("volume up", r"expected volume \+N"),
        ("verbose +11", "1..10"),
        ("volume +0", "1..10"),
    ],
)
def test_bad_commands_say_what_is_expected(line, message):
    with pytest.raises(ValueError, match=message):
        parse_command(line)


def test_every_command_calls_its_method():
    fake = FakeAnnouncer()
    wearer = WearerInput(fake, clock=lambda: 5)
    for line in ("repeat", "where", "mute", "unmute", "volume +2", "verbose -1"):
        assert wearer.submit_line(line) is None
    events = wearer.drain()
    assert fake.calls == [
        ("repeat",),
        ("where_am_i",),
        ("mute",),
        ("unmute",),
        ("volume", 2),
        ("verbosity", -1),
    ]
    assert events[4] == {"type": "command", "t_ns": 5, "command": "volume +2", "source": "socket"}
    assert wearer.drain() == []


def test_a_full_queue_refuses_and_a_failing_announcer_is_an_event():
    class Broken(FakeAnnouncer):
        def repeat(self):
            raise RuntimeError("speaker gone")

    wearer = WearerInput(Broken(), clock=lambda: 1)
    for _ in range(QUEUE_SIZE):
        assert wearer.submit_line("repeat") is None
    assert "busy" in wearer.submit_line("repeat")
    assert wearer.refused == 1
    events = wearer.drain()
    assert len(events) == QUEUE_SIZE
    assert events[0]["error"] == "RuntimeError: speaker gone"


def test_key_tables_from_toml_and_from_a_string():
    assert parse_key_map({"BTN_0": "repeat", "28": "where"}) == {
        0x100: Command("repeat"),
        28: Command("where"),
    }
    assert parse_key_map("KEY_VOLUMEUP=volume +2, KEY_MUTE = mute") == {
        UP: Command("volume", 2),
        KEYS["KEY_MUTE"]: Command("mute"),
    }
    assert parse_key_map("") == {}
    with pytest.raises(ValueError, match="not a key name"):
        parse_key_map({"KEY_NOPE": "repeat"})
    with pytest.raises(ValueError, match="unknown command 'shout'"):
        parse_key_map({"BTN_0": "shout"})
    with pytest.raises(ValueError, match="KEY=command pairs"):
        parse_key_map("KEY_PLAYPAUSE")
    with pytest.raises(ValueError, match="a table of key"):
        parse_key_map(3)


def _key(code, value, t_s):
    return InputEvent(EV_KEY, code, value, int(t_s * S), 0)


def _names(presses):
    return [(str(p.command), p.how) for p in presses]


def test_short_press_of_a_key_with_a_long_one_is_said_on_release():
    d = PressDecoder(InputConfig())
    assert d.feed(_key(PLAY, 1, 10.0)) == []
    assert d.next_due_ns() == int(10.7 * S)
    assert _names(d.feed(_key(PLAY, 0, 10.2))) == [("repeat", "press")]
    assert d.next_due_ns() is None


def test_long_press_fires_while_held_once():
    d = PressDecoder(InputConfig())
    d.feed(_key(PLAY, 1, 10.0))
    assert d.poll(int(10.69 * S)) == []
    presses = d.poll(int(10.7 * S))
    assert _names(presses) == [("where", "long")]
    assert presses[0].source == "button KEY_PLAYPAUSE (long)"
    assert d.poll(int(12.0 * S)) == []
    assert d.feed(_key(PLAY, 0, 12.5)) == []  # no short press after the long one


def test_long_press_is_found_from_the_kernels_repeats_or_the_release():
    d = PressDecoder(InputConfig())
    d.feed(_key(DOWN, 1, 1.0))
    assert _names(d.feed(_key(DOWN, 2, 1.75))) == [("mute", "long")]  # an auto-repeat event
    d.feed(_key(DOWN, 0, 2.0))
    d.feed(_key(UP, 1, 3.0))
    assert _names(d.feed(_key(UP, 0, 4.0))) == [("unmute", "long")]  # no poll in between


def test_a_held_stepped_key_repeats_after_the_long_press_time():
    d = PressDecoder(InputConfig())
    assert _names(d.feed(_key(NEXT, 1, 0.0))) == [("verbose +1", "press")]
    assert d.poll(int(0.6 * S)) == []
    assert _names(d.poll(int(0.7 * S))) == [("verbose +1", "repeat")]
    assert d.poll(int(1.0 * S)) == []
    assert _names(d.poll(int(1.1 * S))) == [("verbose +1", "repeat")]
    assert d.feed(_key(NEXT, 0, 1.2)) == []
    assert d.poll(int(5 * S)) == []


def test_no_repeat_when_off_and_unmapped_keys_are_ignored():
    d = PressDecoder(InputConfig(repeat_s=0.0))
    d.feed(_key(NEXT, 1, 0.0))
    assert d.poll(int(3 * S)) == [] and d.next_due_ns() is None
    assert d.feed(_key(KEYS["KEY_CAMERA"], 1, 0.0)) == []


def test_events_lost_by_the_kernel_end_every_hold():
    d = PressDecoder(InputConfig())
    d.feed(_key(PLAY, 1, 0.0))
    d.feed(InputEvent(EV_SYN, SYN_DROPPED, 0, int(0.1 * S), 0))
    assert d.feed(_key(PLAY, 0, 0.2)) == []  # before the next report: ignored
    d.feed(InputEvent(EV_SYN, SYN_REPORT, 0, int(0.3 * S), 0))
    assert d.poll(int(5 * S)) == [] and d.dropped_reports == 1
    d.feed(_key(PLAY, 1, 6.0))
    assert _names(d.feed(_key(PLAY, 0, 6.1))) == [("repeat", "press")]


def test_a_long_only_key_from_the_configuration():
    d = PressDecoder(InputConfig(keys={}, long_keys=parse_key_map({"BTN_0": "where"})))
    d.feed(_key(0x100, 1, 0.0))
    assert d.feed(_key(0x100, 0, 0.1)) == []
    d.feed(_key(0x100, 1, 1.0))
    assert _names(d.poll(int(1.7 * S))) == [("where", "long")]


class Clock:
    def __init__(self):
        self.ns = 5 * S

    def __call__(self):
        return self.ns


def test_a_button_on_a_pipe_drives_the_announcer(tmp_path):
    """The whole chain: packed kernel events in a pipe, the real parser, decoder, queue."""
    path = tmp_path / "button"
    os.mkfifo(path)
    clock, fake = Clock(), FakeAnnouncer()
    wearer = WearerInput(fake, device=open_input(str(path)), clock=clock)
    wearer.device.open()
    w = os.open(path, os.O_WRONLY)
    try:
        for code, value, t in ((NEXT, 1, 100.0), (NEXT, 0, 100.15), (PLAY, 1, 101.0)):
            os.write(w, pack_event(EV_KEY, code, value, int(t * S)))
        for _ in range(3):
            wearer.step(1.0)
        assert wearer.timeout() == pytest.approx(0.25)
        clock.ns += int(0.6 * S)
        wearer.step(0)
        assert wearer.timeout() == pytest.approx(0.1)
        events = wearer.drain()
        assert fake.calls == [("verbosity", 1)]
        assert events[0]["source"] == "button KEY_NEXTSONG"
        clock.ns += int(0.1 * S)  # held 0.7 s: a long press, without any event
        wearer.step(0)
        events = wearer.drain()
        assert fake.calls[-1] == ("where_am_i",)
        assert events == [
            {
                "type": "command",
                "t_ns": clock.ns,
                "command": "where",
                "source": "button KEY_PLAYPAUSE (long)",
            }
        ]
        os.write(w, pack_event(EV_KEY, PLAY, 0, int(102.0 * S)))
        wearer.step(1.0)
        assert wearer.drain() == []
    finally:
        os.close(w)
        wearer.close()


def test_the_input_section_of_the_configuration(tmp_path):
    from device.config import ConfigError, load_config

    path = tmp_path / "omnihelm.toml"
    path.write_text(
        '[input]\ndevice = "/dev/omnihelm-button"\nlong_press_s = 1.0\n'
        '[input.keys]\nBTN_0 = "repeat"\n[input.long_keys]\nBTN_0 = "where"\n'
    )
    config = load_config(config_file=path, env={}).input
    assert config.device == "/dev/omnihelm-button" and config.long_press_s == 1.0
    assert config.keys == {0x100: Command("repeat")}
    assert config.long_keys == {0x100: Command("where")}
    env = load_config(env={"OMNIHELM_INPUT_KEYS": "KEY_ENTER=volume -2", "OMNIHELM_CONFIG": "/x"})
    assert env.input.keys == {28: Command("volume", -2)} and env.input.device is None
    path.write_text('[input.keys]\nKEY_PLAYPAUSE = "louder"\n')
    with pytest.raises(ConfigError, match=r"\[input\] keys = .*unknown command 'louder'"):
        load_config(config_file=path, env={})
    with pytest.raises(ConfigError, match=r"\[input\] repeat_s = '-1': expected a number >= 0"):
        load_config(env={"OMNIHELM_INPUT_REPEAT_S": "-1", "OMNIHELM_CONFIG": "/x"})


def test_the_input_command_shows_presses_and_unmapped_keys(tmp_path, capsys, monkeypatch):
    from device.cli import main

    path = tmp_path / "events.bin"
    camera = KEYS["KEY_CAMERA"]
    path.write_bytes(
        b"".join(
            pack_event(EV_KEY, code, value, int(t * S))
            for code, value, t in (
                (PLAY, 1, 1.0),
                (PLAY, 0, 1.2),
                (PLAY, 1, 2.0),
                (PLAY, 2, 2.8),  # the kernel's auto-repeat: held past 0.7 s
                (PLAY, 0, 3.0),
                (camera, 1, 4.0),
                (camera, 0, 4.1),
            )
        )
    )
    monkeypatch.setenv("OMNIHELM_CONFIG", str(tmp_path / "none.toml"))  # no system file
    assert main(["input", "--device", str(path)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out == [
        "KEY_PLAYPAUSE -> repeat",
        "KEY_PLAYPAUSE (long) -> where",
        "KEY_CAMERA (code 212): no command",
    ]
    assert main(["input", "--device", str(path), "--json", "--count", "1"]) == 0
    (line,) = capsys.readouterr().out.splitlines()
    assert '"command": "repeat"' in line and '"source": "button KEY_PLAYPAUSE"' in line
    assert main(["input"]) == 2
    assert "no button: give --device URI" in capsys.readouterr().err


def test_a_button_that_fails_while_a_key_is_held_forgets_the_hold():
    """A Bluetooth remote dropping while "louder" is held: no endless repeats after."""
    from device.config import SupervisorConfig
    from device.supervisor import SupervisedDevice
    from hal.errors import DeviceIOError

    class Flaky(Device):
        uri = "fake:"

        def __init__(self, script):
            super().__init__()
            self.script = script

        def _open(self):
            pass

        def _close(self):
            pass

        def _read(self, timeout):
            step = self.script.pop(0) if self.script else None
            if isinstance(step, BaseException):
                raise step
            return step

    clock, fake = Clock(), FakeAnnouncer()
    script = [_key(NEXT, 1, 100.0), DeviceIOError("reading button: ENODEV")]
    wearer = WearerInput(fake, clock=clock)
    wearer.device = SupervisedDevice(
        "button",
        lambda: Flaky(script),
        SupervisorConfig(silence_s=float("inf"), max_failures=0),
        clock=lambda: clock.ns * 1e-9,
        sleep=lambda s: None,
        on_error=wearer.device_failed,
    )
    wearer.device.open()
    wearer.step(0)  # the press: verbose +1 at once, a repeat due in 0.7 s
    wearer.step(0)  # the device fails
    clock.ns += 5 * S
    wearer.step(0)
    events = wearer.drain()
    assert fake.calls == [("verbosity", 1)]
    assert events[0]["type"] == "error" and "ENODEV" in events[0]["message"]
    assert wearer.decoder.next_due_ns() is None

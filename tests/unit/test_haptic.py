"""device.haptic and hal.input.ff: patterns per place kind, a motor faked at the ioctl boundary.

The motor's node is a pipe (the test reads back the EV_FF events the driver would get) and
``fcntl.ioctl`` is replaced by a fake kernel that answers EVIOCGBIT(EV_FF) and takes EVIOCSFF
uploads; everything above the syscalls is the real code."""

from __future__ import annotations

import errno
import os
import struct

import pytest

from device.earcons import EARCONS
from device.haptic import PATTERNS, Haptic, Pulses, RumbleHaptic, haptic_pattern
from hal.errors import DeviceInitError
from hal.input import ff
from hal.input.codes import EV_FF, FF_RUMBLE
from hal.input.evdev import EVIOCGBIT, unpack_events


class FakeKernel:
    """What a memoryless rumble driver answers; ``slots`` effects at most."""

    def __init__(self, rumble=True, slots=16):
        self.gone = False  # unplugged: every call is ENODEV, as the kernel's evdev answers
        self.rumble = rumble
        self.slots = slots
        self.effects: dict[int, bytes] = {}
        self.erased: list[int] = []
        self.next_id = 0

    def ioctl(self, fd, request, arg=0, mutate=True):
        if self.gone:
            raise OSError(errno.ENODEV, "No such device")
        if request == EVIOCGBIT(EV_FF, 16):
            arg[:] = ((1 << FF_RUMBLE) if self.rumble else 0).to_bytes(16, "little")
            return 0
        if request == ff.EVIOCSFF:
            assert len(arg) == ff.FF_EFFECT_SIZE
            if len(self.effects) >= self.slots:
                raise OSError(errno.ENOSPC, "No space left on device")
            struct.pack_into("@h", arg, 2, self.next_id)
            self.effects[self.next_id] = bytes(arg)
            self.next_id += 1
            return 0
        if request == ff.EVIOCRMFF:
            self.erased.append(arg)
            del self.effects[arg]
            return 0
        raise OSError(errno.ENOTTY, "Inappropriate ioctl for device")


@pytest.fixture
def motor_node(tmp_path, monkeypatch):
    path = tmp_path / "event5"
    os.mkfifo(path)
    reader = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    kernel = FakeKernel()
    monkeypatch.setattr(ff.fcntl, "ioctl", kernel.ioctl)
    yield path, reader, kernel
    os.close(reader)


def _written(reader):
    events, rest = unpack_events(os.read(reader, 4096), 0)
    assert rest == b""
    return [(e.type, e.code, e.value) for e in events]


def test_the_ff_effect_layout():
    assert ff.FF_EFFECT_SIZE == 48 and ff.EVIOCSFF == 0x40304580  # the kernel's, on 64-bit
    raw = ff.pack_rumble(150, 100, 1.0)
    assert struct.unpack_from("@HhHHHHH", raw) == (FF_RUMBLE, -1, 0, 0, 0, 150, 100)
    assert struct.unpack_from("@HH", raw, 16) == (0xFFFF, 0xFFFF)
    assert raw[20:] == bytes(28)


def test_patterns_for_every_earcon_kind():
    assert set(PATTERNS) == set(EARCONS)
    assert haptic_pattern("stairs") == Pulses(3, 0.15, 0.10)
    with pytest.raises(ValueError, match="unknown place kind; expected one of corridor"):
        haptic_pattern("kitchen")


def test_a_pattern_is_one_upload_and_one_write(motor_node):
    path, reader, kernel = motor_node
    haptic: Haptic = RumbleHaptic(str(path))
    haptic.play(haptic_pattern("stairs"))
    haptic.play(haptic_pattern("room"))
    haptic.play(haptic_pattern("stairs"))  # uploaded already
    assert len(kernel.effects) == 2
    head = struct.unpack_from("@HhHHHHH", kernel.effects[0])
    assert head[5:] == (150, 100)  # replay length and delay, ms
    assert _written(reader) == [(EV_FF, 0, 3), (EV_FF, 1, 2), (EV_FF, 0, 3)]
    haptic.stop()
    assert _written(reader) == [(EV_FF, 0, 0), (EV_FF, 1, 0)]
    haptic.close()


def test_full_effect_slots_free_the_oldest(motor_node):
    path, reader, kernel = motor_node
    kernel.slots = 2
    haptic = RumbleHaptic(str(path))
    for kind in ("corridor", "room", "door"):
        haptic.play(haptic_pattern(kind))
    assert kernel.erased == [0] and sorted(kernel.effects) == [1, 2]
    assert _written(reader)[-1] == (EV_FF, 2, 2)
    haptic.close()


def test_a_device_without_rumble_and_a_non_event_device_are_refused(motor_node, monkeypatch):
    path, _, kernel = motor_node
    kernel.rumble = False
    with pytest.raises(DeviceInitError, match="no rumble effect"):
        RumbleHaptic(str(path))
    monkeypatch.undo()  # the real ioctl: a pipe is no event device
    with pytest.raises(DeviceInitError, match="not an input event device"):
        RumbleHaptic(str(path))


def test_bad_patterns(motor_node):
    path, _, _ = motor_node
    haptic = RumbleHaptic(str(path))
    with pytest.raises(ValueError, match="expected 1"):
        haptic.play(Pulses(0, 0.1))
    with pytest.raises(ValueError, match="expected 1"):
        haptic.play(Pulses(1, 70.0))
    haptic.close()


# ------------------------------------------------------------------ the announcer's channel
S = 1_000_000_000


def _announcer(path, **config):
    from device.haptic import HapticChannel
    from device.speech import Announcer, SpeechConfig
    from tests.fakes.fake_audio import Clock, FakeSpeaker

    speaker, clock = FakeSpeaker(), Clock()
    channel = HapticChannel(str(path), retry_s=5.0)
    ann = Announcer(speaker, SpeechConfig(**config), clock=clock, haptic=channel)
    return ann, speaker, clock, channel


def _turns(ann, speaker, t0, t1, sensors=None, step=0.1):
    events = []
    t = t0
    while t <= t1 + 1e-9:
        events += ann.poll(int(t * S), sensors)
        if speaker.playing is not None:
            speaker.end()
        t += step
    return events


def _place(ann, t, category):
    ann.observe({"type": "place", "t_ns": int(t * S), "category": category, "confidence": 0.9})


def test_the_announcer_pulses_each_place_it_says_and_urgent_ones(motor_node):
    from device.haptic import URGENT_PATTERN

    path, reader, kernel = motor_node
    ann, speaker, clock, channel = _announcer(path)
    _turns(ann, speaker, 0, 0.5, {"camera": "ok"})  # "helmet ready": no pulse
    assert not _readable(reader)
    _place(ann, 1, "corridor")
    _turns(ann, speaker, 1, 3, {"camera": "ok"})
    _place(ann, 4, "stairs")
    _turns(ann, speaker, 4, 5, {"camera": "ok"})
    _turns(ann, speaker, 5.1, 5.5, {"camera": "reopening"})  # camera lost: urgent, no place
    uploaded = [
        struct.unpack_from("@HhHHHHH", kernel.effects[i])[5:] for i in sorted(kernel.effects)
    ]
    ms = lambda p: (round(p.on_s * 1000), round(p.off_s * 1000))  # noqa: E731
    assert uploaded == [ms(PATTERNS["corridor"]), ms(PATTERNS["stairs"]), ms(URGENT_PATTERN)]
    # corridor x1; stairs: what pulses stopped first, then x3; the camera lost likewise, x4
    assert _written(reader) == [
        (EV_FF, 0, 1),
        (EV_FF, 0, 0),
        (EV_FF, 1, 3),
        (EV_FF, 0, 0),
        (EV_FF, 1, 0),
        (EV_FF, 2, 4),
    ]
    assert ann.health()["haptic"] == {
        "state": "ok",
        "device": str(path),
        "pulses": 3,
        "dropped": 0,
        "failures": 0,
    }


def _readable(fd):
    import select

    return bool(select.select([fd], [], [], 0)[0])


def test_a_retried_or_muted_place_does_not_pulse_again_an_urgent_one_does(motor_node):
    from device.speaker import FAILED

    path, reader, kernel = motor_node
    ann, speaker, clock, channel = _announcer(path, retry_s=1.0)
    _turns(ann, speaker, 0, 0.5)
    _place(ann, 1, "room")
    ann.poll(int(2.5 * S))
    speaker.end(FAILED, "aplay: main:850: audio open error: No such file or directory")
    ann.poll(int(2.6 * S))
    _turns(ann, speaker, 3.7, 4.0)  # retried and said
    assert speaker.said.count("room") == 2
    assert _written(reader) == [(EV_FF, 0, 2)]  # one pulse: the wearer felt the room once
    ann.mute()
    _turns(ann, speaker, 4.1, 4.5)
    _place(ann, 10, "corridor")
    _turns(ann, speaker, 10, 12)
    _place(ann, 13, "elevator")
    _turns(ann, speaker, 13, 14)
    assert _written(reader) == [(EV_FF, 0, 0), (EV_FF, 1, 1)]  # muted: the lift only


def test_a_missing_motor_is_reported_once_and_opened_when_it_comes(tmp_path, monkeypatch):
    kernel = FakeKernel()
    monkeypatch.setattr(ff.fcntl, "ioctl", kernel.ioctl)
    path = tmp_path / "event7"
    ann, speaker, clock, channel = _announcer(path)
    events = _turns(ann, speaker, 0, 0.2)
    errors = [e for e in events if e["type"] == "error"]
    assert len(errors) == 1 and errors[0]["source"] == "haptic"
    assert errors[0]["message"].startswith(f"opening vibration motor {path}: No such file")
    health = ann.health()
    assert health["state"] == "ok"  # the voice is fine
    assert health["haptic"]["state"] == "failed" and "No such file" in health["haptic"]["error"]
    _place(ann, 1, "corridor")
    events = _turns(ann, speaker, 1, 4.9)
    assert speaker.said[-1] == "corridor"  # the speech goes on without the motor
    assert not [e for e in events if e["type"] == "error"]  # retried, not reported again
    assert ann.health()["haptic"]["dropped"] == 1
    os.mkfifo(path)  # plugged in
    reader = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    try:
        _turns(ann, speaker, 5.0, 5.5)
        assert ann.health()["haptic"]["state"] == "ok"
        assert "error" not in ann.health()["haptic"]
        _place(ann, 6, "room")
        _turns(ann, speaker, 6, 8)
        assert _written(reader) == [(EV_FF, 0, 2)]
    finally:
        os.close(reader)
        ann.haptic.close()


def test_an_unplugged_motor_is_an_error_event_and_never_stops_the_announcer(motor_node):
    path, reader, kernel = motor_node
    ann, speaker, clock, channel = _announcer(path)
    _turns(ann, speaker, 0, 0.5)
    _place(ann, 1, "corridor")
    _turns(ann, speaker, 1, 3)
    assert _written(reader) == [(EV_FF, 0, 1)]
    kernel.gone = True  # unplugged: the room's upload fails, and its node goes
    os.unlink(path)
    _place(ann, 4, "room")
    events = _turns(ann, speaker, 4, 6)
    assert speaker.said[-1] == "room"
    (error,) = [e for e in events if e["type"] == "error"]
    assert error["source"] == "haptic"
    assert error["message"] == f"vibration motor {path}: uploading: No such device [ENODEV]"
    assert ann.health()["haptic"]["state"] == "failed"
    events = _turns(ann, speaker, 6.1, 12)  # reopening fails: another cause, said once
    (error,) = [e for e in events if e["type"] == "error"]
    assert "No such file" in error["message"]
    assert ann.health()["haptic"]["failures"] == 2  # one failed play, one failed reopen (at 9 s)


def test_haptic_section_of_the_configuration_builds_the_channel(motor_node, tmp_path):
    from device.config import ConfigError, load_config
    from device.runtime import build_speech

    path, reader, kernel = motor_node
    config = load_config({("haptic", "device"): str(path)}, env={})
    from tests.fakes.fake_audio import FakeSpeaker

    sink = build_speech(config, speaker=FakeSpeaker)
    assert sink.announcer.haptic is not None and sink.announcer.haptic.path == str(path)
    assert sink.health()["haptic"]["state"] == "ok"
    sink.close()
    assert build_speech(load_config(env={}), speaker=FakeSpeaker).announcer.haptic is None
    with pytest.raises(ConfigError, match=r"\[haptic\] retry_s"):
        load_config({("haptic", "retry_s"): "0"}, env={})

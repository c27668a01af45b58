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
        self.rumble = rumble
        self.slots = slots
        self.effects: dict[int, bytes] = {}
        self.erased: list[int] = []
        self.next_id = 0

    def ioctl(self, fd, request, arg=0, mutate=True):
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

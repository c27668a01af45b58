"""A fake Linux I2C adapter with an MPU-6050 on it, at smbus2's own boundary.

smbus2 talks to ``/dev/i2c-N`` through ``os.open``/``os.close`` and ``fcntl.ioctl`` (imported into
``smbus2.smbus2`` as ``ioctl``) with ``I2C_FUNCS``, ``I2C_SLAVE``/``I2C_SLAVE_FORCE``, ``I2C_SMBUS``
(a ``i2c_smbus_ioctl_data`` struct: read_write, command, size, data pointer) and ``I2C_RDWR``.
:meth:`FakeI2CAdapter.install` patches exactly those, as smbus2's own tests do
(``tests/test_smbus2.py``: ``mock.patch('smbus2.smbus2.os.open', ...)``), so the real driver and
the real smbus2 code run; only the kernel is replaced. Paths other than the fake bus and file
descriptors other than the fake ones go to the real ``os`` functions.

:class:`FakeMpu6050` emulates the register map as the datasheets give it (WHO_AM_I; PWR_MGMT_1
reset values per chip: 0x40, asleep, on the 6050, 0x01, awake, on the 6500 family; DEVICE_RESET
busy for a while; the configuration registers, ACCEL_CONFIG2 on the 6500 family; the sample rate
per chip: ``SMPLRT_DIV`` is ignored by the 6500 family when DLPF_CFG is 0 or 7, 8 kHz) and serves
samples given in SI units (rad/s, m/s^2, degC), converted to raw counts at the configured ranges.
Samples advance with the injected clock, one per sample period, never with reads: a host that
polls too fast reads the same sample twice, one too slow skips some (``served`` records which
sample each burst read returned). INT_STATUS.DATA_RDY sets once per sample period and clears
when INT_STATUS is read. Faults: ``nack(k)`` (the next k transfers fail with EREMOTEIO),
``stuck(errno)`` (every transfer fails), a wrong ``who_am_i``, ``frozen`` registers that ignore
writes, ``claimed`` addresses that a kernel driver holds (``I2C_SLAVE`` fails with EBUSY, as
i2c-dev does when a driver is bound).
"""

from __future__ import annotations

import ctypes
import errno as _errno
import math
import os
from collections.abc import Iterable, Sequence
from pathlib import Path

import smbus2.smbus2 as _smbus2

G = 9.80665
DEG = math.pi / 180.0

#: datasheet sensitivities (PS-MPU-6000A rev 3.4 tables 6.1/6.2): LSB per deg/s, LSB per g
GYRO_LSB = {250: 131.0, 500: 65.5, 1000: 32.8, 2000: 16.4}
ACCEL_LSB = {2: 16384.0, 4: 8192.0, 8: 4096.0, 16: 2048.0}

#: (gyro (3,) rad/s, accel (3,) m/s^2, temperature degC)
Sample = tuple[Sequence[float], Sequence[float], float]

# what a Raspberry Pi's i2c-bcm2835 adapter reports: I2C, SMBus emulation without PEC
PI_FUNCS = (
    _smbus2.I2cFunc.I2C
    | _smbus2.I2cFunc.SMBUS_QUICK
    | _smbus2.I2cFunc.SMBUS_BYTE
    | _smbus2.I2cFunc.SMBUS_BYTE_DATA
    | _smbus2.I2cFunc.SMBUS_WORD_DATA
    | _smbus2.I2cFunc.SMBUS_PROC_CALL
    | _smbus2.I2cFunc.SMBUS_I2C_BLOCK
)


def load_sensor_data_csv(path: str | os.PathLike, limit: int | None = None) -> list[Sample]:
    """Samples of ``shared/data/imu/sensor_data.csv`` (deg/s, g) in SI units, 25 degC."""
    out: list[Sample] = []
    with open(path, encoding="utf-8") as f:
        next(f)  # header
        for line in f:
            v = [float(x) for x in line.split(",")]
            out.append((tuple(x * DEG for x in v[1:4]), tuple(x * G for x in v[4:7]), 25.0))
            if limit is not None and len(out) >= limit:
                break
    return out


class FakeClock:
    """A monotonic ns clock that only moves when ``sleep`` is called (or ``advance``).

    Injected into the driver (``mpu6050.CLOCK`` / ``mpu6050.SLEEP``) and the fake chip, so paced
    reads, reset waits and sample periods take no real time.
    """

    def __init__(self, start_ns: int = 1_000_000_000) -> None:
        self.now_ns = start_ns
        self.slept: list[float] = []

    def __call__(self) -> int:
        return self.now_ns

    def sleep(self, seconds: float) -> None:
        self.slept.append(seconds)
        self.advance(seconds)

    def advance(self, seconds: float) -> None:
        self.now_ns += max(0, round(seconds * 1e9))


#: PWR_MGMT_1 after power-on or DEVICE_RESET (6050 register map 4.2; 6500 register map 2.1)
PWR_MGMT_1_RESET = {0x68: 0x40, 0x70: 0x01, 0x71: 0x01, 0x73: 0x01}


class FakeMpu6050:
    """Register-level model of an MPU-6050 family chip.

    Parameters
    ----------
    samples
        What the chip measures, one per sample period; ``samples[0]`` is what the first burst
        read of the data registers returns, later reads get the sample of the current period.
        The last sample stays in the registers once they run out (``exhausted`` turns True and
        DATA_RDY stays clear: the chip stopped converting).
    who_am_i
        WHO_AM_I value: 0x68 (6050), 0x70 (6500), 0x71 (9250), 0x73 (9255), or a wrong one.
    reset_reads
        Reads of PWR_MGMT_1 during which DEVICE_RESET still reads as 1 after a reset.
    clock
        Monotonic ns clock (a :class:`FakeClock`); the sample period runs on it.
    drift
        Relative error of the chip's own oscillator (0.02: its periods are 2 % long).
    frozen
        Registers whose writes do not take (a chip that ignores part of its configuration).
    """

    def __init__(
        self,
        samples: Iterable[Sample] = (),
        who_am_i: int = 0x68,
        reset_reads: int = 2,
        clock=None,
        drift: float = 0.0,
        frozen: Iterable[int] = (),
    ) -> None:
        self.samples = list(samples)
        self.who_am_i = who_am_i
        self.reset_reads = reset_reads
        self.clock = clock or FakeClock()
        self.drift = drift
        self.frozen = set(frozen)
        self.exhausted = False
        self.resets = 0
        self.writes: list[tuple[int, int]] = []
        self.served: list[int] = []  #: sample index each burst read of the data returned
        self._resetting = 0
        self._power_on()

    @property
    def family_6500(self) -> bool:
        return self.who_am_i != 0x68

    def _power_on(self) -> None:
        self.regs = bytearray(128)
        self.regs[0x6B] = PWR_MGMT_1_RESET.get(self.who_am_i, 0x40)
        self.regs[0x75] = self.who_am_i
        self._pointer = 0
        self._origin_ns: int | None = None  # start of the conversions (wake-up)
        self._first_k: int | None = None  # conversion number of samples[0]
        self._status_k = -1  # conversion number when INT_STATUS was last read
        if not self.sleeping:
            self._origin_ns = self.clock()

    def sample_rate(self) -> float:
        """Output data rate (Hz) from CONFIG and SMPLRT_DIV, per chip (register maps 4.2 / 2.1):
        gyro output 8 kHz with DLPF_CFG 0 or 7, else 1 kHz, divided by 1 + SMPLRT_DIV; the 6500
        family ignores the divider at 8 kHz."""
        cfg = self.regs[0x1A] & 0x07
        fast = cfg in (0, 7)
        if self.family_6500 and (fast or self.regs[0x1B] & 0x03):
            return 8000.0 if fast else 32000.0
        return (8000.0 if fast else 1000.0) / (1 + self.regs[0x19])

    def _conversion(self) -> int:
        """Number of the conversion in the registers now (-1: none yet, or asleep)."""
        if self.sleeping or self._origin_ns is None:
            return -1
        period = 1e9 * (1.0 + self.drift) / self.sample_rate()
        return int((self.clock() - self._origin_ns) // period)

    def _index(self, k: int) -> int:
        if self._first_k is None:
            self._first_k = k
        return k - self._first_k

    @property
    def sleeping(self) -> bool:
        return bool(self.regs[0x6B] & 0x40)

    @property
    def gyro_range(self) -> int:
        return (250, 500, 1000, 2000)[(self.regs[0x1B] >> 3) & 3]

    @property
    def accel_range(self) -> int:
        return (2, 4, 8, 16)[(self.regs[0x1C] >> 3) & 3]

    def temperature_scale(self) -> tuple[float, float]:
        return (340.0, 36.53) if self.who_am_i == 0x68 else (333.87, 21.0)

    def raw_counts(self, sample: Sample) -> list[int]:
        """(accel x y z, temp, gyro x y z) int16 counts of ``sample`` at the current ranges."""
        gyro, accel, temp = sample
        g_lsb = GYRO_LSB[self.gyro_range] / DEG  # counts per rad/s
        a_lsb = ACCEL_LSB[self.accel_range] / G  # counts per m/s^2
        sens, offset = self.temperature_scale()

        def clip(x: float) -> int:
            return max(-32768, min(32767, round(x)))

        return (
            [clip(a * a_lsb) for a in accel]
            + [clip((temp - offset) * sens)]
            + [clip(w * g_lsb) for w in gyro]
        )

    def _latch_sample(self) -> None:
        """Put the sample of the current conversion into the data registers."""
        if self.sleeping or not self.samples:
            return
        index = self._index(self._conversion())
        if index >= len(self.samples):
            self.exhausted = True
            index = len(self.samples) - 1
        self.served.append(index)
        for i, value in enumerate(self.raw_counts(self.samples[index])):
            word = value & 0xFFFF
            self.regs[0x3B + 2 * i] = word >> 8
            self.regs[0x3C + 2 * i] = word & 0xFF

    def _data_ready(self) -> bool:
        """DATA_RDY: a conversion happened since INT_STATUS was last read, and data remain."""
        k = self._conversion()
        if k < 0 or k <= self._status_k:
            return False
        first = self._first_k if self._first_k is not None else k
        return k - first < len(self.samples)

    # ------------------------------------------------------------------ bus side
    def read(self, register: int, length: int = 1) -> list[int]:
        if register <= 0x3B < register + length:  # a read of the data registers
            self._latch_sample()
        out = []
        for k in range(length):
            reg = (register + k) & 0x7F
            if reg == 0x6B and self._resetting > 0:
                self._resetting -= 1
                out.append(self.regs[reg] | 0x80)
                continue
            if reg == 0x3A:  # INT_STATUS: cleared by this read
                out.append(1 if self._data_ready() else 0)
                self._status_k = max(self._status_k, self._conversion())
                continue
            out.append(self.regs[reg])
        self._pointer = (register + length) & 0x7F
        return out

    def write(self, register: int, values: Sequence[int]) -> None:
        for k, value in enumerate(values):
            reg = (register + k) & 0x7F
            self.writes.append((reg, value))
            if reg == 0x75 or 0x3A <= reg <= 0x48:
                continue  # read-only
            if reg == 0x6B and value & 0x80:  # DEVICE_RESET
                self.resets += 1
                self._power_on()
                self._resetting = self.reset_reads
                continue
            if reg in self.frozen:
                continue
            was_sleeping = self.sleeping
            self.regs[reg] = value & 0xFF
            if reg == 0x6B and was_sleeping and not self.sleeping:
                self._origin_ns = self.clock()  # conversions start at wake-up
            elif reg == 0x6B and self.sleeping:
                self._origin_ns, self._first_k = None, None


class FakeI2CAdapter:
    """One fake ``/dev/i2c-N`` with chips at addresses, plus fault injection.

    Attributes
    ----------
    transfers
        Number of I2C_SMBUS / I2C_RDWR ioctls seen (failed ones included).
    """

    def __init__(
        self,
        path: str = "/dev/i2c-1",
        devices: dict[int, FakeMpu6050] | None = None,
        claimed: Iterable[int] = (),
    ):
        self.path = path
        self.devices = dict(devices or {})
        self.claimed = set(claimed)  # addresses a kernel driver is bound to
        self.transfers = 0
        self.opens = 0
        self._fds: dict[int, int | None] = {}  # fake fd -> current slave address
        self._nack = 0
        self._stuck: int | None = None
        self._real_open = os.open
        self._real_close = os.close

    # ------------------------------------------------------------------ faults
    def nack(self, transfers: int) -> None:
        """The next ``transfers`` transfers fail with EREMOTEIO (no ACK)."""
        self._nack = transfers

    def stuck(self, errno: int | None = _errno.ETIMEDOUT) -> None:
        """Every transfer fails with ``errno`` (SDA held low); None frees the bus."""
        self._stuck = errno

    # ------------------------------------------------------------------ patching
    def install(self, monkeypatch) -> FakeI2CAdapter:
        """Patch smbus2's ``os.open``, ``os.close`` and ``ioctl`` for the test's duration."""
        monkeypatch.setattr(_smbus2.os, "open", self._open)
        monkeypatch.setattr(_smbus2.os, "close", self._close)
        monkeypatch.setattr(_smbus2, "ioctl", self._ioctl)
        return self

    @property
    def open_fds(self) -> int:
        return len(self._fds)

    def _open(self, path, flags, *args, **kwargs):
        if str(path) != self.path:
            if str(path).startswith("/dev/i2c-"):
                raise FileNotFoundError(_errno.ENOENT, os.strerror(_errno.ENOENT), str(path))
            return self._real_open(path, flags, *args, **kwargs)
        # a real descriptor of /dev/null reserves a unique number that closes normally
        fd = self._real_open(os.devnull, os.O_RDWR)
        self._fds[fd] = None
        self.opens += 1
        return fd

    def _close(self, fd: int) -> None:
        self._fds.pop(fd, None)
        self._real_close(fd)

    def _fail(self) -> None:
        if self._stuck is not None:
            raise OSError(self._stuck, os.strerror(self._stuck))
        if self._nack > 0:
            self._nack -= 1
            raise OSError(_errno.EREMOTEIO, os.strerror(_errno.EREMOTEIO))

    def _device(self, address: int | None) -> FakeMpu6050:
        dev = self.devices.get(address) if address is not None else None
        if dev is None:  # nobody ACKs the address byte
            raise OSError(_errno.EREMOTEIO, os.strerror(_errno.EREMOTEIO))
        return dev

    def _ioctl(self, fd: int, request: int, arg=0, *rest):
        if fd not in self._fds:
            raise OSError(_errno.EBADF, os.strerror(_errno.EBADF))
        if request == _smbus2.I2C_FUNCS:
            arg.value = int(PI_FUNCS)
            return 0
        if request in (_smbus2.I2C_SLAVE, _smbus2.I2C_SLAVE_FORCE):
            if not 0 <= int(arg) <= 0x7F:
                raise OSError(_errno.EINVAL, os.strerror(_errno.EINVAL))
            if request == _smbus2.I2C_SLAVE and int(arg) in self.claimed:
                # i2c-dev: "Device or resource busy" while a kernel driver holds the address
                raise OSError(_errno.EBUSY, os.strerror(_errno.EBUSY))
            self._fds[fd] = int(arg)
            return 0
        if request == _smbus2.I2C_PEC:
            raise OSError(_errno.EOPNOTSUPP, os.strerror(_errno.EOPNOTSUPP))
        if request == _smbus2.I2C_SMBUS:
            self.transfers += 1
            self._fail()
            return self._smbus(self._device(self._fds[fd]), arg)
        if request == _smbus2.I2C_RDWR:
            self.transfers += 1
            self._fail()
            return self._rdwr(arg)
        raise OSError(_errno.ENOTTY, os.strerror(_errno.ENOTTY))

    @staticmethod
    def _smbus(dev: FakeMpu6050, msg) -> int:
        """Decode one ``i2c_smbus_ioctl_data`` the way i2c-dev's SMBus emulation does."""
        data = msg.data.contents
        read = msg.read_write == _smbus2.I2C_SMBUS_READ
        size, command = msg.size, msg.command
        if size == _smbus2.I2C_SMBUS_QUICK:
            return 0
        if size == _smbus2.I2C_SMBUS_BYTE:
            if read:
                data.byte = dev.read(dev._pointer)[0]
            else:
                dev._pointer = command
            return 0
        if size == _smbus2.I2C_SMBUS_BYTE_DATA:
            if read:
                data.byte = dev.read(command)[0]
            else:
                dev.write(command, [data.byte])
            return 0
        if size == _smbus2.I2C_SMBUS_WORD_DATA:
            if read:
                lo, hi = dev.read(command, 2)  # SMBus words are little-endian on the wire
                data.word = lo | (hi << 8)
            else:
                dev.write(command, [data.word & 0xFF, data.word >> 8])
            return 0
        if size == _smbus2.I2C_SMBUS_I2C_BLOCK_DATA:
            length = data.block[0]
            if not 1 <= length <= _smbus2.I2C_SMBUS_BLOCK_MAX:
                raise OSError(_errno.EINVAL, os.strerror(_errno.EINVAL))
            if read:
                values = dev.read(command, length)
                for i, value in enumerate(values):
                    data.block[1 + i] = value
            else:
                dev.write(command, list(data.block[1 : 1 + length]))
            return 0
        raise OSError(_errno.EOPNOTSUPP, os.strerror(_errno.EOPNOTSUPP))

    def _rdwr(self, ioctl_data) -> int:
        """``I2C_RDWR``: a write of the register pointer, then reads, with repeated starts."""
        msgs = ctypes.cast(ioctl_data.msgs, ctypes.POINTER(_smbus2.i2c_msg))
        for i in range(ioctl_data.nmsgs):
            m = msgs[i]
            dev = self._device(m.addr)
            buf = ctypes.cast(m.buf, ctypes.POINTER(ctypes.c_uint8))
            if m.flags & _smbus2.I2C_M_RD:
                for k, value in enumerate(dev.read(dev._pointer, m.len)):
                    buf[k] = value
            else:
                payload = [buf[k] for k in range(m.len)]
                if payload:
                    dev._pointer = payload[0]
                    if len(payload) > 1:
                        dev.write(payload[0], payload[1:])
        return 0


def sensor_data_path(shared_data: Path) -> Path:
    """Path of the real IMU recording in the shared data."""
    return shared_data / "imu" / "sensor_data.csv"

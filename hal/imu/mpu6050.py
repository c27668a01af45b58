"""InvenSense MPU-6050 / MPU-6500 / MPU-9250 / MPU-9255 six-axis IMU over I2C (smbus2).

URI format::

    i2c:///dev/i2c-1?address=0x68&rate=200&gyro_range=500&accel_range=4&dlpf=42&data_ready=0

``address`` 0x68 (AD0 low) or 0x69 (AD0 high); ``rate`` samples/s (4..1000, default 200);
``gyro_range`` +-250/500/1000/2000 deg/s (default 500); ``accel_range`` +-2/4/8/16 g (default 4);
``dlpf`` gyro low-pass bandwidth in Hz, 256/188/98/42/20/10/5 (default 42; the names are the
6050's, the 6500 family's same settings are 250/184/92/41/20/10/5 Hz); ``data_ready=1`` waits for
INT_STATUS.DATA_RDY before each read instead of pacing on the host clock alone.

Filters and rate per chip (register maps below):

- MPU-6050: ``CONFIG.DLPF_CFG`` sets both the gyro and the accelerometer filter (accel
  260/184/94/44/21/10/5 Hz); the gyro outputs 8 kHz with DLPF_CFG 0, else 1 kHz, and the sample
  rate is that divided by ``1 + SMPLRT_DIV``.
- MPU-6500 / 9250 / 9255: the accelerometer filter is its own register, ``ACCEL_CONFIG2``
  (0x1D, A_DLPF_CFG; 218/218/99/45/21/10/5 Hz for the same index), written with the same index
  as the gyro's, as Linux's ``inv_mpu6050`` does; ``SMPLRT_DIV`` is only effective when
  0 < DLPF_CFG < 7: with ``dlpf=256`` (DLPF_CFG 0) the chip outputs 8 kHz whatever the divider,
  and a host reading at ``rate`` skips the samples between (``actual_rate`` says 8000, and
  ``skipped`` counts them; prefer a ``dlpf`` at most half the rate).

Start-up: after DEVICE_RESET the driver waits ``RESET_WAIT_S`` (100 ms, as Linux's driver does
after a reset; the datasheets' start-up times are 30-35 ms for the gyro, 20-30 ms for the
accelerometer) and then until the reset bit reads 0, wakes the chip and waits ``WAKE_SETTLE_S``
(35 ms, the 6500's gyro start-up). Every configuration register is read back after it is written;
one that did not take is a :class:`DeviceInitError` naming it. A kernel driver bound to the
address (``dtoverlay=mpu6050`` loads ``inv_mpu6050``) makes i2c-dev refuse it with EBUSY: that is
a :class:`DeviceInitError` that says so.

Samples: the chip converts on its own clock (with the gyro PLL within +-1 % at 25 degC, +-2 %
over temperature, per the datasheets); a host that paces reads on its own clock would read some
samples twice and miss others as the two clocks drift. The driver therefore paces
``PACE_MARGIN`` (3 %) faster than the chip's nominal rate, and reads in one burst INT_STATUS
(0x3A) with the 14 data registers: when DATA_RDY says the sample is not new, it is counted in
``duplicates`` and read again an eighth of a period later (up to 1.5 periods; then it is returned
as it is: the chip has stopped converting). ``skipped`` counts the conversions that came and went
between two reads, from the host time between them and the chip's period (a stalled reader, the
8 kHz case above); a chip oscillator faster than the margin would also skip, unseen: only the
FIFO could tell. ``data_ready=1`` polls INT_STATUS before each read instead.

Register map and scale factors: MPU-6000/6050 Register Map rev 4.2 (RM-MPU-6000A-00) and
MPU-6500 Register Map rev 2.1; the temperature formulas are the datasheets' (6050: raw/340 +
36.53 degC; 6500/9250: raw/333.87 + 21 degC). WHO_AM_I: 0x68 (6050, also 6000), 0x70 (6500),
0x71 (9250), 0x73 (9255).

Bus faults: ``EREMOTEIO`` (no ACK), ``EIO`` and ``ETIMEDOUT`` are retried ``RETRIES`` times with a
short, doubling backoff before a :class:`DeviceIOError` that keeps the errno (smbus2 best
practices: branch on ``errno``).
"""

from __future__ import annotations

import errno as _errno
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from hal.errors import DeviceInitError, DeviceIOError, DeviceTimeoutError, wrap_os_error
from hal.imu.base import Imu
from hal.imu.bus import I2CBus, SharedBus, acquire_bus, release_bus
from hal.types import ImuSample
from hal.uri import DeviceUri, parse_bool

log = logging.getLogger(__name__)

# registers (RM-MPU-6000A-00 rev 4.2)
SMPLRT_DIV = 0x19
CONFIG = 0x1A
GYRO_CONFIG = 0x1B
ACCEL_CONFIG = 0x1C
ACCEL_CONFIG2 = 0x1D  # MPU-6500 family only (register map rev 2.1): A_DLPF_CFG, ACCEL_FCHOICE_B
INT_ENABLE = 0x38
INT_STATUS = 0x3A
ACCEL_XOUT_H = 0x3B  # 14 bytes: accel x y z, temperature, gyro x y z, big-endian int16
PWR_MGMT_1 = 0x6B
WHO_AM_I = 0x75

PWR_RESET = 0x80  # DEVICE_RESET, self-clearing
PWR_SLEEP = 0x40
CLKSEL_PLL_XGYRO = 0x01  # the datasheet recommends a gyro PLL over the 8 MHz oscillator
DATA_RDY = 0x01

#: register names, for errors
REGISTER_NAMES = {
    SMPLRT_DIV: "SMPLRT_DIV",
    CONFIG: "CONFIG",
    GYRO_CONFIG: "GYRO_CONFIG",
    ACCEL_CONFIG: "ACCEL_CONFIG",
    ACCEL_CONFIG2: "ACCEL_CONFIG2",
    INT_ENABLE: "INT_ENABLE",
    PWR_MGMT_1: "PWR_MGMT_1",
}

#: WHO_AM_I value -> (chip name, temperature sensitivity LSB/degC, temperature offset degC)
CHIPS: dict[int, tuple[str, float, float]] = {
    0x68: ("MPU-6050", 340.0, 36.53),
    0x70: ("MPU-6500", 333.87, 21.0),
    0x71: ("MPU-9250", 333.87, 21.0),
    0x73: ("MPU-9255", 333.87, 21.0),
}
#: full scale deg/s -> FS_SEL
GYRO_RANGES = {250: 0, 500: 1, 1000: 2, 2000: 3}
#: full scale deg/s -> sensitivity, LSB per deg/s (datasheet PS-MPU-6000A rev 3.4, table 6.1)
GYRO_LSB = {250: 131.0, 500: 65.5, 1000: 32.8, 2000: 16.4}
#: full scale g -> AFS_SEL
ACCEL_RANGES = {2: 0, 4: 1, 8: 2, 16: 3}
#: full scale g -> sensitivity, LSB per g (table 6.2)
ACCEL_LSB = {2: 16384.0, 4: 8192.0, 8: 4096.0, 16: 2048.0}
#: gyro bandwidth Hz -> DLPF_CFG (accel 260/184/94/44/21/10/5 Hz alongside)
DLPF = {256: 0, 188: 1, 98: 2, 42: 3, 20: 4, 10: 5, 5: 6}

G = 9.80665  # standard gravity, m/s^2
DEG = math.pi / 180.0
RETRYABLE = frozenset({_errno.EREMOTEIO, _errno.EIO, _errno.ETIMEDOUT, _errno.EAGAIN})
RETRIES = 3
BACKOFF_S = 0.002
RESET_WAIT_S = 0.1  # after DEVICE_RESET, before the first access (Linux inv_mpu6050: 100 ms)
RESET_DEADLINE_S = 0.2  # then the reset bit must read 0 within this
WAKE_SETTLE_S = 0.035  # gyro start-up after wake-up (6050: 30 ms, 6500: 35 ms)

#: the host paces reads this much faster than the chip's nominal rate (its clock tolerance: 2 %)
PACE_MARGIN = 0.03
#: re-reads of a sample DATA_RDY says is not new, an eighth of a period apart (1.5 periods)
STALE_REREADS = 12

#: the clock (monotonic ns) and sleep the driver uses; tests inject a fake clock here
CLOCK: Callable[[], int] = time.monotonic_ns
SLEEP: Callable[[float], None] = time.sleep


@dataclass(frozen=True, slots=True)
class MpuConfig:
    """Validated URI options of :class:`Mpu6050Imu` (see the module docstring)."""

    bus: str
    address: int = 0x68
    rate: float = 200.0
    gyro_range: int = 500
    accel_range: int = 4
    dlpf: int = 42
    data_ready: bool = False

    @property
    def smplrt_div(self) -> int:
        """SMPLRT_DIV for ``rate``: gyro output 1 kHz with the DLPF on, 8 kHz with it off."""
        base = 8000.0 if DLPF[self.dlpf] == 0 else 1000.0
        return max(0, min(255, round(base / self.rate) - 1))

    def chip_rate(self, chip: str = "MPU-6050") -> float:
        """The sample rate ``chip`` really runs at (Hz): after rounding ``SMPLRT_DIV``, and 8 kHz
        on the 6500 family with DLPF_CFG 0, where the divider is ignored."""
        if DLPF[self.dlpf] == 0:
            return 8000.0 if chip != "MPU-6050" else 8000.0 / (1 + self.smplrt_div)
        return 1000.0 / (1 + self.smplrt_div)

    @property
    def actual_rate(self) -> float:
        """:meth:`chip_rate` of an MPU-6050 (the driver's ``actual_rate`` knows the chip)."""
        return self.chip_rate("MPU-6050")


def _choice(table: dict[int, int], what: str) -> Callable[[str], int]:
    def convert(text: str) -> int:
        value = int(float(text))
        if value not in table:
            raise ValueError(f"{what} must be one of {', '.join(map(str, table))}")
        return value

    return convert


def _address(text: str) -> int:
    value = int(text, 0)
    if not 0x03 <= value <= 0x77:
        raise ValueError("a 7-bit I2C address 0x03..0x77 (MPU-6050: 0x68 or 0x69)")
    return value


def _rate(text: str) -> float:
    value = float(text)
    if not 4.0 <= value <= 1000.0:
        raise ValueError("rate must be 4..1000 samples/s")
    return value


def parse_config(uri: DeviceUri) -> MpuConfig:
    """The :class:`MpuConfig` of an ``i2c:`` URI.

    Raises
    ------
    ValueError
        No bus path, or an option that is unknown or out of range.
    """
    opts = uri.take_options(
        {
            "address": _address,
            "rate": _rate,
            "gyro_range": _choice(GYRO_RANGES, "gyro_range (deg/s)"),
            "accel_range": _choice(ACCEL_RANGES, "accel_range (g)"),
            "dlpf": _choice(DLPF, "dlpf (Hz)"),
            "data_ready": parse_bool,
        }
    )
    path = uri.path or (f"/dev/i2c-{uri.authority}" if uri.authority.isdigit() else "")
    if not path:
        raise ValueError(f"imu URI {uri.text!r}: expected a bus, e.g. i2c:///dev/i2c-1")
    return MpuConfig(bus=path, **opts)


def probe_mpu(bus: I2CBus, address: int) -> str | None:
    """Name of the MPU-6050 family chip answering at ``address`` on ``bus``, or None.

    One WHO_AM_I read, no retry and no configuration change: safe for ``omnihelm probe`` to call
    on every bus. Any bus error (nothing at that address: EREMOTEIO) gives None.
    """
    return probe_mpu_detail(bus, address)[0]


def probe_mpu_detail(bus: I2CBus, address: int) -> tuple[str | None, int | None]:
    """:func:`probe_mpu` and the errno of a failed read (EBUSY: a kernel driver holds it)."""
    try:
        who = bus.read_byte_data(address, WHO_AM_I)
    except OSError as exc:
        return None, exc.errno
    chip = CHIPS.get(who)
    return (chip[0] if chip else None), None


def _int16(hi: int, lo: int) -> int:
    value = (hi << 8) | lo
    return value - 0x10000 if value & 0x8000 else value


class Mpu6050Imu(Imu):
    """MPU-6050 family IMU on a shared I2C bus.

    Parameters
    ----------
    uri
        A parsed ``i2c:`` URI (see the module docstring).
    clock, sleep
        Monotonic ns clock and sleep, injectable for tests (default :data:`CLOCK`, :data:`SLEEP`).

    Attributes
    ----------
    chip
        The chip's name after ``open`` (from WHO_AM_I).
    actual_rate
        Hz the chip converts at (per chip, see the module doc).
    duplicates, skipped, overruns, retries
        Samples returned twice, conversions missed between reads, reads late by more than a
        period (the pacing resynchronised), transfers that succeeded on a retry.
    """

    def __init__(
        self,
        uri: DeviceUri,
        *,
        clock: Callable[[], int] | None = None,
        sleep: Callable[[float], None] | None = None,
    ) -> None:
        super().__init__()
        self.uri = uri.text
        self.config = parse_config(uri)
        self._clock = clock or CLOCK
        self._sleep = sleep or SLEEP
        self._shared: SharedBus | None = None
        self.chip: str | None = None
        self._temp_scale = (340.0, 36.53)
        self._gyro_lsb = GYRO_LSB[self.config.gyro_range]  # LSB per deg/s
        self._accel_lsb = ACCEL_LSB[self.config.accel_range]  # LSB per g
        self._period_ns = round(1e9 / self.config.actual_rate)
        self._next_ns = 0
        #: transfers that failed once and succeeded on a retry
        self.retries = 0
        #: samples whose slot was missed because the reader came late
        self.overruns = 0
        self.duplicates = 0
        self.skipped = 0
        self.actual_rate = self.config.actual_rate
        self._last_read_ns: int | None = None

    # ------------------------------------------------------------------ bus access
    @property
    def _where(self) -> str:
        return f"0x{self.config.address:02x} on {self.config.bus}"

    def _xfer(self, what: str, fn: Callable[..., Any], *args: Any) -> Any:
        """Run one transfer under the bus lock, retrying transient errors.

        Raises
        ------
        DeviceIOError
            The transfer still failed after ``RETRIES`` retries, or failed with a non-transient
            errno; the errno is kept.
        """
        assert self._shared is not None
        for attempt in range(RETRIES + 1):
            try:
                with self._shared.lock:
                    return fn(self.config.address, *args)
            except OSError as exc:
                if exc.errno in RETRYABLE and attempt < RETRIES:
                    self.retries += 1
                    log.debug("%s %s: %s, retry %d", what, self._where, exc, attempt + 1)
                    self._sleep(BACKOFF_S * (2**attempt))
                    continue
                if exc.errno == _errno.EBUSY:
                    raise DeviceIOError(
                        f"{what} {self._where}: address in use by a kernel driver (EBUSY; is "
                        "inv_mpu6050 bound to it, e.g. by dtoverlay=mpu6050? unbind it or drop "
                        "the overlay)",
                        _errno.EBUSY,
                    ) from exc
                raise wrap_os_error(exc, f"{what} {self._where}") from exc
        raise AssertionError("unreachable")

    def _read_reg(self, reg: int) -> int:
        return self._xfer(f"reading register 0x{reg:02x} of", self._shared.bus.read_byte_data, reg)

    def _write_reg(self, reg: int, value: int) -> None:
        self._xfer(
            f"writing 0x{value:02x} to register 0x{reg:02x} of",
            self._shared.bus.write_byte_data,
            reg,
            value,
        )

    # ------------------------------------------------------------------ life cycle
    def _open(self) -> None:
        cfg = self.config
        try:
            self._shared = acquire_bus(cfg.bus)
        except OSError as exc:
            hint = {
                _errno.ENOENT: "is I2C enabled (dtparam=i2c_arm=on)?",
                _errno.EACCES: "is the user in the i2c group?",
            }.get(exc.errno, "")
            err = wrap_os_error(exc, f"opening I2C bus {cfg.bus}", DeviceInitError)
            raise DeviceInitError(f"{err.args[0]} {hint}".strip(), errno=exc.errno) from exc
        try:
            self._configure()
        except BaseException:
            release_bus(self._shared)
            self._shared = None
            raise
        self.duplicates = self.skipped = self.overruns = 0
        self._last_read_ns = None
        self._next_ns = self._clock()

    def _configure(self) -> None:
        cfg = self.config
        try:
            who = self._read_reg(WHO_AM_I)
        except DeviceIOError as exc:
            if exc.errno == _errno.EREMOTEIO:
                raise DeviceInitError(
                    f"no device answers at {self._where}; check wiring/address "
                    "(AD0 pin selects 0x68/0x69)",
                    errno=exc.errno,
                ) from exc
            raise DeviceInitError(str(exc.args[0]), errno=exc.errno) from exc
        if who not in CHIPS:
            raise DeviceInitError(
                f"got 0x{who:02x} at {self._where}: not an MPU-6050 family chip "
                f"(WHO_AM_I 0x68/0x70/0x71/0x73); check wiring/address "
                "(AD0 pin selects 0x68/0x69)"
            )
        self.chip, *scale = CHIPS[who]
        self._temp_scale = (scale[0], scale[1])
        self.actual_rate = cfg.chip_rate(self.chip)
        self._period_ns = round(1e9 / (self.actual_rate * (1.0 + PACE_MARGIN)))
        if cfg.rate < self.actual_rate / 1.5:
            log.warning(
                "%s %s: dlpf=%d makes the chip run at %g Hz whatever the divider; reading at "
                "%g Hz skips samples unfiltered (choose dlpf <= rate / 2)",
                self.chip, self._where, cfg.dlpf, self.actual_rate, cfg.rate,
            )  # fmt: skip
            self._period_ns = round(1e9 / cfg.rate)  # the host reads at the asked rate
        dlpf = DLPF[cfg.dlpf]
        settings = {  # written in this order, then each read back
            CONFIG: dlpf,
            SMPLRT_DIV: cfg.smplrt_div,
            GYRO_CONFIG: GYRO_RANGES[cfg.gyro_range] << 3,  # 6500: FCHOICE_B 00, the DLPF on
            ACCEL_CONFIG: ACCEL_RANGES[cfg.accel_range] << 3,
        }
        if self.chip != "MPU-6050":
            settings[ACCEL_CONFIG2] = dlpf  # A_DLPF_CFG, ACCEL_FCHOICE_B 0: its own filter
        settings[INT_ENABLE] = DATA_RDY  # DATA_RDY_EN: INT_STATUS says when a sample is new
        try:
            self._reset()
            self._write_reg(PWR_MGMT_1, CLKSEL_PLL_XGYRO)  # wake (SLEEP=0), gyro PLL clock
            self._sleep(WAKE_SETTLE_S)
            for reg, value in settings.items():
                self._write_reg(reg, value)
            self._verify({PWR_MGMT_1: CLKSEL_PLL_XGYRO, **settings})
        except DeviceIOError as exc:
            raise DeviceInitError(f"configuring {self.chip}: {exc.args[0]}", exc.errno) from exc
        log.info(
            "%s %s: %.1f Hz, +-%d deg/s, +-%d g, DLPF %d Hz",
            self.chip,
            self._where,
            self.actual_rate,
            cfg.gyro_range,
            cfg.accel_range,
            cfg.dlpf,
        )

    def _verify(self, written: dict[int, int]) -> None:
        """Read every written register back; one that did not take is a DeviceInitError."""
        for reg, want in written.items():
            got = self._read_reg(reg)
            mask = {PWR_MGMT_1: 0x7B, ACCEL_CONFIG2: 0x0F}.get(reg, 0xFF)  # reserved bits out
            if got & mask != want & mask:
                raise DeviceInitError(
                    f"{self.chip} {self._where} refused its configuration: register "
                    f"{REGISTER_NAMES[reg]} (0x{reg:02x}) reads 0x{got:02x}, wrote 0x{want:02x}"
                )

    def _reset(self) -> None:
        """DEVICE_RESET, wait ``RESET_WAIT_S``, then poll until the bit clears (deadline)."""
        self._write_reg(PWR_MGMT_1, PWR_RESET)
        self._sleep(RESET_WAIT_S)
        until = self._clock() + int(RESET_DEADLINE_S * 1e9)
        while True:
            try:
                value = self._read_reg(PWR_MGMT_1)
            except DeviceIOError as exc:
                # the chip may NACK while it resets; only the deadline ends the wait
                if self._clock() > until:
                    raise DeviceTimeoutError(
                        f"{self.chip} {self._where}: no answer after reset", exc.errno
                    ) from exc
                self._sleep(0.005)
                continue
            if not value & PWR_RESET:
                return
            if self._clock() > until:
                raise DeviceTimeoutError(
                    f"{self.chip} {self._where}: DEVICE_RESET did not clear within "
                    f"{RESET_WAIT_S + RESET_DEADLINE_S:.1f} s"
                )
            self._sleep(0.005)

    def _close(self) -> None:
        if self._shared is None:
            return
        try:
            self._write_reg(PWR_MGMT_1, PWR_SLEEP)  # leave the chip asleep (3.6 mA -> 5 uA)
        except DeviceIOError as exc:
            log.warning("putting %s to sleep: %s", self._where, exc)
        release_bus(self._shared)
        self._shared = None

    # ------------------------------------------------------------------ samples
    def _read(self, timeout: float | None) -> ImuSample | None:
        start = self._clock()
        limit = None if timeout is None else start + int(max(0.0, timeout) * 1e9)
        due = self._next_ns
        if limit is not None and due > limit:
            self._sleep(max(0.0, (limit - start) / 1e9))
            return None
        if due > start:
            self._sleep((due - start) / 1e9)
        if self.config.data_ready:
            if not self._wait_data_ready(limit):
                return None
            raw = self._xfer(
                "burst read of", self._shared.bus.read_i2c_block_data, ACCEL_XOUT_H, 14
            )
        else:
            raw = self._read_fresh(limit)
        now = self._clock()
        self._count(now)
        # next slot; a reader late by more than one period resynchronises instead of bursting
        self._next_ns = due + self._period_ns
        if now - self._next_ns > self._period_ns:
            self.overruns += 1
            self._next_ns = now + self._period_ns
        return self.convert(raw, now)

    def _read_fresh(self, limit: int | None) -> list[int]:
        """INT_STATUS and the data in one burst, again while DATA_RDY says it is a repeat."""
        wait = 1.0 / (8.0 * self.actual_rate)
        for attempt in range(STALE_REREADS + 1):
            block = self._xfer(
                "burst read of", self._shared.bus.read_i2c_block_data, INT_STATUS, 15
            )
            if block[0] & DATA_RDY:
                break
            self.duplicates += 1
            if attempt == STALE_REREADS or (limit is not None and self._clock() >= limit):
                break
            self._sleep(wait)
        return block[1:]

    def _count(self, now: int) -> None:
        """Count the conversions missed since the last read (host time / the chip's period)."""
        if self._last_read_ns is not None:
            missed = round((now - self._last_read_ns) * self.actual_rate / 1e9) - 1
            self.skipped += max(0, missed)
        self._last_read_ns = now

    def _wait_data_ready(self, limit: int | None) -> bool:
        """Poll INT_STATUS.DATA_RDY; False when ``limit`` passes first.

        Raises
        ------
        DeviceTimeoutError
            No data-ready within 10 sample periods although the caller's timeout allowed it.
        """
        give_up = self._clock() + 10 * self._period_ns
        while True:
            if self._read_reg(INT_STATUS) & DATA_RDY:
                return True
            now = self._clock()
            if limit is not None and now >= limit:
                return False
            if now >= give_up:
                raise DeviceTimeoutError(
                    f"{self.chip} {self._where}: no DATA_RDY for 10 sample periods"
                )
            self._sleep(min(self._period_ns / 4e9, 0.002))

    def convert(self, raw: list[int] | bytes, t_host_ns: int) -> ImuSample:
        """Scale one 14-byte burst (ACCEL_XOUT_H..GYRO_ZOUT_L) to SI units.

        Parameters
        ----------
        raw
            14 bytes: accel x/y/z, temperature, gyro x/y/z as big-endian int16.
        t_host_ns
            Host monotonic time of the read, ns.
        """
        if len(raw) != 14:
            raise DeviceIOError(f"burst read of {self._where}: {len(raw)} bytes, expected 14")
        v = [_int16(raw[i], raw[i + 1]) for i in range(0, 14, 2)]
        a = G / self._accel_lsb
        w = DEG / self._gyro_lsb
        sens, offset = self._temp_scale
        return ImuSample(
            gyro=(v[4] * w, v[5] * w, v[6] * w),
            accel=(v[0] * a, v[1] * a, v[2] * a),
            t_host_ns=t_host_ns,
            t_device_ns=None,
            temperature=v[3] / sens + offset,
        )

"""The MPU-6050 driver against a fake I2C adapter at smbus2's ioctl boundary (tests/fakes)."""

from __future__ import annotations

import errno
import math

import numpy as np
import pytest
import smbus2

from hal.errors import DeviceInitError, DeviceIOError, DeviceTimeoutError
from hal.imu import mpu6050 as mpu
from hal.imu import open_imu
from hal.imu.bus import acquire_bus, open_buses, release_bus
from hal.uri import DeviceUri
from tests.fakes.fake_i2c import (
    ACCEL_LSB,
    DEG,
    GYRO_LSB,
    FakeClock,
    FakeI2CAdapter,
    FakeMpu6050,
    G,
    load_sensor_data_csv,
)

FAST = "rate=1000&dlpf=188"


def ramp(n):
    """n distinct samples (a gyro ramp, 0.001 rad/s apart), so that repeats and gaps show."""
    return [((0.001 * k, 0.0, 0.0), (0.0, 0.0, G), 25.0) for k in range(n)]


@pytest.fixture(autouse=True)
def clock(monkeypatch):
    """One fake clock for the driver (its waits and pacing) and the chip (its sample period):
    the datasheets' waits are kept, and take no real time."""
    fake = FakeClock()
    monkeypatch.setattr(mpu, "CLOCK", fake)
    monkeypatch.setattr(mpu, "SLEEP", fake.sleep)
    return fake


def make_adapter(monkeypatch, samples=(), **chip) -> tuple[FakeI2CAdapter, FakeMpu6050]:
    chip.setdefault("clock", mpu.CLOCK)
    chip_model = FakeMpu6050(samples, **chip)
    adapter = FakeI2CAdapter("/dev/i2c-1", {0x68: chip_model}).install(monkeypatch)
    return adapter, chip_model


def step(full_scale: int, unit: float) -> float:
    """One LSB of a +-full_scale range (deg/s or g), in SI units."""
    lsb = GYRO_LSB[full_scale] if unit == DEG else ACCEL_LSB[full_scale]
    return unit / lsb


def test_fake_is_reached_through_real_smbus2(monkeypatch):
    adapter, chip = make_adapter(monkeypatch)
    with smbus2.SMBus(1) as bus:
        assert bus.read_byte_data(0x68, 0x75) == 0x68
        bus.write_byte_data(0x68, 0x1B, 0x18)
        assert bus.read_i2c_block_data(0x68, 0x1B, 2) == [0x18, 0x00]
        with pytest.raises(OSError) as info:
            bus.read_byte_data(0x50, 0x00)  # nobody at 0x50
        assert info.value.errno == errno.EREMOTEIO
    assert chip.gyro_range == 2000 and adapter.open_fds == 0


@pytest.mark.parametrize(
    ("gyro_range", "accel_range"),
    [(250, 2), (500, 4), (2000, 16)],
    ids=["250-2g", "500-4g", "2000-16g"],
)
def test_reads_back_real_imu_samples_within_one_step(
    monkeypatch, shared_data, gyro_range, accel_range
):
    samples = load_sensor_data_csv(shared_data / "imu" / "sensor_data.csv", limit=40)
    # the real recording peaks at 365 deg/s: keep only what the narrow range can hold
    limit = gyro_range * DEG * 0.99
    samples = [s for s in samples if max(map(abs, s[0])) < limit]
    _, chip = make_adapter(monkeypatch, samples)
    uri = f"i2c:///dev/i2c-1?{FAST}&gyro_range={gyro_range}&accel_range={accel_range}"
    with open_imu(uri) as imu:
        assert imu.chip == "MPU-6050"
        got = [imu.read(1.0) for _ in samples]
        assert not chip.sleeping and chip.resets == 1
        assert sorted(set(chip.served)) == list(range(len(samples)))  # each one, none missed
    assert chip.gyro_range == gyro_range and chip.accel_range == accel_range
    g_step, a_step = step(gyro_range, DEG), step(accel_range, G)
    for (gyro, accel, temp), sample in zip(samples, got, strict=True):
        assert np.allclose(sample.gyro, gyro, rtol=0, atol=g_step / 2 + 1e-12)
        assert np.allclose(sample.accel, accel, rtol=0, atol=a_step / 2 + 1e-12)
        assert abs(sample.temperature - temp) <= 0.5 / 340
    assert chip.sleeping, "close() puts the chip back to sleep"


def test_reads_back_simulated_imu(monkeypatch):
    from sim.imu import ImuNoise, simulate_imu
    from sim.walk import rotation_trajectory

    trajectory, _ = rotation_trajectory(np.zeros(3), 3)
    series = simulate_imu(trajectory, rate_hz=200.0, noise=ImuNoise.none(), t_end=0.1)
    samples = [(tuple(g), tuple(a), 30.0) for g, a in zip(series.gyro, series.accel, strict=True)]
    make_adapter(monkeypatch, samples)
    with open_imu(f"i2c:///dev/i2c-1?{FAST}&gyro_range=250&accel_range=2") as imu:
        got = [imu.read(1.0) for _ in samples]
    gyro = np.array([s.gyro for s in got])
    accel = np.array([s.accel for s in got])
    assert np.abs(gyro - series.gyro).max() <= step(250, DEG) / 2 + 1e-12
    assert np.abs(accel - series.accel).max() <= step(2, G) / 2 + 1e-12
    assert abs(accel[:, 2].mean() - G) < 0.05  # the helmet is level: gravity on +z (FLU)


def test_configuration_registers(monkeypatch):
    _, chip = make_adapter(monkeypatch, [((0, 0, 0), (0, 0, G), 25.0)])
    imu = open_imu("i2c:///dev/i2c-1?rate=200&gyro_range=1000&accel_range=8&dlpf=42")
    imu.open()
    try:
        assert chip.regs[mpu.SMPLRT_DIV] == 4  # 1 kHz / (1 + 4) = 200 Hz
        assert chip.regs[mpu.CONFIG] == 3  # DLPF_CFG 3 = 42 Hz gyro
        assert chip.regs[mpu.GYRO_CONFIG] == 2 << 3
        assert chip.regs[mpu.ACCEL_CONFIG] == 2 << 3
        assert chip.regs[mpu.PWR_MGMT_1] == mpu.CLKSEL_PLL_XGYRO
        assert imu.config.actual_rate == 200.0
    finally:
        imu.close()


def test_paces_at_the_configured_rate(monkeypatch):
    _, chip = make_adapter(monkeypatch, ramp(30))
    with open_imu("i2c:///dev/i2c-1?rate=500&dlpf=188&gyro_range=250") as imu:
        got = [imu.read(1.0) for _ in range(21)]
        assert imu.skipped == 0
    stamps = [s.t_host_ns for s in got]
    assert np.mean(np.diff(stamps)) == pytest.approx(2e6, rel=0.03)  # 500 Hz: the chip's rate
    # each returned sample is a new one: repeats (the host paces 3 % fast) were read again
    returned = [round(s.gyro[0] / 0.001) for s in got]
    assert returned == list(range(21))


def test_data_ready_polling(monkeypatch):
    _, chip = make_adapter(monkeypatch, [((0.1, 0, 0), (0, 0, G), 25.0)] * 3)
    with open_imu(f"i2c:///dev/i2c-1?{FAST}&data_ready=1") as imu:
        assert chip.regs[mpu.INT_ENABLE] == 1
        got = [imu.read(0.5) for _ in range(3)]
        assert all(s is not None for s in got)
        # no new conversion: a timeout shorter than 10 periods runs out -> None
        assert imu.read(0.004) is None
        # a chip that stops converting for 10 periods (10 ms at 1 kHz) is a fault
        with pytest.raises(DeviceTimeoutError, match="no DATA_RDY"):
            imu.read(0.5)


def test_temperature_formula_per_chip(monkeypatch):
    _, chip = make_adapter(monkeypatch, [((0, 0, 0), (0, 0, G), 40.0)], who_am_i=0x71)
    with open_imu(f"i2c:///dev/i2c-1?{FAST}") as imu:
        assert imu.chip == "MPU-9250"
        sample = imu.read(1.0)
    assert abs(sample.temperature - 40.0) <= 0.5 / 333.87 + 1e-9


def test_short_nack_burst_is_retried(monkeypatch):
    adapter, _ = make_adapter(monkeypatch, [((0.5, -0.5, 0.25), (1, 2, 3), 25.0)] * 5)
    with open_imu(f"i2c:///dev/i2c-1?{FAST}") as imu:
        imu.read(1.0)
        adapter.nack(2)  # two failed transfers, the third attempt succeeds
        sample = imu.read(1.0)
        assert imu.retries == 2
    assert math.isclose(sample.gyro[0], 0.5, abs_tol=step(500, DEG))


def test_stuck_bus_raises_device_io_error_with_errno(monkeypatch):
    adapter, _ = make_adapter(monkeypatch, [((0, 0, 0), (0, 0, G), 25.0)] * 5)
    imu = open_imu(f"i2c:///dev/i2c-1?{FAST}")
    imu.open()
    adapter.stuck(errno.ETIMEDOUT)
    before = adapter.transfers
    with pytest.raises(DeviceIOError) as info:
        imu.read(1.0)
    assert info.value.errno == errno.ETIMEDOUT
    assert adapter.transfers - before == mpu.RETRIES + 1  # bounded: 1 try + 3 retries
    assert "0x68 on /dev/i2c-1" in str(info.value)
    imu.close()  # closing a stuck bus logs, never raises
    assert open_buses() == {}


def test_long_nack_burst_is_a_fault(monkeypatch):
    adapter, _ = make_adapter(monkeypatch, [((0, 0, 0), (0, 0, G), 25.0)] * 5)
    with open_imu(f"i2c:///dev/i2c-1?{FAST}") as imu:
        adapter.nack(10)
        with pytest.raises(DeviceIOError) as info:
            imu.read(1.0)
        assert info.value.errno == errno.EREMOTEIO


def test_wrong_who_am_i_is_an_actionable_init_error(monkeypatch):
    adapter, _ = make_adapter(monkeypatch, who_am_i=0x3F)
    imu = open_imu("i2c:///dev/i2c-1?address=0x68")
    with pytest.raises(DeviceInitError) as info:
        imu.open()
    text = str(info.value)
    assert "got 0x3f at 0x68 on /dev/i2c-1: not an MPU-6050 family chip" in text
    assert "AD0 pin selects 0x68/0x69" in text
    assert not imu.is_open and adapter.open_fds == 0 and open_buses() == {}


def test_nothing_at_the_address(monkeypatch):
    make_adapter(monkeypatch)
    with pytest.raises(DeviceInitError) as info:
        open_imu("i2c:///dev/i2c-1?address=0x69").open()
    assert info.value.errno == errno.EREMOTEIO
    assert "no device answers at 0x69 on /dev/i2c-1" in str(info.value)


def test_missing_bus_node(monkeypatch):
    make_adapter(monkeypatch)
    with pytest.raises(DeviceInitError) as info:
        open_imu("i2c:///dev/i2c-7").open()
    assert info.value.errno == errno.ENOENT and "/dev/i2c-7" in str(info.value)


def test_reset_that_never_clears_times_out(monkeypatch):
    monkeypatch.setattr(mpu, "RESET_DEADLINE_S", 0.03)
    make_adapter(monkeypatch, reset_reads=10**6)
    with pytest.raises(DeviceTimeoutError, match="DEVICE_RESET did not clear"):
        open_imu("i2c:///dev/i2c-1").open()
    assert open_buses() == {}


def test_two_drivers_share_one_bus(monkeypatch):
    a = FakeMpu6050([((0, 0, 0), (0, 0, G), 25.0)] * 3, clock=mpu.CLOCK)
    b = FakeMpu6050(who_am_i=0x70, clock=mpu.CLOCK)
    b.samples = [((0, 0, 0), (0, 0, -G), 25.0)] * 3
    adapter = FakeI2CAdapter("/dev/i2c-1", {0x68: a, 0x69: b}).install(monkeypatch)
    with (
        open_imu(f"i2c:///dev/i2c-1?{FAST}&address=0x68") as imu_a,
        open_imu(f"i2c:///dev/i2c-1?{FAST}&address=0x69") as imu_b,
    ):
        assert adapter.opens == 1 and open_buses() == {"/dev/i2c-1": 2}
        assert imu_a.read(1.0).accel[2] > 9 and imu_b.read(1.0).accel[2] < -9
        assert imu_b.chip == "MPU-6500"
    assert open_buses() == {} and adapter.open_fds == 0


def test_probe_mpu(monkeypatch):
    chip = FakeMpu6050(who_am_i=0x71, clock=mpu.CLOCK)
    FakeI2CAdapter("/dev/i2c-1", {0x68: chip}).install(monkeypatch)
    shared = acquire_bus(1)
    try:
        assert mpu.probe_mpu(shared.bus, 0x68) == "MPU-9250"
        assert mpu.probe_mpu(shared.bus, 0x69) is None
    finally:
        release_bus(shared)


@pytest.mark.parametrize(
    "query",
    ["gyro_range=300", "accel_range=3", "dlpf=50", "rate=5000", "address=0x99", "speed=1"],
)
def test_bad_uri_options(query):
    with pytest.raises(ValueError, match="device URI"):
        mpu.parse_config(DeviceUri.parse(f"i2c:///dev/i2c-1?{query}"))


def test_convert_sign_and_scale():
    imu = mpu.Mpu6050Imu(DeviceUri.parse("i2c:///dev/i2c-1?gyro_range=250&accel_range=2"))
    raw = [0x40, 0x00, 0xC0, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x83, 0xFF, 0x7D, 0x00, 0x00]
    sample = imu.convert(raw, 0)
    assert sample.accel[0] == pytest.approx(G)  # 0x4000 = 16384 counts = 1 g at +-2 g
    assert sample.accel[1] == pytest.approx(-G)
    assert sample.gyro[0] == pytest.approx(1.0 * DEG)  # 131 counts = 1 deg/s at 250 deg/s
    assert sample.gyro[1] == pytest.approx(-1.0 * DEG)
    assert sample.temperature == pytest.approx(36.53)


# ------------------------------------------------------------------ issue 12: the real chips
STILL = ((0.0, 0.0, 0.0), (0.0, 0.0, G), 25.0)


@pytest.mark.parametrize("who", [0x70, 0x71, 0x73])
def test_6500_family_gets_its_own_accel_filter(monkeypatch, who):
    """ACCEL_CONFIG2 (0x1D) is the 6500 family's accelerometer filter: written with the gyro's
    index (dlpf=20 -> A_DLPF_CFG 4, 21.2 Hz) and FCHOICE_B 0; never written on the 6050."""
    _, chip = make_adapter(monkeypatch, [STILL], who_am_i=who)
    with open_imu("i2c:///dev/i2c-1?rate=100&dlpf=20"):
        assert chip.regs[mpu.ACCEL_CONFIG2] == 4
        assert chip.regs[mpu.CONFIG] == 4
    _, chip_6050 = make_adapter(monkeypatch, [STILL], who_am_i=0x68)
    with open_imu("i2c:///dev/i2c-1?rate=100&dlpf=20"):
        assert mpu.ACCEL_CONFIG2 not in {reg for reg, _ in chip_6050.writes}


@pytest.mark.parametrize(("who", "rate"), [(0x68, 8000.0 / 40), (0x70, 8000.0), (0x71, 8000.0)])
def test_sample_rate_per_chip_with_the_widest_filter(monkeypatch, who, rate):
    """dlpf=256 (DLPF_CFG 0): the 6050 divides its 8 kHz by 1 + SMPLRT_DIV; the 6500 family
    ignores the divider and runs at 8 kHz, so a 200 Hz reader skips 39 of every 40 samples."""
    _, chip = make_adapter(monkeypatch, ramp(2000), who_am_i=who)
    with open_imu("i2c:///dev/i2c-1?rate=200&dlpf=256") as imu:
        assert imu.actual_rate == rate == chip.sample_rate()
        got = [imu.read(1.0) for _ in range(5)]
        assert all(s is not None for s in got)
        assert imu.skipped == (0 if who == 0x68 else 4 * 39)
    assert np.diff(sorted(set(chip.served))).tolist() == [1 if who == 0x68 else 40] * 4


def test_reset_waits_the_start_up_time_on_the_injected_clock(monkeypatch, clock):
    """DEVICE_RESET clears at once on this chip: the driver still waits the 100 ms that Linux's
    inv_mpu6050 waits, and the gyro start-up after waking it; all on the injected clock."""
    make_adapter(monkeypatch, [STILL], reset_reads=0)
    t0 = clock()
    with open_imu(f"i2c:///dev/i2c-1?{FAST}"):
        assert mpu.RESET_WAIT_S in clock.slept and mpu.WAKE_SETTLE_S in clock.slept
        assert clock() - t0 >= (mpu.RESET_WAIT_S + mpu.WAKE_SETTLE_S) * 1e9


@pytest.mark.parametrize(
    ("register", "name"),
    [(0x1A, "CONFIG"), (0x19, "SMPLRT_DIV"), (0x1B, "GYRO_CONFIG"), (0x1D, "ACCEL_CONFIG2")],
)
def test_a_register_that_did_not_take_is_named(monkeypatch, register, name):
    adapter, _ = make_adapter(monkeypatch, [STILL], who_am_i=0x71, frozen={register})
    imu = open_imu("i2c:///dev/i2c-1?rate=200&gyro_range=1000&dlpf=42")
    with pytest.raises(DeviceInitError, match=rf"register {name} \(0x{register:02x}\) reads"):
        imu.open()
    assert not imu.is_open and open_buses() == {} and adapter.open_fds == 0


@pytest.mark.parametrize(("who", "power_on"), [(0x68, 0x40), (0x70, 0x01), (0x71, 0x01)])
def test_fake_reset_values_per_chip(who, power_on):
    chip = FakeMpu6050(who_am_i=who)
    assert chip.regs[mpu.PWR_MGMT_1] == power_on
    assert chip.sleeping == (who == 0x68)  # the 6050 wakes up asleep, the 6500 family awake


def test_data_ready_sets_once_per_period_and_clears_on_read(monkeypatch, clock):
    chip = FakeMpu6050(ramp(10), who_am_i=0x70, clock=clock)
    chip.write(mpu.PWR_MGMT_1, [0x01])
    chip.write(mpu.CONFIG, [1])
    chip.write(mpu.SMPLRT_DIV, [9])  # 100 Hz
    assert chip.read(mpu.INT_STATUS) == [1]
    assert chip.read(mpu.INT_STATUS) == [0]  # cleared by the read
    clock.advance(0.004)
    assert chip.read(mpu.INT_STATUS) == [0]  # no new conversion yet
    clock.advance(0.006)
    assert chip.read(mpu.INT_STATUS) == [1]


@pytest.mark.parametrize("drift", [0.02, 0.0, -0.02])
def test_host_paced_polling_across_the_chip_clock_tolerance(monkeypatch, drift):
    """The chip's oscillator 2 % slow or fast (the datasheets' tolerance over temperature):
    the host, pacing 3 % fast on its own clock, sees repeats (DATA_RDY clear), counts them and
    reads again; it returns every sample once, in order, none missed."""
    _, chip = make_adapter(monkeypatch, ramp(300), drift=drift)
    with open_imu("i2c:///dev/i2c-1?rate=100&dlpf=42&gyro_range=250") as imu:
        got = [imu.read(1.0) for _ in range(200)]
        steps = np.diff(chip.served)
        assert imu.duplicates == int((steps == 0).sum()) > 0
        assert imu.skipped == 0
    assert [round(s.gyro[0] / 0.001) for s in got] == list(range(200))


def test_a_stalled_reader_counts_what_it_missed(monkeypatch, clock):
    _, chip = make_adapter(monkeypatch, ramp(300))
    with open_imu("i2c:///dev/i2c-1?rate=100&dlpf=42&gyro_range=250") as imu:
        for _ in range(10):
            imu.read(1.0)
        clock.advance(0.1)  # the host was busy for 100 ms: 10 conversions came and went
        for _ in range(10):
            imu.read(1.0)
        gaps = int(np.maximum(np.diff(chip.served) - 1, 0).sum())
        assert gaps >= 9 and imu.skipped == gaps and imu.overruns == 1


def test_data_ready_mode_never_returns_a_repeat(monkeypatch):
    _, chip = make_adapter(monkeypatch, ramp(300), drift=0.05)
    with open_imu("i2c:///dev/i2c-1?rate=100&dlpf=42&data_ready=1") as imu:
        for _ in range(100):
            imu.read(1.0)
        assert imu.duplicates == 0
    assert (np.diff(chip.served) >= 1).all()


def test_address_held_by_a_kernel_driver(monkeypatch):
    chip = FakeMpu6050([STILL], clock=mpu.CLOCK)
    FakeI2CAdapter("/dev/i2c-1", {0x68: chip}, claimed={0x68}).install(monkeypatch)
    with pytest.raises(DeviceInitError) as info:
        open_imu("i2c:///dev/i2c-1").open()
    assert info.value.errno == errno.EBUSY
    assert "0x68 on /dev/i2c-1" in str(info.value) and "kernel driver" in str(info.value)
    assert open_buses() == {}

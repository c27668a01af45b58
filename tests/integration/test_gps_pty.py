"""The real SerialGps reading a real pseudo-terminal fed with real receiver logs (gpsfake-style).

A writer thread plays a gpsd regression log into the pty master, one epoch at a time, 20 times
faster than the receiver sent it (1 s epochs -> 50 ms); SerialGps opens the slave path through
pyserial exactly as it opens /dev/ttyUSB0. The fixes must agree with gpsd's decoding (.chk).
"""

from __future__ import annotations

import errno
import os
import threading
import time
import tty
from pathlib import Path

import pytest

from hal.errors import DeviceIOError
from hal.gps import open_gps
from hal.gps.nmea import fix_to_json
from tests.fakes import fake_clock
from tests.unit.test_nmea import differences, gpsd_tpv

SPEEDUP = 20.0
#: two and a half epochs of a u-blox receiver (RMC + GGA, 7 satellites)
EPOCHS = (
    b"$GPRMC,175504.00,A,3825.60966,N,02708.53787,E,0.142,113.02,111206,,,A*6F",
    b"$GPGGA,175504.00,3825.60966,N,02708.53787,E,1,07,1.24,58.1,M,37.7,M,,*61",
    b"$GPRMC,175505.00,A,3825.60968,N,02708.53789,E,0.106,112.88,111206,,,A*6D",
    b"$GPGGA,175505.00,3825.60968,N,02708.53789,E,1,07,1.24,58.1,M,37.7,M,,*60",
    b"$GPRMC,175506.00,A,3825.60970,N,02708.53791,E,0.100,112.80,111206,,,A*60",
)
TIMED = (b"GGA", b"RMC", b"GLL", b"ZDA", b"GNS")


def epochs(log: Path) -> list[bytes]:
    """The log's sentences in bursts: a new burst where the time of a timed sentence changes."""
    bursts: list[list[bytes]] = [[]]
    last_time = None
    for line in log.read_bytes().splitlines(keepends=True):
        if line.startswith(b"#") or not line.strip():
            continue
        fields = line.split(b",")
        if len(fields) > 1 and fields[0][3:6] in TIMED:
            stamp = fields[5 if fields[0][3:6] == b"GLL" else 1]
            if last_time is not None and stamp and stamp != last_time and bursts[-1]:
                bursts.append([])
            last_time = stamp or last_time
        bursts[-1].append(line.rstrip(b"\r\n") + b"\r\n")
    return [b"".join(b) for b in bursts if b]


class PtyFeeder(threading.Thread):
    """Writes bursts into a pty master at ``1 / SPEEDUP`` s per epoch; closes it when asked:
    after ``close_after`` bursts, once ``close_now`` is set (at once if it is not given)."""

    def __init__(self, master: int, bursts: list[bytes], close_after: int | None = None):
        super().__init__(daemon=True)
        self.master, self.bursts, self.close_after = master, bursts, close_after
        self.done = threading.Event()
        self.close_now: threading.Event | None = None

    def run(self) -> None:
        try:
            for i, burst in enumerate(self.bursts):
                if self.close_after is not None and i == self.close_after:
                    if self.close_now is not None:
                        self.close_now.wait(20.0)
                    os.close(self.master)  # the receiver vanishes mid-stream
                    self.master = -1
                    return
                view = memoryview(burst)
                while view:  # a pty takes a few KB at a time
                    view = view[os.write(self.master, view) :]
                time.sleep(1.0 / SPEEDUP)
        finally:
            self.done.set()


@pytest.fixture
def pty_pair():
    master, slave = os.openpty()
    tty.setraw(slave)  # no echo back into the master, no CR/LF translation
    path = os.ttyname(slave)
    yield master, path
    for fd in (master, slave):
        try:
            os.close(fd)
        except OSError:
            pass


@pytest.mark.timeout(30)
@pytest.mark.parametrize("name", ["ublox-lea-4s", "nl402u", "mtk-3329"])
def test_serial_gps_over_a_pty_matches_gpsd(name, pty_pair, shared_data):
    master, path = pty_pair
    log = shared_data / "nmea" / f"{name}.log"
    timed, _ = gpsd_tpv(log.with_suffix(".log.chk"))
    bursts = epochs(log)
    fixes = []
    with open_gps(f"{path}?baudrate=4800") as gps:  # a bare /dev path means serial:
        assert type(gps).__name__ == "SerialGps"
        feeder = PtyFeeder(master, bursts)
        feeder.start()
        while True:  # until the line has been quiet for 0.5 s after the last burst
            fix = gps.read(0.5)
            if fix is not None:
                fixes.append(fix)
            elif feeder.done.is_set():
                break
        assert gps.bad_sentences == 0
    ours = [fix_to_json(f) for f in fixes]
    diff = differences(ours, timed)
    # a live stream has no end: the last epoch stays open until a next one starts
    assert diff in ([], [f"{max(timed)} gpsd-only"]), diff
    assert len({f["utc"] for f in ours} & set(timed)) >= len(timed) - 1
    assert all(f.t_host_ns > 0 for f in fixes)


@pytest.mark.timeout(30)
def test_pty_closed_mid_stream_is_a_device_io_error(pty_pair, shared_data):
    master, path = pty_pair
    bursts = epochs(shared_data / "nmea" / "nl402u.log")
    gps = open_gps(f"serial://{path}")
    gps.open()
    feeder = PtyFeeder(master, bursts, close_after=4)
    feeder.close_now = threading.Event()  # the receiver vanishes once 2 fixes were read
    feeder.start()
    got = 0
    while got < 2:  # 4 bursts: 3 complete epochs (the 4th ends only when a 5th starts)
        if gps.read(1.0) is not None:
            got += 1
    feeder.close_now.set()
    assert feeder.done.wait(20.0)
    # a vanished receiver does not hang the reader (nor give None for ever): the error comes
    # at the first read after what was already buffered (at most the 3rd epoch's fix), each
    # read on its own timeout; counted in reads, not in wall time a loaded machine stretches
    reads = 0
    with pytest.raises(DeviceIOError) as info:
        while reads < 3:
            reads += 1
            if gps.read(0.5) is not None:
                got += 1
    assert got <= 3 and reads <= 2, (got, reads)
    assert info.value.errno is not None  # EIO from the pty, or EIO for "ready but no data"
    gps.close()


def test_serial_gps_over_pyserial_loop_url():
    """``loop://`` (pyserial's loopback) through the same backend: what is written comes back."""
    log = b"".join(line + b"\r\n" for line in EPOCHS[:3])
    with open_gps("loop://?baudrate=4800") as gps:
        assert gps.read(0) is None  # a poll of an empty line: nothing yet
        gps._port.write(log)
        fix = gps.read(0)  # a poll reads what is already buffered: the first epoch is whole
        assert gps.read(0) is None  # the second epoch is still open
    assert fix is not None and fix.mode == 3 and fix.sats == 7
    assert fix.lat == pytest.approx(38.426827667, abs=1e-6)


@pytest.mark.parametrize(
    ("uri", "message"),
    [
        ("serial:///dev/ttyUSB9?parity=E", "unknown option(s) parity"),
        ("loop://?bogus=1", "unknown option(s) bogus; loop: accepts baudrate, rollover, logging"),
        ("loop://?baudrate=fast", "baudrate='fast' is not an integer"),
        ("loop://?rollover=yesterday", "rollover='yesterday'"),
    ],
)
def test_bad_serial_uris(uri, message):
    with pytest.raises(ValueError, match="GPS URI") as info:
        open_gps(uri)
    assert message in str(info.value)


class EndlessNoise:
    """A port that always has 4 KB of binary noise waiting: no epoch ever completes. Each read
    takes ``read_s`` of ``clock`` (the deadline clock, :data:`hal.device.MONOTONIC`)."""

    in_waiting = 4096

    def __init__(self, clock, read_s: float) -> None:
        self.clock, self.read_s, self.reads = clock, read_s, 0

    def read(self, size: int) -> bytes:
        self.reads += 1
        self.clock.advance(self.read_s)
        return b"\xff" * size

    def close(self) -> None:
        pass


@pytest.mark.timeout(10)
def test_endless_noise_cannot_hold_read_past_its_timeout(monkeypatch):
    clock = fake_clock.install(monkeypatch)  # the deadline's clock moves only with the reads
    with open_gps("loop://") as gps:
        gps._port.close()
        gps._port = noise = EndlessNoise(clock, read_s=0.01)
        t0 = clock()
        assert gps.read(0.05) is None
        # it read while its 50 ms lasted (5 reads of 10 ms), then once more of what is
        # buffered, and returned: 10 ms past its timeout at most, never held by the noise
        assert noise.reads <= 7 and clock() - t0 <= 0.05 + 0.02 + 1e-9, noise.reads
        reads = noise.reads
        assert gps.read(0) is None  # a poll reads once, even with more always waiting
        assert noise.reads == reads + 1
        assert gps.bad_sentences > 0


def test_value_pyserial_refuses_is_named():
    with pytest.raises(ValueError, match=r"'loop://\?baudrate=-1'.*Not a valid baudrate: -1"):
        open_gps("loop://?baudrate=-1").open()


def test_missing_port_is_an_init_error():
    from hal.errors import DeviceInitError

    gps = open_gps("/dev/ttyNOSUCHPORT0")
    with pytest.raises(DeviceInitError) as info:
        gps.open()
    assert info.value.errno == errno.ENOENT and "/dev/ttyNOSUCHPORT0" in str(info.value)


# ------------------------------------------------------------------ issue 12: exclusive, socket
def test_a_port_held_by_another_program_is_a_clear_init_error(pty_pair):
    """exclusive=True: a second opener (here a second SerialGps; gpsd or ModemManager on a
    helmet) gets a one-line DeviceInitError naming the port, not a share of its bytes."""
    from hal.errors import DeviceInitError

    _, path = pty_pair
    with open_gps(f"serial://{path}") as first:
        assert first.is_open
        second = open_gps(f"serial://{path}")
        with pytest.raises(DeviceInitError, match=r"in use by another program") as info:
            second.open()
        assert path in str(info.value) and info.value.errno == errno.EBUSY
        if os.geteuid() != 0:  # TIOCEXCL: a plain open by another program fails too (not root)
            with pytest.raises(OSError) as busy:
                os.open(path, os.O_RDWR | os.O_NOCTTY)
            assert busy.value.errno == errno.EBUSY
    with open_gps(f"serial://{path}") as again:  # released on close
        assert again.is_open


@pytest.mark.timeout(20)
def test_socket_url_is_read_in_blocks():
    """On socket:// pyserial's in_waiting is 0 or 1: read a byte at a time and a 10 Hz receiver
    costs ~700 reads a second; the backend takes what the socket holds per read."""
    import socket

    log = b"".join(line + b"\r\n" for line in EPOCHS)
    server = socket.create_server(("127.0.0.1", 0))
    port = server.getsockname()[1]
    opened, done = threading.Event(), threading.Event()

    def serve():
        conn, _ = server.accept()
        with conn:
            # pyserial's socket open() ends with reset_input_buffer(), which discards what
            # arrived meanwhile; a receiver streams on, so the server sends once the test is in
            opened.wait(10.0)
            conn.sendall(log)
            done.wait(10.0)  # keep the connection open while the test reads

    threading.Thread(target=serve, daemon=True).start()
    try:
        with open_gps(f"socket://127.0.0.1:{port}") as gps:
            reads = []
            real_read = gps._port.read

            def counting_read(size=1):
                data = real_read(size)
                reads.append(len(data))
                return data

            gps._port.read = counting_read
            opened.set()
            fixes = [gps.read(5.0) for _ in range(2)]
    finally:
        done.set()
        server.close()
    assert all(f is not None and f.sats == 7 for f in fixes), (fixes, reads)
    # reads that brought data (a poll before the bytes arrive brings none, and a busy machine
    # may poll a few times): a byte per read would be ~370 of them
    data_reads = [n for n in reads if n]
    assert sum(reads) >= len(log) // 2 and len(data_reads) <= 10, reads

"""The NMEA decoder (hal/gps/nmea.py) and gpsd's own decodings of 62 real logs as the oracle."""

from __future__ import annotations

import datetime as dt
import json
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pynmeagps import NMEAReader

from device.cli import main
from hal.gps.nmea import KNOT, NmeaDecoder, NmeaError
from tests.conftest import SHARED_DATA

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "nmea"
UTC = dt.UTC


def checksum(body: str) -> str:
    """``$body*CS`` with NMEA's XOR checksum."""
    cs = 0
    for ch in body.encode():
        cs ^= ch
    return f"${body}*{cs:02X}"


def decode(*lines: str, **kw) -> tuple[list, NmeaDecoder]:
    dec = NmeaDecoder(**kw)
    out = list(dec.decode_lines(line.encode() + b"\r\n" for line in lines))
    return out, dec


GGA = checksum("GPGGA,123519.00,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,")
RMC = checksum("GPRMC,123519.00,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W")
GSA = checksum("GPGSA,A,3,04,05,,09,12,,,24,,,,,2.5,1.3,2.1")
VTG = checksum("GPVTG,054.7,T,034.4,M,005.5,N,010.2,K,A")


# ---------------------------------------------------------------------------- fields
def test_one_epoch_all_fields():
    (fix,), dec = decode(RMC, GGA, GSA, VTG)
    # 1994 is before the rollover reference: moved forward by 1024 weeks, as gpsd does
    assert fix.utc == dt.datetime(1994, 3, 23, 12, 35, 19, tzinfo=UTC) + dt.timedelta(weeks=1024)
    assert fix.lat == pytest.approx(48 + 7.038 / 60) and fix.lon == pytest.approx(11.5166666667)
    assert (fix.alt, fix.mode, fix.sats, fix.hdop) == (545.4, 3, 8, 0.9)
    assert fix.speed == pytest.approx(5.5 * KNOT)  # VTG came last in the epoch
    assert fix.course == pytest.approx(54.7)
    assert fix.sentences == (RMC, GGA, GSA, VTG)
    assert fix.t_device_ns == int(fix.utc.timestamp()) * 10**9
    assert dec.bad_sentences == 0


def test_rollover_can_be_switched_off():
    (fix,), _ = decode(RMC, rollover_before=None)
    assert fix.utc == dt.datetime(1994, 3, 23, 12, 35, 19, tzinfo=UTC)


def test_missing_fields_are_none_never_zero():
    gga = checksum("GNGGA,101010.00,,,,,0,,,,M,,M,,")
    rmc = checksum("GNRMC,101010.00,V,,,,,,,010125,,,N")
    (fix,), _ = decode(gga, rmc)
    assert fix.mode == 1
    assert fix.lat is fix.lon is fix.alt is fix.sats is fix.hdop is fix.speed is fix.course is None
    assert fix.utc is None  # no fix: the date of an invalid RMC is not trusted


def test_2d_fix_without_altitude_and_southern_western():
    gga = checksum("GPGGA,000001,3348.452,S,11821.142,W,1,05,1.8,,M,,M,,")
    rmc = checksum("GPRMC,000001,A,3348.452,S,11821.142,W,000.0,,130125,,")
    (fix,), _ = decode(rmc, gga)
    assert fix.mode == 2 and fix.alt is None and fix.course is None
    assert fix.lat < 0 and fix.lon < 0
    assert fix.utc == dt.datetime(2025, 1, 13, 0, 0, 1, tzinfo=UTC)


@pytest.mark.parametrize("talker", ["GP", "GN", "GL", "GA", "GB", "BD"])
def test_any_talker(talker):
    gga = checksum(f"{talker}GGA,120000.00,4404.13387,N,12118.85628,W,1,12,1.01,1144.8,M,-21.4,M,,")
    (fix,), _ = decode(gga)
    assert fix.mode == 3 and fix.lat == pytest.approx(44.0688978, abs=1e-7)


def test_epochs_split_when_time_changes_and_ender_is_learned():
    lines = []
    for s in range(3):
        lines += [
            checksum(f"GPRMC,0000{s:02d},A,4807.038,N,01131.000,E,0.0,0.0,130125,,"),
            checksum(f"GPGGA,0000{s:02d},4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,"),
            GSA,
        ]
    dec = NmeaDecoder()
    reported_at = []
    for i, line in enumerate(lines):
        if dec.feed_line(line.encode()):
            reported_at.append(i)
    # epoch 0 is reported when epoch 1 starts (line 3); from then on GSA, the learned cycle
    # ender, reports each epoch as soon as it arrives (line 5 = GSA of epoch 1)
    assert reported_at == [3, 5, 8]
    assert dec.flush() == []


def test_gsa_and_vtg_belong_to_the_epoch_in_progress():
    rmc2 = checksum("GPRMC,123520.00,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W")
    gsa2 = checksum("GPGSA,A,2,04,05,,09,,,,,,,,,2.5,1.3,2.1")
    fixes, _ = decode(RMC, GSA, rmc2, gsa2)
    assert [f.mode for f in fixes] == [3, 2]


def test_day_advances_past_midnight_without_a_new_date():
    rmc = checksum("GPRMC,235959.00,A,4807.038,N,01131.000,E,0.0,,311225,,")
    gga1 = checksum("GPGGA,000000.00,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,")
    gga2 = checksum("GPGGA,000001.00,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,")
    fixes, _ = decode(rmc, gga1, gga2)
    assert [f.utc for f in fixes] == [
        dt.datetime(2025, 12, 31, 23, 59, 59, tzinfo=UTC),
        dt.datetime(2026, 1, 1, 0, 0, 0, tzinfo=UTC),
        dt.datetime(2026, 1, 1, 0, 0, 1, tzinfo=UTC),
    ]


def test_zda_gives_the_date():
    zda = checksum("GNZDA,000941.00,10,01,2017,00,00")
    gga = checksum("GNGGA,000941.00,4404.13387,N,12118.85628,W,1,12,1.01,1144.8,M,-21.4,M,,")
    (fix,), _ = decode(gga, zda)
    assert fix.utc == dt.datetime(2017, 1, 10, 0, 9, 41, tzinfo=UTC)


def test_zda_year_before_2017_moves_1024_weeks_like_rmc_as_gpsd():
    # gpsd_utc_resolve serves RMC and ZDA alike: a 4-digit year before 2017 moves too
    zda = checksum("GPZDA,123519.00,23,03,1994,00,00")
    (fix,), _ = decode(zda)
    (rmc_fix,), _ = decode(RMC)
    assert (
        fix.utc
        == rmc_fix.utc
        == dt.datetime(1994, 3, 23, 12, 35, 19, tzinfo=UTC) + dt.timedelta(weeks=1024)
    )
    (kept,), _ = decode(zda, rollover_before=None)
    assert kept.utc == dt.datetime(1994, 3, 23, 12, 35, 19, tzinfo=UTC)


@pytest.mark.parametrize("year", ["1899", "2201"])
def test_zda_year_outside_gpsd_bounds_gives_no_date(year):
    (fix,), _ = decode(checksum(f"GPZDA,123519.00,23,03,{year},00,00"))
    assert fix.utc is None


def test_simulated_positions_are_no_fix():
    gga = checksum("GPGGA,214350,4023.8600,N,00339.1630,W,8,09,2.0,695.7,M,51.6,M,,")
    (fix,), _ = decode(gga)
    assert fix.mode == 1 and fix.lat is None


# ---------------------------------------------------------------------------- bad input
BAD_LINES = {
    "checksum": GGA[:-2] + "00",
    "truncated": GGA[:30],
    "truncated-then-next": GGA[:30] + RMC,
    "nul": GGA[:10] + "\x00" + GGA[11:],
    "binary": "\xb5b\x01\x07\x5c\x00\xff\xfe",
    "garbage": "foobar",
    "no-checksum-truncated": GGA.split("*")[0][:40],
    "no-checksum-garbage": "$foo bar",
}


@pytest.mark.parametrize("kind", sorted(BAD_LINES), ids=sorted(BAD_LINES))
def test_bad_sentences_are_counted_and_skipped(kind):
    dec = NmeaDecoder()
    out = dec.feed(BAD_LINES[kind].encode("latin-1") + b"\r\n" + VTG.encode() + b"\r\n")
    out += dec.flush()
    assert dec.bad_sentences == 1
    # what survives is exactly what was intact: the VTG (and the RMC after a cut sentence)
    intact = (RMC, VTG) if kind == "truncated-then-next" else (VTG,)
    assert [f.sentences for f in out] == [intact]
    if kind == "truncated-then-next":
        assert out[0].utc is not None


UNCHECKED_GGA = GGA.split("*")[0]


def test_sentence_without_checksum_is_used_when_provably_whole():
    # the HP 58534A sends no checksums; the proprietary PFEC is counted, not decoded
    (fix,), dec = decode(UNCHECKED_GGA, "$PFEC,GPtps,101025222449,3,1,1", VTG.split("*")[0])
    assert (fix.mode, fix.sats, fix.alt) == (3, 8, 545.4)
    assert fix.lat == pytest.approx(48 + 7.038 / 60)
    assert fix.speed == pytest.approx(5.5 * KNOT)
    assert (dec.unchecked, dec.sentences, dec.bad_sentences) == (3, 3, 0)


@pytest.mark.parametrize(
    "line",
    [
        UNCHECKED_GGA[: UNCHECKED_GGA.rindex(",")],  # cut at a field boundary: 13 fields
        UNCHECKED_GGA + ",",  # one field too many
        UNCHECKED_GGA.replace("01131.000", "01x31.000"),  # a field pynmeagps would blank
        UNCHECKED_GGA.replace("123519.00", "12351"),  # a time cut short
        UNCHECKED_GGA[:30] + RMC.split("*")[0][30:],  # two sentences merged
        UNCHECKED_GGA.replace("545.4", "545\xe9"),  # not ASCII
    ],
    ids=["cut", "extra-field", "bad-number", "bad-time", "merged", "non-ascii"],
)
def test_sentence_without_checksum_is_rejected_when_damaged(line):
    out, dec = decode(line, errors="yield")
    assert len(out) == 1 and isinstance(out[0], NmeaError) and "no checksum" in str(out[0])
    assert (dec.bad_sentences, dec.unchecked) == (1, 0)


def test_error_policies():
    bad = (BAD_LINES["checksum"] + "\r\n").encode()
    with pytest.raises(NmeaError, match="checksum"):
        NmeaDecoder(errors="raise").feed(bad)
    out = NmeaDecoder(errors="yield").feed(bad)
    assert len(out) == 1 and isinstance(out[0], NmeaError) and out[0].raw.startswith(b"$GPGGA")
    assert NmeaDecoder(errors="ignore").feed(bad) == []
    with pytest.raises(ValueError, match="errors="):
        NmeaDecoder(errors="strict")


def test_sentences_split_across_chunks():
    stream = (RMC + "\r\n" + GGA + "\r\n" + GSA + "\r\n").encode()
    whole = NmeaDecoder()
    expected = whole.feed(stream) + whole.flush()
    for size in (1, 7, 33):
        dec = NmeaDecoder()
        out = []
        for i in range(0, len(stream), size):
            out += dec.feed(stream[i : i + size])
        out += dec.flush()
        assert [(f.utc, f.lat, f.mode) for f in out] == [(f.utc, f.lat, f.mode) for f in expected]


def test_pynmea2_malformed_example_file(shared_data):
    dec = NmeaDecoder(errors="yield")
    out = list(dec.decode_lines((shared_data / "nmea" / "data.log").open("rb")))
    errors = [o for o in out if isinstance(o, NmeaError)]
    fixes = [o for o in out if not isinstance(o, NmeaError)]
    assert [e.raw for e in errors] == [b"foobar"]
    assert dec.bad_sentences == 1 and dec.sentences == 4
    assert len(fixes) == 1 and fixes[0].lat == pytest.approx(-19.4840833333)
    assert fixes[0].utc is None  # GGA alone: no date


@settings(max_examples=150, deadline=None)
@given(st.binary(max_size=400), st.integers(0, 3))
def test_noise_never_breaks_the_stream(noise, where):
    body = "GPRMC,1235{}.00,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W"
    parts = [(checksum(body.format(s)) + "\r\n").encode() for s in (19, 20, 21)]
    parts.insert(where, noise + b"\r\n")
    dec = NmeaDecoder()
    out = dec.feed(b"".join(parts)) + dec.flush()
    times = [f.utc.second for f in out if f.utc is not None]
    assert {19, 20, 21} <= set(times)


# ---------------------------------------------------------------------------- gpsd oracle
NMEA_DIR = SHARED_DATA / "nmea"
LOGS = sorted(
    p.name[: -len(".log")] for p in NMEA_DIR.glob("*.log") if p.with_suffix(".log.chk").exists()
)

#: logs where our fixes differ from gpsd's TPV reports, why, and (in gpsd_differences.json) the
#: exact differences, asserted: any change in behaviour shows up here
EXPECTED_DIFFERENCES = {
    # --- data gpsd loses: a complete cycle without gpsd's learned cycle ender is cleared by the
    # next cycle and never reported; a fix is a fix, and dropping a second of position (or of
    # "fix lost") is wrong for a walker's guidance, so we report every epoch
    "garmin48": "an epoch made of a GLL alone (valid position) while gpsd was still learning "
    "its cycle ender: gpsd never reported it; we do when the next epoch starts",
    "gp-320fw-2019-03-28": "a complete 3D cycle (RMC, VTG, GGA, GSA) whose GLL, gpsd's learned "
    "cycle ender, was skipped: gpsd never reported that epoch; we close it at the next one",
    "rst39": "a GGA stamped 100 ms after the RMC of its cycle: a separate valid epoch for us; "
    "gpsd, whose ender was RMC at that point, never reported it",
    "ublox-lea-5h": "a spliced log: the RMC-only half cycle before the splice (valid fix) lacks "
    "gpsd's cycle ender and is reported by us only",
    "bu353-glonass": "the first no-fix second after a fix (GGA quality 0, GSA 1, RMC V, ZDA): "
    "gpsd reports no TPV for it (its RMC ender does not fire on an RMC V) and reports the "
    "following no-fix seconds; we report the loss of fix in the second it happens",
    "ch-4711": "the first no-fix second after a fix (talker GN -> GP, GGA quality 0, RMC V): "
    "gpsd reports no TPV for it, as in bu353-glonass; we report the loss of fix at once",
    # --- gpsd heuristics that would be wrong for us
    "bt451": "two captures spliced (time jumps back 52 min): gpsd advances the date by a day at "
    "the GGA before the ZDA; we take the ZDA's date of the same epoch. Three half-cycles at the "
    "splice lack gpsd's cycle ender and are reported by us only",
    "foretrex-201": "DGPS GGA with 00 satellites (GSA lists none; the position is frozen): gpsd "
    "keeps its last 3D mode; a position from no satellites is no fix for us (gpsd's current "
    "processGGA also sets no fix below 3 satellites)",
    "garmin17n": "gpsd dates the first epoch from RMC (2005, moved by its week-rollover rule to "
    "2024) and the next from the Garmin PGRMF (2005, not moved): UTC jumps back 19.6 years "
    "between two seconds. pynmeagps parses PGRMF, but we keep one consistent date (RMC's)",
    "sl869": "3 satellites, altitude given, GSA 2D, the same in 3 epochs: gpsd says 2D for the "
    "first and 3D for the next two; we say 3D from the altitude (requiring 4 satellites for 3D "
    "would match this epoch but break 6 logs gpsd decodes with 3D from 3 satellites)",
    "ublox-lea-4h": "a lone ZDA epoch followed 44 s later by an RMC V: gpsd stamps the RMC's "
    "no-fix mode with the ZDA's time; we report the ZDA epoch alone, mode 0 (unknown)",
    # --- the source itself
    "bundg_zeus_9": "a B&G chartplotter multiplexer: each GGA comes after the ZDA that ends "
    "gpsd's cycle and carries the next second's position under the previous second's time; gpsd "
    "reports RMC's position, we keep the last position of the epoch (GGA's)",
}


def gpsd_tpv(chk: Path) -> tuple[dict[str, dict], list[dict]]:
    """gpsd's TPV reports: the last one per time, and those without a time."""
    timed: dict[str, dict] = {}
    untimed: list[dict] = []
    for line in chk.open(encoding="utf-8", errors="replace"):
        if line.startswith('{"class":"TPV"'):
            obj = json.loads(line)
            if "time" in obj:
                timed[obj["time"]] = obj
            else:
                untimed.append(obj)
    return timed, untimed


def cli_fixes(log: Path, capsys) -> list[dict]:
    """``omnihelm gps --source file:///...?rate=0 --json``, run in-process."""
    assert main(["gps", "--source", f"file://{log}?rate=0", "--json"]) == 0
    return [json.loads(line) for line in capsys.readouterr().out.splitlines()]


def differences(ours: list[dict], timed: dict[str, dict]) -> list[str]:
    """Where our fixes and gpsd's TPVs disagree: time sets within gpsd's span, mode, lat/lon.

    The comparison covers the span of gpsd's timed reports: a capture cut mid-cycle leaves
    partial first/last epochs that gpsd does not report and we do.
    """
    by_time = {f["utc"]: f for f in ours if f["utc"] is not None}
    if not timed:
        return []
    lo, hi = min(timed), max(timed)
    out = []
    for t in sorted(set(timed) | {t for t in by_time if lo <= t <= hi}):
        if t not in by_time:
            out.append(f"{t} gpsd-only")
            continue
        if t not in timed:
            out.append(f"{t} ours-only")
            continue
        a, b = timed[t], by_time[t]
        if a["mode"] != b["mode"]:
            out.append(f"{t} mode {a['mode']}/{b['mode']}")
        for key in ("lat", "lon"):
            va, vb = a.get(key), b[key]
            if (va is None) != (vb is None) or (va is not None and abs(va - vb) > 1e-6):
                out.append(f"{t} {key}")
    return out


def test_all_logs_are_covered(shared_data):
    assert len(LOGS) == 62, "the oracle must run over every shared log with a .chk"
    assert set(EXPECTED_DIFFERENCES) <= set(LOGS)
    recorded = json.loads((FIXTURES / "gpsd_differences.json").read_text())
    assert set(recorded) - {"_about"} == set(EXPECTED_DIFFERENCES)


@pytest.mark.parametrize("name", LOGS, ids=LOGS)
def test_cli_reproduces_gpsd(name, shared_data, capsys):
    log = shared_data / "nmea" / f"{name}.log"
    timed, untimed = gpsd_tpv(log.with_suffix(".log.chk"))
    ours = cli_fixes(log, capsys)
    assert ours or name in EXPECTED_DIFFERENCES, f"{name}: no fix decoded"
    diff = differences(ours, timed)
    expected = json.loads((FIXTURES / "gpsd_differences.json").read_text()).get(name, [])
    assert diff == expected, EXPECTED_DIFFERENCES.get(name, "should match gpsd exactly")
    if name not in EXPECTED_DIFFERENCES:
        assert expected == []
        matched = {f["utc"] for f in ours} & set(timed)
        assert matched == set(timed)
    if not timed:
        # gpsd never knew the date: neither do we, and we report no position gpsd did not
        assert all(f["utc"] is None for f in ours)
        if all("lat" not in t for t in untimed):
            assert all(f["lat"] is None for f in ours)


def test_chartplotter_differences_are_a_choice_of_sentence(shared_data, capsys):
    """bundg_zeus_9: at every differing time, ours and gpsd's positions are both positions the
    receiver sent for that second (GGA vs RMC/GLL of the same time), never a decoding error."""
    log = shared_data / "nmea" / "bundg_zeus_9.log"
    timed, _ = gpsd_tpv(log.with_suffix(".log.chk"))
    sent: dict[str, list[tuple[float, float]]] = {}
    for line in log.open("rb"):
        if line.startswith((b"$GPGGA", b"$GPRMC", b"$GPGLL")):
            msg = NMEAReader.parse(line.strip())
            sent.setdefault(msg.time.strftime("%H:%M:%S"), []).append((msg.lat, msg.lon))
    ours = {f["utc"]: f for f in cli_fixes(log, capsys) if f["utc"]}
    diffs = {d.split()[0] for d in differences(list(ours.values()), timed)}
    assert len(diffs) > 20

    def was_sent(hms: str, lat: float, lon: float) -> bool:
        return any(abs(lat - a) < 1e-6 and abs(lon - b) < 1e-6 for a, b in sent.get(hms, []))

    for t in diffs:
        hms = t[11:19]
        assert was_sent(hms, ours[t]["lat"], ours[t]["lon"]), t
        assert was_sent(hms, timed[t]["lat"], timed[t]["lon"]), t


@pytest.mark.parametrize("sky", ["open", "none"])
def test_simulator_nmea_round_trip(sky):
    """The simulated receiver's sentences (sim/gps.py) decode to the epochs it simulated."""
    import numpy as np

    from sim.gps import simulate_gps
    from sim.walk import rotation_trajectory

    trajectory, _ = rotation_trajectory(np.zeros(3), 30)
    epochs = simulate_gps(trajectory, lambda p: sky, seed=1, t_end=4.0)
    fixes, dec = decode(*(s for ep in epochs for s in ep.sentences))
    assert dec.bad_sentences == 0 and len(fixes) == len(epochs) >= 4
    for ep, fix in zip(epochs, fixes, strict=True):
        assert fix.mode == (3 if sky == "open" else 1)
        if sky == "none":
            # no valid RMC ever gave a date: no UTC; 99.99 means "no DOP"
            assert fix.lat is fix.utc is fix.hdop is None and fix.sats == 0
            continue
        assert fix.utc == ep.utc.replace(microsecond=ep.utc.microsecond // 10000 * 10000)
        assert fix.lat == pytest.approx(ep.lat, abs=1e-6) and fix.lon == pytest.approx(
            ep.lon, abs=1e-6
        )
        assert fix.alt == pytest.approx(ep.alt, abs=0.05)
        assert (fix.sats, fix.hdop) == (ep.sats, pytest.approx(ep.hdop, abs=0.005))


def test_an_unreadable_log_is_a_device_io_error_with_errno(tmp_path, monkeypatch):
    import errno

    from hal.errors import DeviceIOError
    from hal.gps import open_gps

    log = tmp_path / "log.nmea"
    log.write_text("$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47\r\n")
    with open_gps(f"file://{log}?rate=0") as gps:

        def removed_card(*_args, **_kwargs):
            raise OSError(errno.EIO, "Input/output error")

        monkeypatch.setattr(gps._file, "readline", removed_card, raising=False)
        with pytest.raises(DeviceIOError, match=r"reading NMEA log .*log\.nmea") as exc:
            gps.read(1.0)
        assert exc.value.errno == errno.EIO


def test_zda_only_log_never_steps_back_at_midnight(tmp_path, capsys):
    # a receiver whose ZDA date lags the time of day by one epoch at midnight: 00:00:00 still
    # dated the 31st would be a day before 23:59:59; UTC keeps going forward instead
    lines = [
        "GPZDA,235958.00,31,12,2019,00,00",
        "GPZDA,235959.00,31,12,2019,00,00",
        "GPZDA,000000.00,31,12,2019,00,00",
        "GPZDA,000001.00,01,01,2020,00,00",
        "GPZDA,000002.00,01,01,2020,00,00",
    ]
    log = tmp_path / "zda.nmea"
    log.write_text("".join(checksum(x) + "\r\n" for x in lines))
    assert main(["gps", "--source", f"file://{log}?rate=0", "--json"]) == 0
    utc = [json.loads(x)["utc"] for x in capsys.readouterr().out.splitlines()]
    assert utc == [
        "2019-12-31T23:59:58.000Z",
        "2019-12-31T23:59:59.000Z",
        "2020-01-01T00:00:00.000Z",
        "2020-01-01T00:00:01.000Z",
        "2020-01-01T00:00:02.000Z",
    ]

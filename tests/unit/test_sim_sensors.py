"""Simulated IMU and GPS: consistency with the walk, noise budget, NMEA validity, sim: backends."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pynmeagps import NMEAReader

from hal.gps.nmea import NmeaDecoder
from sim.gps import (
    GpsConfig,
    enu_to_geodetic,
    epoch_sentences,
    geodetic_to_enu,
    nmea_checksum,
    simulate_gps,
    sky_view,
)
from sim.imu import (
    G0,
    GRAVITY_W,
    ImuNoise,
    integrate_gyro,
    rotation_angle,
    simulate_imu,
)
from sim.walk import route_walk
from tests.unit.test_sim_walk import WAYPOINTS, _stand_in_floor


@pytest.fixture(scope="module")
def traj():
    return route_walk(WAYPOINTS, _stand_in_floor, seed=5)[0]


def _gyro_error_deg(traj, series) -> np.ndarray:
    """Angle between the integrated and the true rotation from the start, at every sample."""
    R_int = integrate_gyro(series.t_ns, series.gyro)
    R_true, _ = traj.pose(series.t_ns * 1e-9)
    R_rel = R_true[0].T @ R_true  # R_b0_bk
    return np.degrees([rotation_angle(a.T @ b) for a, b in zip(R_int, R_rel, strict=True)])


def test_perfect_imu_integrates_to_the_true_rotation(traj):
    s = simulate_imu(traj, noise=ImuNoise.none())
    assert np.allclose(np.diff(s.t_ns), 5_000_000)  # 200 Hz
    err = _gyro_error_deg(traj, s)
    # a 40+ s walk with 90 degree turns: only the second-order integration error remains
    assert err.max() < 0.005, err.max()


def test_perfect_accelerometer_integrates_to_the_true_velocity(traj):
    s = simulate_imu(traj, noise=ImuNoise.none())
    t = s.t_ns * 1e-9
    R, _ = traj.pose(t)
    a_w = np.einsum("nij,nj->ni", R, s.accel) + GRAVITY_W  # specific force back to acceleration
    dt = np.diff(t)[:, None]
    v = np.vstack([np.zeros(3), np.cumsum(0.5 * (a_w[1:] + a_w[:-1]) * dt, axis=0)])
    assert np.abs(v - traj.velocity(t)).max() < 2e-3
    # standing at the start: the accelerometer feels 1 g upwards
    assert np.linalg.norm(s.accel[0]) == pytest.approx(G0, abs=0.02)
    assert s.accel[0, 2] > 9.7


def test_noisy_gyro_stays_within_its_noise_budget(traj):
    noise = ImuNoise().without_bias()
    s = simulate_imu(traj, noise=noise, seed=11)
    T = (s.t_ns[-1] - s.t_ns[0]) * 1e-9
    # angle random walk + integrated bias random walk, per axis; 3 axes; 5 sigma
    sigma = math.sqrt(noise.gyro_noise_density**2 * T + noise.gyro_bias_walk**2 * T**3 / 3)
    budget = 5 * math.sqrt(3) * math.degrees(sigma)
    err = _gyro_error_deg(traj, s)
    assert err[-1] < budget, (err[-1], budget)
    # and the noise is really there (a perfect IMU would be 100x better)
    assert err.max() > 0.01


def test_imu_noise_has_the_datasheet_densities(traj):
    noise = ImuNoise(gyro_range=0, accel_range=0)
    s = simulate_imu(traj, noise=noise, seed=3)
    dt = 1 / 200
    white_g = s.gyro - s.gyro_true - s.gyro_bias
    white_a = s.accel - s.accel_true - s.accel_bias
    assert white_g.std() == pytest.approx(math.radians(0.005) / math.sqrt(dt), rel=0.05)
    assert white_a.std() == pytest.approx(400e-6 * G0 / math.sqrt(dt), rel=0.05)
    # a turn-on bias of about 1 deg/s per axis, then a slow random walk
    assert np.all(np.abs(s.gyro_bias[0]) < math.radians(5))
    assert np.abs(s.gyro_bias[-1] - s.gyro_bias[0]).max() < math.radians(0.5)


def test_imu_is_seeded(traj):
    a = simulate_imu(traj, seed=1, t_end=5.0)
    b = simulate_imu(traj, seed=1, t_end=5.0)
    c = simulate_imu(traj, seed=2, t_end=5.0)
    assert np.array_equal(a.gyro, b.gyro) and not np.array_equal(a.gyro, c.gyro)


def test_quantisation_follows_the_full_scale_range(traj):
    s = simulate_imu(traj, noise=ImuNoise(), seed=0, t_end=2.0)
    lsb = math.radians(500.0) / 32768
    assert np.allclose(s.gyro / lsb, np.round(s.gyro / lsb), atol=1e-6)


def test_local_tangent_plane_round_trip_and_scale():
    cfg = GpsConfig()
    p = np.array([[0.0, 0.0, 0.0], [100.0, -250.0, 3.0], [-40.0, 80.0, 6.0]])
    lla = enu_to_geodetic(p, cfg)
    assert np.allclose(geodetic_to_enu(lla, cfg), p, atol=1e-9)
    assert lla[0].tolist() == [cfg.origin_lat, cfg.origin_lon, cfg.origin_alt]
    # one arc-minute of latitude is about one nautical mile (1852 m) here
    north = enu_to_geodetic(np.array([[0.0, 1852.0, 0.0]]), cfg)[0, 0] - cfg.origin_lat
    assert north * 60 == pytest.approx(1.0, rel=0.005)


def _sky_by_x(p):
    return "open" if p[0] < 4.0 else ("degraded" if p[0] < 8.0 else "none")


def test_every_sentence_is_valid_nmea_and_fixes_match_the_truth(traj):
    cfg = GpsConfig()
    epochs = simulate_gps(traj, _sky_by_x, config=cfg, seed=4)
    assert len(epochs) == int(traj.duration) + 1
    states = {e.sky for e in epochs}
    assert states == {"open", "degraded", "none"}
    for e in epochs:
        assert [s[3:6] for s in e.sentences] == ["RMC", "GGA", "GSA"]
        for s in e.sentences:
            body, check = s[1:].split("*")
            assert check == nmea_checksum(body) and len(s) + 2 <= 82
            NMEAReader.parse(s)  # validates the checksum, raises otherwise
        fixes = NmeaDecoder(errors="raise").decode_lines(x.encode() for x in e.sentences)
        (fix,) = list(fixes)
        if e.sky == "none":
            gga = NMEAReader.parse(e.sentences[1])
            assert gga.quality == 0 and e.sentences[0].split(",")[2] == "V"
            assert e.sentences[2].split(",")[2] == "1" and fix.lat is None and fix.mode == 1
            continue
        assert fix.mode == 3 and fix.lat is not None and fix.utc == e.utc
        err = geodetic_to_enu([[fix.lat, fix.lon, fix.alt]], cfg)[0] - e.true_position
        horiz = math.hypot(err[0], err[1])
        if e.sky == "open":
            assert 8 <= fix.sats <= 11 and fix.hdop < 1.5 and horiz < 5 * cfg.open_sigma
        else:
            assert 4 <= fix.sats <= 6 and fix.hdop >= 2.5 and horiz < 5 * cfg.degraded_sigma
        assert abs(err[2]) < 10 * cfg.degraded_sigma
    # metre-level, not centimetre-level, in the open
    open_err = [
        math.hypot(*(geodetic_to_enu([[e.lat, e.lon, e.alt]], cfg)[0] - e.true_position)[:2])
        for e in epochs
        if e.sky == "open"
    ]
    assert 0.2 < float(np.sqrt(np.mean(np.square(open_err)))) < 4.0


def test_no_fix_sentences_leave_fields_empty():
    import datetime as dt

    rmc, gga, gsa = epoch_sentences(dt.datetime(2026, 1, 1, 12, 0, 0, tzinfo=dt.UTC), lla=None)
    assert gga.startswith("$GPGGA,120000.00,,,,,0,00,")
    fix = list(NmeaDecoder(errors="raise").decode_lines([rmc.encode(), gga.encode(), gsa.encode()]))
    assert fix[0].lat is None and fix[0].alt is None and fix[0].mode == 1


def test_sky_view_from_a_building_with_and_without_outdoor():
    from sim.generate import generate_building

    with_street = next(s for s in range(10) if generate_building(s).has_outdoor)
    b = generate_building(with_street)
    sky = sky_view(b)
    out = next(s for s in b.spaces if s.category == "outdoor")
    indoor = next(s for s in b.spaces if s.category == "corridor")
    c_in = np.append(np.mean(indoor.polygon, axis=0), indoor.floor_z + 1.75)
    assert sky(c_in) == "none"
    states = set()
    xs, ys = out.polygon[:, 0], out.polygon[:, 1]
    for x in np.linspace(xs.min() + 0.1, xs.max() - 0.1, 15):
        for y in np.linspace(ys.min() + 0.1, ys.max() - 0.1, 15):
            states.add(sky(np.array([x, y, 1.75])))
    assert {"open", "degraded"} <= states
    # along the route of a building with a street: open sky, the entrance, then indoors
    from sim.session import SimOptions, get_session

    epochs = get_session(SimOptions(building=with_street, frames=50)).gps
    assert {e.sky for e in epochs} == {"open", "degraded", "none"}
    no_street = next(s for s in range(10) if not generate_building(s).has_outdoor)
    nb = generate_building(no_street)
    assert sky_view(nb)(np.array([0.0, 0.0, 1.75])) == "none"


# ------------------------------------------------------------------ sim: backends (no rendering)
URI = "sim:?building=1&walk=route&frames=20&rate=0"


def test_sim_uri_rejects_unknown_and_bad_options():
    from hal.gps import open_gps
    from hal.imu import open_imu

    with pytest.raises(ValueError, match=r"unknown option\(s\) colour.*accepts building"):
        open_imu("sim:?building=1&colour=red")
    with pytest.raises(ValueError, match="walk must be one of"):
        open_gps("sim:?walk=jog")
    with pytest.raises(ValueError, match="size must be WIDTHxHEIGHT"):
        open_imu("sim:?size=big")
    with pytest.raises(ValueError, match="rate must be >= 0"):
        open_imu("sim:?rate=-1")
    with pytest.raises(ValueError, match=r"exposure must be seconds within 0..0.1, got 0.5"):
        open_imu("sim:?exposure=0.5")


def test_sim_imu_and_gps_come_from_one_walk():
    from hal.gps import open_gps
    from hal.imu import open_imu
    from sim.session import SimOptions, get_session

    session = get_session(SimOptions(building=1, walk="route", frames=20))
    with open_imu(URI) as imu, open_gps(URI + "&camera=pinhole") as gps:
        samples = list(imu)
        fixes = list(gps)
        with pytest.raises(EOFError):
            imu.read(0)
    assert len(samples) == len(session.imu) and len(fixes) == len(session.gps)
    assert samples[7].gyro == tuple(session.imu.gyro[7]) and samples[7].t_device_ns == 35_000_000
    # one clock: host stamps of both devices are the same origin plus walk time
    origin = samples[0].t_host_ns - samples[0].t_device_ns
    assert fixes[3].t_host_ns - origin == session.gps[3].t_ns
    assert all(f.sentences == e.sentences for f, e in zip(fixes, session.gps, strict=True))
    assert gps.bad_sentences == 0


def test_sim_read_times_out_at_real_time_pace():
    from hal.gps import open_gps

    with open_gps("sim:?building=1&walk=route&frames=20&rate=1") as gps:
        assert gps.read(0.5) is not None  # epoch 0 is due at once
        assert gps.read(0.05) is None  # epoch 1 is due one second later

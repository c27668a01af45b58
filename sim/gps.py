"""The simulated helmet GPS: NMEA 0183 GGA, RMC and GSA sentences at 1 Hz along a walk.

World x, y, z (east, north, up; m) map to WGS 84 latitude, longitude and altitude through a local
tangent plane at a documented origin (:class:`GpsConfig`): ``lat = lat0 + y / M(lat0)``,
``lon = lon0 + x / (N(lat0) cos lat0)``, ``alt = alt0 + z``, with M and N the meridian and
prime-vertical radii of curvature. This first-order map is the simulator's definition of the truth;
it departs from an exact ENU-to-geodetic conversion by about 1 cm at 300 m from the origin.

What the receiver sees depends on the sky around the wearer (:func:`sky_view`):

- ``open`` (outdoors, away from the entrance): a 3D fix, 8-11 satellites, HDOP about 1, metre-level
  error (a first-order Gauss-Markov process, 1.5 m horizontal sigma, 30 s correlation);
- ``degraded`` (outdoors within :attr:`GpsConfig.entrance_band` of the entrance door, or indoors
  within :attr:`GpsConfig.entrance_band_inside` of the outdoors): a fix from 4-6 satellites,
  HDOP 2.5-5, about 6 m error;
- ``none`` (indoors): no fix: GGA quality 0, RMC status V, GSA mode 1, empty position fields.

The sentences are written here with their XOR checksums (the formats of NMEA 0183 v3.0: GGA with 2
decimals of seconds and 4-5 of minutes, RMC with mode indicator, GSA with 12 satellite slots).
pynmeagps's generator was not used because it writes nominal zeros into fields a real receiver
leaves empty (satellite slots, DOPs, differential age), which a parser must read as missing.
"""

from __future__ import annotations

import datetime as dt
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from sim.walk import Trajectory

SKY_OPEN, SKY_DEGRADED, SKY_NONE = "open", "degraded", "none"

# WGS 84
_A = 6378137.0
_E2 = 6.69437999014e-3


@dataclass(frozen=True)
class GpsConfig:
    """Origin and error model of the simulated receiver.

    Attributes
    ----------
    origin_lat, origin_lon, origin_alt
        WGS 84 position of the world origin (degrees; metres above mean sea level). Default: a
        university campus in Zaragoza, Spain (41.6836 N, 0.8878 W, 200 m); any place works.
    geoid_separation
        Geoid height above the ellipsoid written in GGA, m (about 50 m there).
    start_utc
        UTC time at walk time 0.
    rate_hz
        Epochs per second (1 Hz, the default of consumer receivers).
    talker
        NMEA talker id (``GP``).
    open_sigma, open_tau
        Horizontal error sigma (m) and correlation time (s) in open sky; vertical sigma is twice.
    degraded_sigma
        Horizontal error sigma at the entrance, m.
    entrance_band, entrance_band_inside
        Outdoors within this distance of the entrance door (m), or indoors within this distance of
        an outdoor space, the fix is degraded.
    """

    origin_lat: float = 41.6836
    origin_lon: float = -0.8878
    origin_alt: float = 200.0
    geoid_separation: float = 50.3
    start_utc: dt.datetime = dt.datetime(2026, 3, 2, 10, 0, 0, tzinfo=dt.UTC)
    rate_hz: float = 1.0
    talker: str = "GP"
    open_sigma: float = 1.5
    open_tau: float = 30.0
    degraded_sigma: float = 6.0
    entrance_band: float = 5.0
    entrance_band_inside: float = 2.5


def _radii(cfg: GpsConfig) -> tuple[float, float, float]:
    """WGS 84 meridian and prime-vertical radii (m) at the origin, and its latitude (rad)."""
    lat0 = math.radians(cfg.origin_lat)
    w = math.sqrt(1.0 - _E2 * math.sin(lat0) ** 2)
    return _A * (1.0 - _E2) / w**3, _A / w, lat0


def enu_to_geodetic(p: np.ndarray, config: GpsConfig | None = None) -> np.ndarray:
    """World points (N, 3) m -> (N, 3) latitude (deg), longitude (deg), altitude (m)."""
    cfg = config or GpsConfig()
    p = np.atleast_2d(np.asarray(p, dtype=np.float64))
    M, N, lat0 = _radii(cfg)
    lat = cfg.origin_lat + np.degrees(p[:, 1] / M)
    lon = cfg.origin_lon + np.degrees(p[:, 0] / (N * math.cos(lat0)))
    return np.stack([lat, lon, cfg.origin_alt + p[:, 2]], axis=1)


def geodetic_to_enu(lla: np.ndarray, config: GpsConfig | None = None) -> np.ndarray:
    """Inverse of :func:`enu_to_geodetic`: (N, 3) lat, lon (deg), alt (m) -> world (N, 3) m."""
    cfg = config or GpsConfig()
    lla = np.atleast_2d(np.asarray(lla, dtype=np.float64))
    M, N, lat0 = _radii(cfg)
    y = np.radians(lla[:, 0] - cfg.origin_lat) * M
    x = np.radians(lla[:, 1] - cfg.origin_lon) * N * math.cos(lat0)
    return np.stack([x, y, lla[:, 2] - cfg.origin_alt], axis=1)


def nmea_checksum(body: str) -> str:
    """XOR of the characters between ``$`` and ``*``, as two upper-case hex digits."""
    c = 0
    for ch in body.encode("ascii"):
        c ^= ch
    return f"{c:02X}"


def _sentence(body: str) -> str:
    return f"${body}*{nmea_checksum(body)}"


def _lat_field(lat: float) -> tuple[str, str]:
    a = abs(lat)
    d = int(a)
    m = (a - d) * 60.0
    if round(m, 5) >= 60.0:
        d, m = d + 1, 0.0
    return f"{d:02d}{m:08.5f}", "N" if lat >= 0 else "S"


def _lon_field(lon: float) -> tuple[str, str]:
    a = abs(lon)
    d = int(a)
    m = (a - d) * 60.0
    if round(m, 5) >= 60.0:
        d, m = d + 1, 0.0
    return f"{d:03d}{m:08.5f}", "E" if lon >= 0 else "W"


@dataclass(frozen=True)
class GpsEpoch:
    """One simulated receiver epoch.

    Attributes
    ----------
    t_ns
        Walk time of the epoch, ns.
    utc
        UTC time of the fix.
    sky
        ``open``, ``degraded`` or ``none``.
    true_position
        (3,) world position of the antenna (the helmet), m.
    lat, lon, alt
        Reported position (None without a fix).
    sats, hdop
        Satellites used and HDOP (None without a fix).
    speed, course
        Reported speed over ground (m/s) and course (degrees from north), None without a fix.
    sentences
        The NMEA sentences of the epoch (RMC, GGA, GSA), without line ends.
    """

    t_ns: int
    utc: dt.datetime
    sky: str
    true_position: tuple[float, float, float]
    lat: float | None
    lon: float | None
    alt: float | None
    sats: int | None
    hdop: float | None
    speed: float | None
    course: float | None
    sentences: tuple[str, ...]


def epoch_sentences(
    utc: dt.datetime,
    *,
    lla: Sequence[float] | None,
    sats: Sequence[int] = (),
    hdop: float | None = None,
    speed: float | None = None,
    course: float | None = None,
    talker: str = "GP",
    geoid_separation: float = 50.3,
) -> tuple[str, str, str]:
    """RMC, GGA and GSA sentences of one epoch; ``lla=None`` writes a no-fix epoch.

    Parameters
    ----------
    utc
        Time of the fix.
    lla
        Latitude, longitude (deg), altitude (m), or None for no fix.
    sats
        PRNs of the satellites used.
    hdop
        Horizontal dilution of precision (PDOP and VDOP are derived from it).
    speed, course
        Speed over ground (m/s) and course over ground (deg).
    """
    hms = f"{utc:%H%M%S}.{utc.microsecond // 10000:02d}"
    dmy = f"{utc:%d%m%y}"
    if lla is None:
        rmc = f"{talker}RMC,{hms},V,,,,,,,{dmy},,,N"
        gga = f"{talker}GGA,{hms},,,,,0,00,99.99,,M,,M,,"
        gsa = f"{talker}GSA,A,1,,,,,,,,,,,,,99.99,99.99,99.99"
        return _sentence(rmc), _sentence(gga), _sentence(gsa)
    lat, ns = _lat_field(lla[0])
    lon, ew = _lon_field(lla[1])
    knots = (speed or 0.0) / 0.514444
    cog = f"{course:.2f}" if course is not None else ""
    rmc = f"{talker}RMC,{hms},A,{lat},{ns},{lon},{ew},{knots:.3f},{cog},{dmy},,,A"
    gga = (
        f"{talker}GGA,{hms},{lat},{ns},{lon},{ew},1,{len(sats):02d},{hdop:.2f},"
        f"{lla[2]:.1f},M,{geoid_separation:.1f},M,,"
    )
    slots = [f"{s:02d}" for s in sats[:12]] + [""] * (12 - min(12, len(sats)))
    pdop, vdop = hdop * 1.6, hdop * 1.25
    gsa = f"{talker}GSA,A,3,{','.join(slots)},{pdop:.2f},{hdop:.2f},{vdop:.2f}"
    return _sentence(rmc), _sentence(gga), _sentence(gsa)


def _point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Distance from point ``p`` (2,) to the segment ``a``-``b``, m."""
    ab = b - a
    t = min(1.0, max(0.0, float((p - a) @ ab) / max(float(ab @ ab), 1e-12)))
    return float(np.linalg.norm(p - (a + t * ab)))


def distance_to_polygons(p: np.ndarray, polygons: Sequence[np.ndarray]) -> float:
    """Distance (m) from an x, y point to the nearest of ``polygons`` ((K, 2) each); 0 inside."""
    best = math.inf
    q = np.asarray(p, dtype=np.float64)[:2]
    for poly in polygons:
        poly = np.asarray(poly, dtype=np.float64)
        if _inside(q, poly):
            return 0.0
        for i in range(len(poly)):
            best = min(best, _point_segment_distance(q, poly[i], poly[(i + 1) % len(poly)]))
    return best


def _inside(p: np.ndarray, poly: np.ndarray) -> bool:
    x, y = p
    inside = False
    j = len(poly) - 1
    for i in range(len(poly)):
        xi, yi = poly[i]
        xj, yj = poly[j]
        if (yi > y) != (yj > y) and x < (xj - xi) * (y - yi) / (yj - yi) + xi:
            inside = not inside
        j = i
    return inside


def sky_view(building, config: GpsConfig | None = None) -> Callable[[np.ndarray], str]:
    """A function world point (3,) -> ``open`` / ``degraded`` / ``none`` for ``building``.

    Outdoors the sky is open, except within :attr:`GpsConfig.entrance_band` of an entrance (a
    ``door`` space touching an ``outdoor`` one), where it is degraded; indoors there is no fix,
    except within :attr:`GpsConfig.entrance_band_inside` of the outdoors (degraded). Uses the
    building's spaces (``category``, ``polygon``) and ``place_at``; a building without an outdoor
    space gives ``none`` everywhere.
    """
    cfg = config or GpsConfig()
    spaces = list(getattr(building, "spaces", ()))
    outdoor = [np.asarray(s.polygon, dtype=np.float64) for s in spaces if s.category == "outdoor"]
    entrances = [
        np.asarray(s.polygon, dtype=np.float64)
        for s in spaces
        if s.category == "door"
        and any(distance_to_polygons(v, outdoor) < 0.5 for v in np.asarray(s.polygon))
    ]

    def classify(p: np.ndarray) -> str:
        if not outdoor:
            return SKY_NONE
        place = building.place_at(np.asarray(p, dtype=np.float64))
        if place == "outdoor":
            near = entrances and distance_to_polygons(p, entrances) < cfg.entrance_band
            return SKY_DEGRADED if near else SKY_OPEN
        near_out = distance_to_polygons(p, outdoor) < cfg.entrance_band_inside
        return SKY_DEGRADED if near_out else SKY_NONE

    return classify


def simulate_gps(
    trajectory: Trajectory,
    sky: Callable[[np.ndarray], str],
    *,
    config: GpsConfig | None = None,
    seed: int = 0,
    t_end: float | None = None,
) -> list[GpsEpoch]:
    """Receiver epochs at ``config.rate_hz`` along ``trajectory`` from time 0 to ``t_end``.

    Parameters
    ----------
    trajectory
        Helmet trajectory (the antenna is on the helmet).
    sky
        World point (3,) -> ``open`` / ``degraded`` / ``none`` (:func:`sky_view`).
    config
        Origin and error model.
    seed
        Seeds the errors and satellite sets.
    t_end
        Last time, s (default: the end of the trajectory).

    Returns
    -------
    list of GpsEpoch
    """
    cfg = config or GpsConfig()
    rng = np.random.default_rng([int(seed), 0x6E5])
    t_end = trajectory.t_end if t_end is None else min(t_end, trajectory.t_end)
    period = 1.0 / cfg.rate_hz
    times = np.arange(0.0, t_end + 1e-9, period)
    if len(times) == 0:
        return []
    _, pos = trajectory.pose(times)
    vel = trajectory.velocity(times)
    # correlated (Gauss-Markov) position error, in units of its sigma, shared by all sky states
    phi = math.exp(-period / cfg.open_tau)
    err = np.zeros((len(times), 3))
    e = rng.normal(0.0, 1.0, 3)
    for k in range(len(times)):
        if k:
            e = phi * e + math.sqrt(1 - phi**2) * rng.normal(0.0, 1.0, 3)
        err[k] = e
    visible = np.array(sorted(rng.choice(np.arange(1, 33), 12, replace=False)))
    epochs = []
    for k, t in enumerate(times):
        utc = cfg.start_utc + dt.timedelta(seconds=float(t))
        state = sky(pos[k])
        t_ns = int(round(t * 1e9))
        truth = (float(pos[k, 0]), float(pos[k, 1]), float(pos[k, 2]))
        if state == SKY_NONE:
            sentences = epoch_sentences(utc, lla=None, talker=cfg.talker)
            epochs.append(
                GpsEpoch(
                    t_ns, utc, state, truth, None, None, None, None, None, None, None, sentences
                )
            )
            continue
        if state == SKY_OPEN:
            n_sats, hdop, sigma = int(rng.integers(8, 12)), rng.uniform(0.8, 1.3), cfg.open_sigma
        else:
            n_sats, hdop, sigma = int(rng.integers(4, 7)), rng.uniform(2.5, 5.0), cfg.degraded_sigma
        offset = err[k] * np.array([sigma, sigma, 2 * sigma])
        lla = enu_to_geodetic(pos[k] + offset, cfg)[0]
        # the receiver's position output has 5 decimals of minutes (about 2 cm); report that
        sentences = epoch_sentences(
            utc,
            lla=lla,
            sats=[int(s) for s in rng.permutation(visible)[:n_sats]],
            hdop=hdop,
            speed=float(np.linalg.norm(vel[k, :2])),
            course=float(math.degrees(math.atan2(vel[k, 0], vel[k, 1])) % 360.0),
            talker=cfg.talker,
            geoid_separation=cfg.geoid_separation,
        )
        epochs.append(
            GpsEpoch(
                t_ns,
                utc,
                state,
                truth,
                float(lla[0]),
                float(lla[1]),
                float(lla[2]),
                n_sats,
                round(float(hdop), 2),
                float(np.linalg.norm(vel[k, :2])),
                float(math.degrees(math.atan2(vel[k, 0], vel[k, 1])) % 360.0),
                sentences,
            )
        )
    return epochs

"""Walks of the simulated wearer: smoothness, exact derivatives, the three walk kinds, places."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest

from sim.walk import (
    R_BC_OMNI,
    R_BC_PINHOLE,
    Trajectory,
    WalkConfig,
    frame_times,
    make_walk,
    quat_from_matrix,
    rot_zyx,
    rotation_trajectory,
    route_walk,
)

STOREY = 3.0


def _stand_in_floor(p):
    """Hand-made floor: level ground, a 17-step stair (x 10-14, y 7.5-9), a storey above."""
    x, y, z = p
    if 10.0 <= x <= 14.0 and 7.5 <= y < 9.0:
        return math.floor((x - 10.0) / 4.0 * 17.0) / 17.0 * STOREY
    return 0.0 if z < STOREY + 1.0 else STOREY


WAYPOINTS = [
    {"position": (0.0, 0.0, 0.0), "place": "corridor", "action": "walk"},
    {"position": (10.0, 0.0, 0.0), "place": "corridor", "action": "walk"},
    {"position": (10.0, 0.0, 0.0), "place": "corridor", "action": "stop", "duration": 3.0},
    {"position": (10.0, 8.2, 0.0), "place": "door", "action": "walk"},
    {"position": (14.0, 8.2, STOREY), "place": "stairs", "action": "walk"},
    {"position": (16.0, 8.2, STOREY), "place": "elevator", "action": "walk"},
    {"position": (16.0, 8.2, 0.0), "place": "elevator", "action": "ride"},
    {"position": (16.0, 2.0, 0.0), "place": "room", "action": "walk"},
]


@pytest.fixture(scope="module")
def stand_in():
    return route_walk(WAYPOINTS, _stand_in_floor, seed=5)


def test_rotations_and_quaternions_are_consistent():
    rng = np.random.default_rng(0)
    a = rng.uniform(-3, 3, (20, 3))
    R = rot_zyx(a[:, 0], a[:, 1], a[:, 2])
    assert np.allclose(R @ R.transpose(0, 2, 1), np.eye(3), atol=1e-12)
    q = quat_from_matrix(R)
    w, x, y, z = q.T
    R2 = np.stack(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    ).transpose(2, 0, 1)
    assert np.allclose(R, R2, atol=1e-12)
    assert (q[:, 0] >= 0).all()


def test_camera_mounts_are_rotations_with_the_documented_axes():
    for R in (R_BC_OMNI, R_BC_PINHOLE):
        assert np.allclose(R @ R.T, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)
    # catadioptric: optical axis world-down for a level head, image "up" (-y_c) forward
    assert np.allclose(R_BC_OMNI[:, 2], [0, 0, -1]) and np.allclose(-R_BC_OMNI[:, 1], [1, 0, 0])
    # pinhole: looks forward, image down = world down
    assert np.allclose(R_BC_PINHOLE[:, 2], [1, 0, 0]) and np.allclose(
        R_BC_PINHOLE[:, 1], [0, 0, -1]
    )


def test_trajectory_derivatives_match_finite_differences(stand_in):
    traj, _ = stand_in
    t = np.linspace(1.0, traj.duration - 1.0, 37)
    e = 1e-5
    _, pa = traj.pose(t - e)
    _, pb = traj.pose(t + e)
    assert np.allclose((pb - pa) / (2 * e), traj.velocity(t), atol=1e-6)
    va, vb = traj.velocity(t - e), traj.velocity(t + e)
    assert np.allclose((vb - va) / (2 * e), traj.acceleration(t), atol=1e-4)
    Ra, _ = traj.pose(t - e)
    Rb, _ = traj.pose(t + e)
    R0, _ = traj.pose(t)
    W = R0.transpose(0, 2, 1) @ (Rb - Ra) / (2 * e)  # R^T dR/dt = [omega_b]x
    omega = np.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]], axis=1)
    assert np.allclose(omega, traj.angular_velocity(t), atol=1e-6)


def test_route_walk_moves_like_a_person(stand_in):
    traj, rides = stand_in
    cfg = WalkConfig()
    t = np.arange(0.0, traj.duration, 0.01)
    v = traj.velocity(t)
    speed = np.linalg.norm(v[:, :2], axis=1)
    # 1.0-1.5 m/s walking (plus a little lateral sway), standing still at the stop and the ends
    assert 1.0 <= np.percentile(speed, 95) <= cfg.speed_range[1] + 0.1
    assert speed[0] < 1e-6 and speed[-1] < 1e-6
    stop_t = t[(speed < 0.02) & (t > cfg.rest + 3) & (t < traj.duration - cfg.rest - 3)]
    assert stop_t.size * 0.01 > 2.0  # the 3 s stop (and the elevator ride) are there
    # smooth: accelerations of walking, not of a robot
    a = traj.acceleration(t)
    assert np.abs(a[:, :2]).max() < 4.0 and np.abs(a[:, 2]).max() < 3.0
    w = traj.angular_velocity(t)
    assert np.degrees(np.abs(w[:, 2]).max()) < 200.0 and np.degrees(np.abs(w[:, :2]).max()) < 40
    # head bob at step frequency: z minus the floor wobbles by a few cm while walking
    R, p = traj.pose(t)
    level = (p[:, 0] < 9.0) & (speed > 1.0)
    height = p[level, 2] - 0.0
    assert 1.70 < height.mean() < 1.80 and 0.01 < height.std() < 0.03
    spec = np.abs(np.fft.rfft(height - height.mean()))
    f = np.fft.rfftfreq(len(height), 0.01)
    assert abs(f[np.argmax(spec)] - cfg.step_frequency * (speed[level].mean() / 1.25)) < 0.4
    # head yaw / pitch / roll oscillate a few degrees around the walking direction
    heading = np.arctan2(v[level, 1], v[level, 0])
    yaw = np.arctan2(R[level, 1, 0], R[level, 0, 0])
    dyaw = np.degrees(np.angle(np.exp(1j * (yaw - heading))))
    assert 0.5 < np.abs(dyaw).max() < 10.0
    pitch = np.degrees(-np.arcsin(R[:, 2, 0]))
    assert 0.3 < np.abs(pitch).max() < 5.0
    # up the stairs to the storey, then down again in the elevator
    assert p[:, 2].max() == pytest.approx(STOREY + 1.75, abs=0.1)
    assert len(rides) == 1 and rides[0].z0 == STOREY and rides[0].z1 == 0.0


def test_stairs_are_climbed_at_stair_speed_along_the_flight(stand_in):
    traj, _ = stand_in
    cfg = WalkConfig()
    t = np.arange(0.0, traj.duration, 0.01)
    _, p = traj.pose(t)
    on_flight = (p[:, 0] > 10.3) & (p[:, 0] < 13.7) & (p[:, 2] < STOREY + 1.75)
    v3 = np.linalg.norm(traj.velocity(t[on_flight]), axis=1)
    # the 4 m x 3 m flight walked at 0.5-0.7 m/s along its 5 m slope (not along its 4 m plan)
    assert cfg.stairs_speed_range[0] - 0.05 < np.median(v3) < cfg.stairs_speed_range[1] + 0.05
    climb = t[on_flight][-1] - t[on_flight][0]
    assert 3.4 / cfg.stairs_speed_range[1] - 0.5 < climb < 4.3 / cfg.stairs_speed_range[0] + 0.5


def test_elevator_ride_accelerates_and_decelerates_smoothly(stand_in):
    traj, (ride,) = stand_in
    t = np.linspace(ride.t0 - 1.0, ride.t1 + 1.0, 800)
    vz = traj.velocity(t)[:, 2]
    az = traj.acceleration(t)[:, 2]
    assert -1.6 < vz.min() < -0.8  # cruising down at about 1.25 m/s
    assert 0.3 < np.abs(az).max() < 1.2  # elevators accelerate below about 1 m/s^2
    assert abs(vz[0]) < 0.02 and abs(vz[-1]) < 0.02


def test_same_seed_same_walk_and_different_seed_differs():
    a, _ = route_walk(WAYPOINTS, _stand_in_floor, seed=1)
    b, _ = route_walk(WAYPOINTS, _stand_in_floor, seed=1)
    c, _ = route_walk(WAYPOINTS, _stand_in_floor, seed=2)
    t = np.linspace(0, 20, 50)
    assert np.array_equal(a.channels(t), b.channels(t))
    assert not np.allclose(a.channels(t), c.channels(t))


def test_rotation_sweep_is_ten_degrees_about_the_vertical():
    spot = np.array([3.0, 4.0, 0.0])
    traj, t_ns = rotation_trajectory(spot, 36)
    R, p = traj.pose(t_ns * 1e-9)
    assert len(t_ns) == 36
    assert np.allclose(p, [3.0, 4.0, 1.75], atol=1e-12)
    Rz10 = rot_zyx(np.array([math.radians(10)]), np.zeros(1), np.zeros(1))[0]
    for k in range(1, 36):
        assert np.allclose(R[k], Rz10 @ R[k - 1], atol=1e-9)
    # the camera turns about its own optical axis (world vertical)
    Rc = R @ R_BC_OMNI
    assert np.allclose(Rc[:, :, 2], [0, 0, -1], atol=1e-12)


def test_pairs_are_a_thirtieth_of_a_second_apart():
    traj = Trajectory(0.0, 0.02, np.zeros((1000, 6)))
    t_ns, pair = frame_times("pairs", traj, 20, None)
    assert len(t_ns) == 20 and pair.tolist() == np.repeat(np.arange(10), 2).tolist()
    assert np.allclose(np.diff(t_ns.reshape(-1, 2), axis=1), 1e9 / 30, atol=1)
    assert t_ns[-1] <= traj.duration * 1e9


def test_route_frames_at_a_given_rate_stop_at_the_end_of_the_route():
    traj = Trajectory(0.0, 0.02, np.zeros((501, 6)))  # 10 s
    t_ns, pair = frame_times("route", traj, 1000, 30.0)
    assert pair is None and len(t_ns) == 301 and t_ns[-1] == 10_000_000_000
    assert np.allclose(np.diff(t_ns), 1e9 / 30, atol=1)
    t_ns, _ = frame_times("route", traj, 11, None)  # spread over the route
    assert t_ns.tolist() == [k * 1_000_000_000 for k in range(11)]


def test_bad_walk_arguments_are_named():
    with pytest.raises(ValueError, match="walk must be one of route, reverse, rotation, pairs"):
        frame_times("circle", Trajectory(0, 0.02, np.zeros((10, 6))), 5, None)
    with pytest.raises(ValueError, match="frames must be >= 1"):
        frame_times("route", Trajectory(0, 0.02, np.zeros((10, 6))), 0, None)
    with pytest.raises(ValueError, match="at least 2 waypoints"):
        route_walk(WAYPOINTS[:1], _stand_in_floor, seed=0)
    with pytest.raises(ValueError, match="leaves the building's floor"):
        route_walk(WAYPOINTS[:2], lambda p: math.nan, seed=0)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_route_of_3000_frames_visits_every_place_like_the_paper(seed):
    # the LIS paper's sequences: corridor 61-70 %, room 12-19 %, door 4-9 %, stairs 9-10 %,
    # elevator 2-4 % of the frames; the done-when rule: corridor the majority, elevator the rarest
    from sim.generate import generate_building

    building = generate_building(seed)
    walk = make_walk(building, "route", 3000, seed=seed)
    _, t_wc = walk.camera_pose(walk.frame_t, R_BC_OMNI)
    places = [building.place_at(p) for p in t_wc]
    counts = Counter(places)
    five = {c: counts[c] / 3000 for c in ("corridor", "room", "door", "stairs", "elevator")}
    assert all(v > 0.02 for v in five.values()), five
    assert five["corridor"] > 0.5, five
    assert all(five["elevator"] < v for c, v in five.items() if c != "elevator"), five
    # the street is a short part of the walk, and there is none in a building without one
    if building.has_outdoor:
        assert 0.0 < counts["outdoor"] / 3000 < 0.1, counts
    else:
        assert counts["outdoor"] == 0, counts
    # the stairs are taken once and the elevator once (one run of frames each)
    runs = Counter(p for p, q in zip(places, ["start", *places[:-1]], strict=True) if p != q)
    assert runs["stairs"] == 1 and runs["elevator"] == 1, runs
    assert len(walk.rides) == 1
    # the helmet goes up and down a storey and stays about 1.75 m above the floor
    heights = t_wc[::10, 2] - np.array([building.floor_z_at(p) for p in t_wc[::10]])
    assert t_wc[:, 2].max() - t_wc[:, 2].min() > 2.5
    assert np.median(heights) == pytest.approx(1.75, abs=0.03)
    # turns at a person's pace: U-turns happen while standing, not as a spin on departure
    t = np.arange(0.0, walk.trajectory.duration, 0.01)
    yaw_rate = np.degrees(np.abs(walk.trajectory.angular_velocity(t)[:, 2]))
    assert np.percentile(yaw_rate, 99) < 150 and yaw_rate.max() < 200


def test_reverse_walk_is_the_route_from_its_end():
    from sim.session import SimOptions, SimSession

    def runs(walk):
        places = SimSession(SimOptions(building=2, walk=walk, frames=120, seed=2)).places()
        return [p for k, p in enumerate(places) if k == 0 or places[k - 1] != p]

    route, reverse = runs("route"), runs("reverse")
    assert reverse[0] == route[-1] and reverse[-1] == route[0]
    assert {"stairs", "elevator"} <= set(reverse)

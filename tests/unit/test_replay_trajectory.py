"""Trajectories evo reads right: a simulated session's ground truth, its replay and its odometry
on one time base, in evo's TUM format (``t tx ty tz qx qy qz qw``), associated by time as
``evo_ape`` does (nearest stamp within 10 ms) without evo itself."""

from __future__ import annotations

import numpy as np
import pytest

from device.cli import main

SIM = ["--building", "1", "--walk", "route", "--frames", "6", "--fps", "3", "--size", "160x120"]


def read_tum(path) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """evo's file_interface.read_tum_trajectory_file: (t s, xyz + quaternion xyzw, comments)."""
    rows, comments = [], []
    for line in path.read_text().splitlines():
        if line.startswith("#"):
            comments.append(line)
        elif line.strip():
            values = [float(v) for v in line.replace(",", " ").split()]
            assert len(values) == 8, line
            rows.append(values)
    a = np.array(rows)
    return a[:, 0], a[:, 1:], comments


def associate(t_ref: np.ndarray, t_est: np.ndarray, max_diff: float = 0.01) -> list[tuple]:
    """evo's sync.associate_trajectories: each estimate stamp to the nearest reference stamp."""
    pairs = []
    for j, t in enumerate(t_est):
        i = int(np.argmin(np.abs(t_ref - t)))
        if abs(t_ref[i] - t) <= max_diff:
            pairs.append((i, j))
    return pairs


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    d = tmp_path_factory.mktemp("traj")
    assert main(["sim", *SIM, "--out", str(d / "s.mcap"), "--no-range"]) == 0
    assert main(["sim", *SIM, "--out", str(d / "set")]) == 0
    return d


def test_sim_folder_writes_its_frame_times(simulated):
    t_gt, _, comments = read_tum(simulated / "set" / "trajectory.tum")
    assert any("time: the walk's time base" in c for c in comments)
    rows = [
        line.split()
        for line in (simulated / "set" / "frames" / "timestamps.txt").read_text().splitlines()
        if not line.startswith("#")
    ]
    assert [name for _, name in rows] == [f"{k:06d}.png" for k in range(6)]
    assert np.array_equal([float(t) for t, _ in rows], t_gt)
    assert np.allclose(np.diff(t_gt), 1 / 3)  # the walk's 3 fps, not an assumed 30


def test_replay_trajectory_aligns_with_the_ground_truth(simulated, capsys):
    out = simulated / "replay.tum"
    code = main(["replay", str(simulated / "s.mcap"), "--out", str(simulated / "r"),
                 "--trajectory", str(out)])  # fmt: skip
    assert code == 0, capsys.readouterr().err
    t_gt, gt, _ = read_tum(simulated / "set" / "trajectory.tum")
    t_est, est, comments = read_tum(out)
    assert any("time: the session's timebase" in c for c in comments)
    pairs = associate(t_gt, t_est)
    assert len(pairs) == len(t_est) == len(t_gt)  # every pose, the same instant: not 27 of 80
    assert all(t_gt[i] == t_est[j] for i, j in pairs)
    # the estimate is the odometry's, in its own world frame: the wearer stands and turns his
    # head at the walk's start, so each pair's turn since the first pose agrees
    turn_gt, turn_est = _turn_deg(gt[:, 3:]), _turn_deg(est[:, 3:])
    assert turn_gt[-1] > 5.0
    assert np.allclose(turn_est, turn_gt, atol=1.5), (turn_est, turn_gt)


def _turn_deg(q: np.ndarray) -> np.ndarray:
    """(N,) rotation angle of each unit quaternion (x y z w) from the first, degrees."""
    dot = np.clip(np.abs(q @ q[0]), 0.0, 1.0)
    return np.degrees(2.0 * np.arccos(dot))


def test_odometry_of_the_folder_is_on_the_same_time_base(simulated, capsys):
    out = simulated / "odo.tum"
    code = main(["odometry", str(simulated / "set" / "frames"), "--calib",
                 str(simulated / "set" / "calibration.toml"), "--out", str(out)])  # fmt: skip
    assert code == 0, capsys.readouterr().err
    t_gt, _, _ = read_tum(simulated / "set" / "trajectory.tum")
    t_est, _, comments = read_tum(out)
    assert any("timestamps.txt" in c for c in comments)
    assert np.array_equal(t_est, t_gt)

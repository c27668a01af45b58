"""Camera-IMU extrinsics in the calibration: the [imu] table, Kalibr's T_cam_imu, DepthAI's
board calibration, the simulator's helmet, and the checks that refuse a non-rotation."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from device.cli import main
from hal.calibration import (
    Calibration,
    ImuExtrinsics,
    imu_extrinsics_from_depthai,
    load_calibration,
    save_calibration,
)
from hal.errors import CalibrationError

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "calib"
CAMERA = """[camera]
model = "pinhole"
size = [640, 480]
focal = [500.0, 500.0]
center = [319.5, 239.5]
"""
RZ90 = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]


def calibration(tmp_path: Path, imu_table: str) -> Path:
    path = tmp_path / "calibration.toml"
    path.write_text(CAMERA + "[imu]\n" + imu_table)
    return path


def test_toml_round_trip_and_show_json(tmp_path, capsys):
    path = calibration(tmp_path, f"rotation = {RZ90}\ntranslation = [0.01, -0.02, 0.05]\n")
    calib = load_calibration(path)
    assert isinstance(calib.imu, ImuExtrinsics)
    assert calib.imu.rotation.dtype == np.float64 and calib.imu.rotation.shape == (3, 3)
    np.testing.assert_array_equal(calib.imu.rotation, RZ90)
    np.testing.assert_array_equal(calib.imu.translation, [0.01, -0.02, 0.05])
    # v_cam = R v_imu + t: the IMU's x axis is the camera's y axis
    np.testing.assert_allclose(calib.imu.rotation @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    out = tmp_path / "again.toml"
    save_calibration(calib, out)
    assert "[imu]\nrotation = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]" in (
        out.read_text()
    )
    assert load_calibration(out) == calib
    assert calib.cropped(10, 10, 100, 100).imu == calib.imu == calib.scaled(0.5).imu
    assert main(["calib", "show", str(path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["imu"] == {"rotation": RZ90, "translation": [0.01, -0.02, 0.05]}
    assert main(["calib", "show", str(path)]) == 0
    text = capsys.readouterr().out
    assert "imu rotation" in text and "imu translation     [0.01, -0.02, 0.05] m" in text


def test_quaternion_is_accepted_and_written_as_a_rotation(tmp_path):
    half = math.sqrt(0.5)
    path = calibration(
        tmp_path, f"quaternion_wxyz = [{half}, 0, 0, {half}]\ntranslation = [0, 0, 0]\n"
    )
    calib = load_calibration(path)
    np.testing.assert_allclose(calib.imu.rotation, RZ90, atol=1e-15)
    assert "rotation" in calib.to_toml_dict()["imu"]
    assert "quaternion_wxyz" not in calib.to_toml_dict()["imu"]


def test_no_imu_table_is_none(tmp_path, capsys):
    path = tmp_path / "c.toml"
    path.write_text(CAMERA)
    assert load_calibration(path).imu is None
    assert main(["calib", "show", str(path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["imu"] is None


@pytest.mark.parametrize(
    "table, match",
    [
        (
            "rotation = [[2.0, 0, 0], [0, 2.0, 0], [0, 0, 2.0]]\ntranslation = [0, 0, 0]",
            r"key 'imu.rotation': expected a rotation \(orthonormal, det \+1\)",
        ),
        (
            "rotation = [[1.0, 0, 0], [0, 1.0, 0], [0, 0, -1.0]]\ntranslation = [0, 0, 0]",
            r"key 'imu.rotation': expected a rotation .*det -1",
        ),
        (
            "rotation = [[1.0, 0], [0, 1.0]]\ntranslation = [0, 0, 0]",
            r"key 'imu.rotation': expected 3 rows of 3 numbers",
        ),
        (
            "rotation = [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]\ntranslation = [0, nan, 0]",
            r"key 'imu.translation': expected 3 numbers \[x, y, z\] in metres \(finite\)",
        ),
        (
            "rotation = [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]\ntranslation = [0, 0, 35.0]",
            r"key 'imu.translation': expected metres, at most 2.0 m from the camera, got 35 m",
        ),
        ("rotation = [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]", r"missing key 'imu.translation'"),
        ("translation = [0, 0, 0]", r"key 'imu.rotation'.*either rotation"),
        (
            "quaternion_wxyz = [1, 0, 0, 0]\nrotation = [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]\n"
            "translation = [0, 0, 0]",
            r"either rotation \(3x3 rows\) or quaternion_wxyz",
        ),
        (
            "quaternion_wxyz = [2, 0, 0, 0]\ntranslation = [0, 0, 0]",
            r"key 'imu.quaternion_wxyz': expected unit norm, got 2",
        ),
        (
            "rotation = [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]\ntranslation = [0, 0, 0]\n"
            "lever = 1",
            r"key 'imu.lever'",
        ),
    ],
)
def test_bad_imu_table_is_one_line_naming_file_and_key(tmp_path, capsys, table, match):
    path = calibration(tmp_path, table + "\n")
    with pytest.raises(CalibrationError, match=match) as info:
        load_calibration(path)
    assert str(path) in str(info.value)
    assert main(["calib", "show", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0] and "imu." in err[0]


def test_kalibr_camchain_t_cam_imu():
    calib = load_calibration(FIXTURES / "kalibr_imucam.yaml")
    T = np.array(
        [
            [0.01486554298179427, 0.9995572490083462, -0.02577443669744028, 0.06522290953553112],
            [-0.9998809296985752, 0.01496721332471924, 0.0037561883579669726, -0.02070638549271943],
            [0.004140296794224038, 0.025715529947966016, 0.9996607271779023, -0.008054602460029517],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )
    np.testing.assert_array_equal(calib.imu.matrix(), T)
    np.testing.assert_array_equal(calib.imu.translation, T[:3, 3])
    R_ic, p_cam_in_imu = calib.imu.inverse()
    np.testing.assert_allclose(R_ic @ calib.imu.rotation, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(R_ic @ T[:3, 3] + p_cam_in_imu, 0.0, atol=1e-15)
    # the camchain without IMU has none
    assert load_calibration(FIXTURES / "kalibr_camchain_omni.yaml").imu is None


def test_kalibr_bad_t_cam_imu_names_the_key(tmp_path, capsys):
    text = (FIXTURES / "kalibr_imucam.yaml").read_text().replace("0.9996607271779023", "3.0")
    path = tmp_path / "camchain-imucam.yaml"
    path.write_text(text)
    assert main(["calib", "show", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "key 'cam0.T_cam_imu'" in err[0] and "rotation" in err[0]


class FakeCalibrationHandler:
    """The two DepthAI v3 ``CalibrationHandler`` calls used (4x4 lists, translation in cm)."""

    def __init__(self, T_cam_imu_cm, inverse_only=False, missing=False):
        self.T, self.missing = np.array(T_cam_imu_cm, dtype=float), missing
        if not inverse_only:
            self.getImuToCameraExtrinsics = self._imu_to_camera

    def _imu_to_camera(self, socket, use_spec_translation=False):
        if self.missing:
            raise RuntimeError("There is no IMU extrinsics linked to camera CAM_A")
        return self.T.tolist()

    def getCameraToImuExtrinsics(self, socket, use_spec_translation=False):  # noqa: N802
        return np.linalg.inv(self.T).tolist()


@pytest.mark.parametrize("inverse_only", [False, True])
def test_depthai_board_calibration_in_metres(inverse_only):
    T = np.eye(4)
    T[:3, :3] = RZ90
    T[:3, 3] = [2.0, -1.5, 0.5]  # cm, as DepthAI stores them
    imu = imu_extrinsics_from_depthai(FakeCalibrationHandler(T, inverse_only), "CAM_A")
    np.testing.assert_allclose(imu.rotation, RZ90, atol=1e-12)
    np.testing.assert_allclose(imu.translation, [0.02, -0.015, 0.005], atol=1e-12)


def test_depthai_board_without_imu_link_is_a_calibration_error():
    with pytest.raises(CalibrationError, match="DepthAI calibration: no IMU-to-camera"):
        imu_extrinsics_from_depthai(FakeCalibrationHandler(np.eye(4), missing=True), "CAM_A")


def test_extrinsics_refuse_bad_arrays_and_are_read_only():
    with pytest.raises(CalibrationError, match="3x3"):
        ImuExtrinsics(np.eye(2), np.zeros(3))
    with pytest.raises(CalibrationError, match="translation"):
        ImuExtrinsics(np.eye(3), [0.0, np.inf, 0.0])
    imu = ImuExtrinsics(np.eye(3), np.zeros(3))
    with pytest.raises(ValueError):
        imu.rotation[0, 0] = 2.0
    with pytest.raises(CalibrationError, match="imu"):
        Calibration("pinhole", (8, 8), (3.5, 3.5), focal=(5.0, 5.0), imu="eye")


@pytest.mark.parametrize("camera", ["omni", "pinhole"])
def test_sim_gravity_rotated_by_the_extrinsics_is_the_cameras_true_down(camera):
    # the helmet turns on one spot (36 frames 10 degrees apart) with a perfect IMU; at each
    # frame's instant the specific force (-gravity at rest), turned into
    # the camera frame by the calibration's extrinsics, points opposite the true world-down
    # seen from the camera (R_wc from the sim's truth). The pinhole helmet rotation is not
    # symmetric, so a transposed rotation fails this test.
    from hal.camera import open_camera
    from hal.imu import open_imu
    from hal.stream import SensorStream

    uri = f"sim:?building=2&walk=rotation&camera={camera}&size=64x48&imu=perfect&rate=0"
    with open_camera(uri) as cam, open_imu(uri) as imu_dev:
        imu = cam.calibration.imu
        assert imu is not None and np.all(imu.translation == 0.0)
        angles = []
        for bundle in SensorStream(camera=cam, imu=imu_dev).frames():
            last = bundle.imu[-1]
            assert last.t_device_ns == bundle.frame.t_device_ns  # the IMU of its instant
            truth = cam.truth(bundle.frame.seq)
            w, x, y, z = truth["orientation"]
            R_wc = np.array(
                [
                    [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                    [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                    [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
                ]
            )
            down_cam = R_wc.T @ [0.0, 0.0, -1.0]
            measured = -(imu.rotation @ np.asarray(last.accel))
            cos = measured @ down_cam / np.linalg.norm(measured)
            angles.append(math.degrees(math.acos(min(1.0, cos))))
    assert len(angles) == 36
    assert max(angles) < 0.01, max(angles)  # measured: 0.0 (omni), 1.2e-6 deg (pinhole)


def test_sim_data_set_calibration_has_the_extrinsics(tmp_path, capsys):
    out = tmp_path / "set"
    argv = ["sim", "--walk", "rotation", "--frames", "1", "--size", "64x48", "--camera"]
    assert main([*argv, "pinhole", "--out", str(out), "--json"]) == 0
    capsys.readouterr()
    assert main(["calib", "show", str(out / "calibration.toml"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    meta = json.loads((out / "meta.json").read_text())
    assert doc["imu"]["rotation"] == np.array(meta["R_bc"]).T.tolist()
    assert doc["imu"]["translation"] == [0.0, 0.0, 0.0]


def test_time_offset_round_trips_and_reads_kalibrs_timeshift(tmp_path):
    """``[imu] time_offset_s`` (Kalibr's sign: t_imu = t_cam + offset) survives the TOML writer
    and reader, is read from a camchain-imucam's ``timeshift_cam_imu``, and a value in the wrong
    unit (ms) is refused naming the key."""
    from hal.calibration import load_calibration

    calib = load_calibration(
        _write(
            tmp_path / "camchain-imucam.yaml",
            "cam0:\n  camera_model: omni\n  intrinsics: [0.9, 300.0, 300.0, 320.0, 240.0]\n"
            "  distortion_model: none\n  resolution: [640, 480]\n"
            "  T_cam_imu: [[1,0,0,0.01],[0,1,0,0],[0,0,1,0],[0,0,0,1]]\n"
            "  timeshift_cam_imu: 0.0123\n",
        )
    )
    assert calib.imu.time_offset_s == pytest.approx(0.0123)
    assert calib.imu.translation[0] == pytest.approx(0.01)
    again = type(calib).loads(calib.dumps(), source="round trip")
    assert again.imu == calib.imu and again.imu.time_offset_s == pytest.approx(0.0123)
    with pytest.raises(CalibrationError, match="imu.time_offset_s"):
        ImuExtrinsics(np.eye(3), np.zeros(3), time_offset_s=12.3)


def _write(path, text):
    path.write_text(text)
    return path

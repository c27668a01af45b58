"""Calibration as data: to_dict/from_dict and dumps/loads round trips (with the mirror ring and
the IMU extrinsics), the fingerprint, and the mirror ring's mask."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from hal.calibration import (
    Calibration,
    ImuExtrinsics,
    MirrorRing,
    load_calibration,
    save_calibration,
)
from hal.errors import CalibrationError
from pipeline.features import calibration_mask, ring_mask

ROT = [[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]
IMU = ImuExtrinsics(ROT, [0.01, -0.02, 0.03])
RING = MirrorRing((320.0, 240.0), (60.0, 230.0))
OMNI = Calibration(
    "omni",
    (640, 480),
    (321.5, 238.25),
    focal=(250.0, 251.0),
    xi=0.9,
    distortion=(0.01, -0.002, 0.0003, -0.0004),
    skew=0.5,
    mirror=RING,
    imu=IMU,
)
PINHOLE = Calibration("pinhole", (64, 48), (31.5, 23.5), focal=(50.0, 50.0), imu=IMU)
OCAM = Calibration(
    "ocam",
    (1230, 1000),
    (615.2, 498.7),
    polynomial=(-280.0, 0.0, 0.0011, -1.2e-6, 2.0e-9),
    inverse_polynomial=(410.0, 250.0, -18.0, 12.0, 5.0),
    affine=(1.0, 0.0001, -0.0002),
    mirror=MirrorRing((615.0, 499.0), (120.0, 480.0)),
    imu=IMU,
)
CALIBRATIONS = {"omni": OMNI, "pinhole": PINHOLE, "ocam": OCAM, "bare": replace(OMNI, imu=None)}


@pytest.mark.parametrize("name", CALIBRATIONS)
def test_to_dict_from_dict_round_trip_keeps_everything(name):
    calib = CALIBRATIONS[name]
    back = Calibration.from_dict(calib.to_dict())
    assert back == calib
    assert back.to_dict() == calib.to_dict()
    assert back.fingerprint() == calib.fingerprint()
    assert back.imu == calib.imu and back.mirror == calib.mirror


@pytest.mark.parametrize("name", CALIBRATIONS)
def test_dumps_loads_round_trip_and_the_file_too(name, tmp_path):
    calib = CALIBRATIONS[name]
    back = Calibration.loads(calib.dumps())
    assert back == calib and back.fingerprint() == calib.fingerprint()
    path = tmp_path / "calibration.toml"
    save_calibration(calib, path)
    assert load_calibration(path) == calib
    assert Calibration.loads(path.read_text()) == calib


def test_loads_reads_a_quaternion_and_names_the_source():
    text = (
        '[camera]\nmodel = "pinhole"\nsize = [64, 48]\nfocal = [50.0, 50.0]\n'
        "center = [31.5, 23.5]\n[imu]\nquaternion_wxyz = [0.0, 0.0, 0.0, 1.0]\n"
        "translation = [0.0, 0.0, 0.0]\n"
    )
    calib = Calibration.loads(text)
    np.testing.assert_allclose(calib.imu.rotation, np.diag([-1.0, -1.0, 1.0]), atol=1e-15)
    with pytest.raises(CalibrationError, match=r"^helmet\.toml: key 'camera\.focal'"):
        Calibration.loads(text.replace("50.0, 50.0", "0.0, 50.0"), source="helmet.toml")
    scaled = text.replace(
        "quaternion_wxyz = [0.0, 0.0, 0.0, 1.0]", "rotation = [[1, 0, 0], [0, 1, 0], [0, 0, 2]]"
    )
    with pytest.raises(CalibrationError, match=r"^calibration: key 'imu.rotation': expected a rot"):
        Calibration.loads(scaled)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d.pop("focal"), r"^m\.npz: missing key 'focal'"),
        (lambda d: d.update(size=[640.5, 480]), r"^m\.npz: key 'size': expected 2 positive"),
        (lambda d: d.update(model="fisheye"), r"^m\.npz: key 'model': expected one of"),
        (lambda d: d.update(xi=-1.0), r"^m\.npz: key 'xi': expected >= 0"),
        (lambda d: d["mirror"].update(radius=[9.0, 3.0]), r"^m\.npz: key 'mirror\.radius'"),
        (lambda d: d["imu"].update(rotation=[[1, 0], [0, 1]]), r"^m\.npz: key 'imu\.rotation'"),
        (lambda d: d["imu"].update(translation=[0, 0, 9.0]), r"^m\.npz: key 'imu\.translation'"),
    ],
    ids=["no-focal", "size", "model", "xi", "ring", "rotation-shape", "imu-far"],
)
def test_from_dict_refuses_a_bad_document_in_one_line(change, message):
    doc = OMNI.to_dict()
    change(doc)
    with pytest.raises(CalibrationError, match=message) as info:
        Calibration.from_dict(doc, source="m.npz")
    assert "\n" not in str(info.value)
    with pytest.raises(CalibrationError, match="expected a mapping"):
        Calibration.from_dict([1, 2], source="m.npz")


def _changed(calib: Calibration) -> dict[str, Calibration]:
    """``calib`` with each of its parameters moved a little, by name."""
    out = {
        "size": replace(calib, size=(calib.size[0] + 2, calib.size[1])),
        "center": replace(calib, center=(calib.center[0], calib.center[1] + 1e-9)),
        "mirror": calib.with_mirror(MirrorRing(RING.center, (RING.radius[0], 231.0))),
        "imu": calib.with_imu(ImuExtrinsics(ROT, [0.01, -0.02, 0.031])),
        "no-imu": calib.with_imu(None),
    }
    if calib.mirror is not None:
        out["no-mirror"] = calib.with_mirror(None)
    if calib.model == "ocam":
        out["polynomial"] = replace(calib, polynomial=(*calib.polynomial[:-1], 3e-9))
        out["inverse"] = replace(calib, inverse_polynomial=(*calib.inverse_polynomial[:-1], 6.0))
        out["affine"] = replace(calib, affine=(1.0, 0.0, -0.0002))
        return out
    out["focal"] = replace(calib, focal=(calib.focal[0] * 1.001, calib.focal[1]))
    out["distortion"] = replace(calib, distortion=(*calib.distortion[:3], 1e-6))
    out["skew"] = replace(calib, skew=calib.skew + 0.25)
    if calib.model == "omni":
        out["xi"] = replace(calib, xi=calib.xi + 1e-6)
        out["model"] = replace(calib, model="pinhole", xi=0.0)
    return out


@pytest.mark.parametrize("name", ["omni", "pinhole", "ocam"])
def test_fingerprint_changes_with_every_parameter(name):
    calib = CALIBRATIONS[name]
    fp = calib.fingerprint()
    assert len(fp) == 16 and int(fp, 16) >= 0
    changed = _changed(calib)
    prints = {k: c.fingerprint() for k, c in changed.items()}
    assert fp not in prints.values(), [k for k, p in prints.items() if p == fp]
    assert len(set(prints.values())) == len(prints)


def test_fingerprint_is_the_one_place_models_were_stored_with():
    # the value of omnihelm b92ccf8 (pipeline.lines.calibration_fingerprint): place models and
    # their cache names keep matching the calibration they were made with
    assert OMNI.fingerprint() == "1ca2cd994ff1957e"
    spelled = replace(OMNI, mirror=MirrorRing((320, 240), (60, 230)))  # ints: the same ring
    assert spelled.mirror == RING and spelled.fingerprint() == OMNI.fingerprint()


def _direct_mask(ring: MirrorRing, h: int, w: int, margin: float) -> np.ndarray:
    out = np.zeros((h, w), dtype=bool)
    (cx, cy), (r0, r1) = ring.center, ring.radius
    for v in range(h):
        for u in range(w):
            out[v, u] = r0 + margin <= math.hypot(u - cx, v - cy) <= r1 - margin
    return out


@pytest.mark.parametrize(
    ("ring", "shape", "margin"),
    [
        (MirrorRing((17.3, 12.6), (4.1, 13.7)), (30, 40), 0.0),
        (MirrorRing((17.3, 12.6), (4.1, 13.7)), (30, 40), 2.35),
        (MirrorRing((-3.2, 40.7), (0.0, 25.3)), (37, 23), 0.0),  # centre outside, cut by the edge
        (MirrorRing((10.5, 10.5), (5.2, 6.1)), (21, 21), 0.5),  # margins meet: nothing left
    ],
    ids=["ring", "margin", "cut", "closed"],
)
def test_mask_is_the_ring_pixel_by_pixel(ring, shape, margin):
    mask = ring.mask(shape, margin)
    assert mask.shape == shape and mask.dtype == bool and mask.flags.c_contiguous
    np.testing.assert_array_equal(mask, _direct_mask(ring, *shape, margin))
    if margin == 0.0:
        np.testing.assert_array_equal(ring_mask(ring, shape), mask)
    pts = np.argwhere(mask)
    np.testing.assert_array_equal(ring.contains(pts[:, 1], pts[:, 0], margin), True)


def test_calibration_mask_is_the_mirror_mask_and_a_bad_margin_is_refused():
    np.testing.assert_array_equal(calibration_mask(OMNI, (480, 640)), RING.mask((480, 640)))
    assert calibration_mask(PINHOLE, (48, 64)) is None
    with pytest.raises(ValueError, match="margin"):
        RING.mask((480, 640), -1.0)


def test_loads_checks_like_a_file_load(tmp_path):
    folded = replace(OMNI, distortion=(1e300, 1e300, 0.0, 0.0))  # constructs: not yet usable
    path = tmp_path / "folded.toml"
    save_calibration(folded, path)
    with pytest.raises(CalibrationError, match=r"^attachment: key 'distortion'") as info:
        Calibration.loads(folded.dumps(), source="attachment")
    with pytest.raises(CalibrationError, match="key 'distortion'") as from_file:
        load_calibration(path)
    assert str(from_file.value) == str(info.value).replace("attachment", str(path), 1)

"""Kalibr camchain YAML (``camchain.yaml``, ``camchain-imucam.yaml``): ``camera_model: omni`` or
``pinhole``, ``distortion_model: radtan`` or ``none``, ``intrinsics: [xi, fu, fv, pu, pv]``,
``resolution: [w, h]``; ``T_cam_imu`` of a camchain-imucam file becomes
:attr:`Calibration.imu <hal.calibration.types.Calibration.imu>`."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from hal.calibration._values import (
    Fields,
    as_number_list,
    distortion4,
    nonnegative_xi,
    positive_focal,
)
from hal.calibration.types import Calibration, ImuExtrinsics, build
from hal.errors import CalibrationError

log = logging.getLogger(__name__)


def _kalibr_imu(f: Fields) -> ImuExtrinsics | None:
    """Kalibr's ``T_cam_imu`` (camchain-imucam.yaml): IMU -> this camera, metres; with its
    ``timeshift_cam_imu`` (s; t_imu = t_cam + shift) as ``time_offset_s``."""
    if not f.has("T_cam_imu"):
        return None
    value = f.raw("T_cam_imu", "a 4x4 matrix")
    seq = as_number_list(value, flat=True)
    if seq is None or len(seq) != 16:
        raise f.fail("T_cam_imu", "a 4x4 matrix (4 rows of 4 numbers)", value)
    shift = f.number("timeshift_cam_imu", "a number (seconds)", 0.0)
    try:
        M = np.array(seq).reshape(4, 4)
        return ImuExtrinsics(ImuExtrinsics.from_matrix(M).rotation, M[:3, 3], time_offset_s=shift)
    except CalibrationError as exc:
        detail = str(exc).split(": ", 1)[-1]
        raise CalibrationError(f"{f.source}: key '{f.prefix}T_cam_imu': {detail}") from None


def read_kalibr(path: Path, doc: dict, cams: list[str], camera: str | None) -> Calibration:
    """Camera ``camera`` (default the first of ``cams``, the keys with a ``camera_model``) of a
    parsed camchain ``doc``."""
    name = camera or cams[0]
    if name not in doc or not isinstance(doc[name], dict):
        raise CalibrationError(f"{path}: no camera '{name}' (the file has {', '.join(cams)})")
    if camera is None and len(cams) > 1:
        log.info("%s: %d cameras, using %s", path, len(cams), name)
    f = Fields(str(path), doc[name], f"{name}.")
    model = f.string("camera_model", "'omni' or 'pinhole'")
    if model not in ("omni", "pinhole"):
        raise f.fail("camera_model", "'omni' or 'pinhole' (others are not supported)", model)
    n = 5 if model == "omni" else 4
    layout = "[xi, fu, fv, pu, pv]" if model == "omni" else "[fu, fv, pu, pv]"
    intr = f.numbers("intrinsics", n, f"{n} numbers {layout}")
    xi = nonnegative_xi(f, "intrinsics", intr[0]) if model == "omni" else None
    focal = positive_focal(f, "intrinsics", intr[n - 4 : n - 2])
    dmodel = f.string("distortion_model", "'radtan' or 'none'") if f.has("distortion_model") else ""
    distortion = None
    if dmodel == "radtan":
        coeffs = f.numbers("distortion_coeffs", None, "4 numbers [k1, k2, p1, p2]")
        distortion = distortion4(f, "distortion_coeffs", coeffs)
    elif dmodel not in ("", "none"):
        raise f.fail("distortion_model", "'radtan' or 'none' (others are not supported)", dmodel)
    res = f.size("resolution", "[width, height] in pixels")
    return build(
        str(path),
        model=model,
        size=res,
        center=intr[n - 2 :],
        focal=focal,
        xi=xi,
        distortion=distortion,
        imu=_kalibr_imu(f),
    )

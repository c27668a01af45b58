"""Kalibr camchain YAML (``camchain.yaml``, ``camchain-imucam.yaml``), read and written.

Kalibr's models and the product's: ``omni`` + ``radtan``/``none`` -> omni (``intrinsics: [xi, fu,
fv, pu, pv]``), ``pinhole`` + ``radtan``/``none`` -> pinhole (``[fu, fv, pu, pv]``), ``pinhole`` +
``equidistant`` -> kb (``distortion_coeffs: [k1, k2, k3, k4]``), ``ds`` -> ds (``[xi, alpha, fu,
fv, pu, pv]``), ``eucm`` -> eucm (``[alpha, beta, fu, fv, pu, pv]``); ``resolution: [w, h]``.
``T_cam_imu`` and ``timeshift_cam_imu`` of a camchain-imucam file become
:attr:`Calibration.imu <hal.calibration.types.Calibration.imu>` (``time_offset_s``, the same
sign). :func:`format_kalibr` writes one camera ``cam0`` back (floats by ``repr``: exact).
"""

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
    kmodel = f.string("camera_model", "'omni', 'pinhole', 'ds' or 'eucm'")
    if kmodel not in INTRINSICS:
        raise f.fail(
            "camera_model", "'omni', 'pinhole', 'ds' or 'eucm' (others are not supported)", kmodel
        )
    names = INTRINSICS[kmodel]
    n = len(names)
    layout = "[" + ", ".join(names) + "]"
    intr = dict(zip(names, f.numbers("intrinsics", n, f"{n} numbers {layout}"), strict=True))
    focal = positive_focal(f, "intrinsics", (intr["fu"], intr["fv"]))
    dmodel = (
        f.string("distortion_model", "'radtan', 'equidistant' or 'none'")
        if f.has("distortion_model")
        else ""
    )
    allowed = DISTORTIONS[kmodel]
    if dmodel not in allowed:
        shown = ", ".join(f"'{d}'" for d in allowed if d)
        raise f.fail(
            "distortion_model",
            f"{shown} for camera_model {kmodel!r} (others are not supported)",
            dmodel,
        )
    model = "kb" if dmodel in ("equidistant", "equi") else kmodel
    distortion = None
    if dmodel == "radtan":
        coeffs = f.numbers("distortion_coeffs", None, "4 numbers [k1, k2, p1, p2]")
        distortion = distortion4(f, "distortion_coeffs", coeffs)
    elif model == "kb":
        distortion = f.numbers("distortion_coeffs", 4, "4 numbers [k1, k2, k3, k4]")
    res = f.size("resolution", "[width, height] in pixels")
    xi = intr.get("xi")
    if model == "omni":
        xi = nonnegative_xi(f, "intrinsics", xi)
    return build(
        str(path),
        model=model,
        size=res,
        center=(intr["pu"], intr["pv"]),
        focal=focal,
        xi=xi,
        alpha=intr.get("alpha"),
        beta=intr.get("beta"),
        distortion=distortion,
        imu=_kalibr_imu(f),
    )


#: Kalibr's intrinsics vector per camera_model
INTRINSICS = {
    "omni": ("xi", "fu", "fv", "pu", "pv"),
    "pinhole": ("fu", "fv", "pu", "pv"),
    "ds": ("xi", "alpha", "fu", "fv", "pu", "pv"),
    "eucm": ("alpha", "beta", "fu", "fv", "pu", "pv"),
}
#: the distortion models read per camera_model ("": the key is absent)
DISTORTIONS = {
    "omni": ("radtan", "none", ""),
    "pinhole": ("radtan", "equidistant", "equi", "none", ""),
    "ds": ("none", ""),
    "eucm": ("none", ""),
}
#: the product's models Kalibr holds: (camera_model, distortion_model)
KALIBR_MODELS = {
    "omni": ("omni", "radtan"),
    "pinhole": ("pinhole", "radtan"),
    "kb": ("pinhole", "equidistant"),
    "ds": ("ds", "none"),
    "eucm": ("eucm", "none"),
}


def yaml_float(value: float) -> str:
    """``repr`` of a float as YAML 1.1 reads it back (PyYAML wants a dot in ``1.0e-05``)."""
    text = repr(float(value))
    mantissa, e, exponent = text.partition("e")
    if e and "." not in mantissa:
        text = f"{mantissa}.0e{exponent}"
    return text


def _flow(values) -> str:
    return "[" + ", ".join(yaml_float(v) for v in values) + "]"


def format_kalibr(calib: Calibration, target: str) -> tuple[str, list[str]]:
    """The camchain YAML of ``calib`` as camera ``cam0`` (a camchain-imucam file's
    ``T_cam_imu`` and ``timeshift_cam_imu`` when it has ``[imu]``).

    Returns
    -------
    (text, dropped)
        The file's text, and what of ``calib`` the format has no place for (its mirror ring).

    Raises
    ------
    CalibrationError
        ``target``: a model Kalibr has not (ocam), or a skew (Kalibr's pinhole part has none).
    """
    if calib.model not in KALIBR_MODELS:
        raise CalibrationError(
            f"{target}: the kalibr format cannot hold the {calib.model} model (it holds "
            f"{', '.join(KALIBR_MODELS)})"
        )
    if calib.skew != 0.0:
        raise CalibrationError(
            f"{target}: the kalibr format cannot hold the skew ({calib.skew:g} px) of this "
            f"{calib.model} model (Kalibr's intrinsics have none)"
        )
    kmodel, dmodel = KALIBR_MODELS[calib.model]
    values = {"fu": calib.focal[0], "fv": calib.focal[1], "pu": calib.center[0]}
    values.update(pv=calib.center[1], xi=calib.xi, alpha=calib.alpha, beta=calib.beta)
    lines = [
        "cam0:",
        f"  camera_model: {kmodel}",
        f"  intrinsics: {_flow(values[k] for k in INTRINSICS[kmodel])}",
        f"  distortion_model: {dmodel}",
        f"  distortion_coeffs: {_flow(calib.distortion if dmodel != 'none' else ())}",
        f"  resolution: [{calib.size[0]}, {calib.size[1]}]",
    ]
    if calib.imu is not None:
        lines.append("  T_cam_imu:")
        lines += [f"  - {_flow(row)}" for row in calib.imu.matrix()]
        lines.append(f"  timeshift_cam_imu: {yaml_float(calib.imu.time_offset_s)}")
    lines += ["  cam_overlaps: []", "  rostopic: /cam0/image_raw"]
    dropped = ["the mirror ring"] if calib.mirror is not None else []
    return "\n".join(lines) + "\n", dropped

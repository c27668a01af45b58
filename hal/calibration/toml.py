"""The product's calibration format, TOML (``calibration.toml``; the keys are in the package's
docstring): text to a checked document and back.

:func:`parse_toml` is strict (an unknown table or key is an error: it is usually a typo) and
returns the document of :meth:`Calibration.from_dict <hal.calibration.types.Calibration.from_dict>`
(``Calibration.to_dict``'s keys, the ``[imu]`` quaternion turned into its rotation), which builds
and checks the calibration itself: :meth:`Calibration.loads` is the two together.
:func:`format_toml` is the inverse of the reading, for :meth:`Calibration.dumps`.
"""

from __future__ import annotations

import json
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from hal.calibration._values import (
    MODELS,
    Fields,
    against,
    as_number_list,
    nonnegative_xi,
    ocam_polynomials,
    positive_focal,
    quaternion_rotation,
    ring_radius,
)
from hal.errors import CalibrationError

#: the keys of ``[camera]`` per model
CAMERA_KEYS = {
    "omni": {"model", "size", "xi", "focal", "center", "distortion", "skew"},
    "pinhole": {"model", "size", "focal", "center", "distortion", "skew"},
    "ocam": {"model", "size", "center", "polynomial", "inverse_polynomial", "affine"},
    "ds": {"model", "size", "xi", "alpha", "focal", "center"},
    "eucm": {"model", "size", "alpha", "beta", "focal", "center"},
    "kb": {"model", "size", "focal", "center", "distortion"},
}
IMU_KEYS = {"rotation", "quaternion_wxyz", "translation", "time_offset_s"}


def parse_toml(text: str, source: str) -> dict[str, Any]:
    """The checked document of a ``calibration.toml``'s text.

    Parameters
    ----------
    text
        The file's text.
    source
        What to name in messages (the file's path).

    Returns
    -------
    dict
        ``Calibration.to_dict``'s keys: ``model``, ``size``, ``center`` and the model's
        parameters (absent optional ones are None), ``mirror`` (``{"center", "radius"}`` or None),
        ``imu`` (``{"rotation" 3x3 nested list, "translation"}`` or None).

    Raises
    ------
    CalibrationError
        Not TOML, an unknown table or key, a missing key, a wrong type, NaN/inf, focal <= 0,
        xi < 0, ...: one line naming ``source`` and the key.
    """
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CalibrationError(f"{source}: not valid TOML: {exc}") from None
    top = Fields(source, doc)
    unknown = set(doc) - {"camera", "mirror", "imu"}
    if unknown:
        raise top.fail(sorted(unknown)[0], "only the tables [camera], [mirror], [imu]", "unknown")
    camera = top.raw("camera", "the [camera] table")
    if not isinstance(camera, dict):
        raise top.fail("camera", "a table [camera]", camera)
    f = Fields(source, camera, "camera.")
    model = f.string("model", f"one of {MODELS}")
    if model not in MODELS:
        raise f.fail("model", f"one of {MODELS}", model)
    extra = set(camera) - CAMERA_KEYS[model]
    if extra:
        key = sorted(extra)[0]
        raise f.fail(key, f"only the keys {sorted(CAMERA_KEYS[model])} for model {model!r}", key)
    out: dict[str, Any] = {"model": model, "mirror": None, "imu": None}
    if "mirror" in doc:
        if not isinstance(doc["mirror"], dict):
            raise top.fail("mirror", "a table [mirror]", doc["mirror"])
        mf = Fields(source, doc["mirror"], "mirror.")
        extra = set(doc["mirror"]) - {"center", "radius", "rig_mask"}
        if extra:
            raise mf.fail(sorted(extra)[0], "only the keys center, radius, rig_mask", "unknown")
        center = mf.numbers("center", 2, "2 numbers [cx, cy]")
        radius = mf.numbers("radius", 2, "2 numbers [r_min, r_max] in pixels")
        out["mirror"] = {"center": center, "radius": ring_radius(mf, "radius", radius)}
        mask = mf.string("rig_mask", "the path of a rig mask file (PNG)", None)
        if mask is not None:
            if not mask:
                raise mf.fail("rig_mask", "the path of a rig mask file (PNG)", mask)
            # relative to the calibration file's folder (the current one for text without a file)
            base = Path(source).parent if Path(source).is_file() else Path.cwd()
            out["mirror"]["rig_mask"] = str((base / mask).resolve())
    if "imu" in doc:
        out["imu"] = _imu_table(top, doc["imu"])
    out["size"] = f.size("size")
    out["center"] = f.numbers("center", 2, "2 numbers [cx, cy] in pixels")
    if model == "ocam":
        pol = f.numbers("polynomial", None, "a list of numbers (OCamCalib pol)")
        inv = f.numbers("inverse_polynomial", None, "a list of numbers (OCamCalib invpol)")
        out["affine"] = f.numbers("affine", 3, "3 numbers [c, d, e]")
        ocam_polynomials(f, pol, inv)
        out["polynomial"], out["inverse_polynomial"] = pol, inv
        return out
    out["focal"] = positive_focal(f, "focal", f.numbers("focal", 2, "2 numbers [fx, fy] in pixels"))
    layout = "[k1, k2, k3, k4]" if model == "kb" else "[k1, k2, p1, p2]"
    out["distortion"] = f.numbers("distortion", 4, f"4 numbers {layout}", None)
    out["skew"] = f.number("skew", "a number (pixels)", 0.0)
    out["xi"] = None
    if model == "omni":
        out["xi"] = nonnegative_xi(f, "xi", f.number("xi", "a number >= 0"))
    elif model == "ds":
        out["xi"] = f.number("xi", "a number (the double sphere's xi)")
    if model in ("ds", "eucm"):
        out["alpha"] = f.number("alpha", "a number in [0, 1)")
    if model == "eucm":
        out["beta"] = f.number("beta", "a number > 0")
    return out


def _imu_table(top: Fields, table: Any) -> dict[str, Any]:
    """The ``[imu]`` table: ``rotation`` (3x3 rows) or ``quaternion_wxyz``, ``translation``, and
    ``time_offset_s`` (optional, 0: IMU time = camera time + offset, Kalibr's sign)."""
    if not isinstance(table, dict):
        raise top.fail("imu", "a table [imu]", table)
    f = Fields(top.source, table, "imu.")
    extra = set(table) - IMU_KEYS
    if extra:
        raise f.fail(
            sorted(extra)[0],
            "only the keys rotation (or quaternion_wxyz), translation, time_offset_s",
        )
    if ("rotation" in table) == ("quaternion_wxyz" in table):
        raise f.fail("rotation", "either rotation (3x3 rows) or quaternion_wxyz [w, x, y, z]")
    translation = f.numbers("translation", 3, "3 numbers [x, y, z] in metres")
    if "quaternion_wxyz" in table:
        q = f.numbers("quaternion_wxyz", 4, "4 numbers [w, x, y, z]")
        try:
            rotation = quaternion_rotation(q).tolist()
        except CalibrationError as exc:
            raise against(exc, top.source) from None
    else:
        rows = table["rotation"]
        if not (
            isinstance(rows, list)
            and len(rows) == 3
            and all(as_number_list(r) is not None and len(r) == 3 for r in rows)
        ):
            raise f.fail("rotation", "3 rows of 3 numbers [[r00, r01, r02], ...]", rows)
        rotation = [as_number_list(r) for r in rows]
    offset = f.number("time_offset_s", "a number (seconds)", 0.0)
    return {"rotation": rotation, "translation": translation, "time_offset_s": offset}


def _toml_value(value: Any) -> str:
    """TOML text of a str, int, float or list of them (floats by ``repr``: exact round trip)."""
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(value)
    return "[" + ", ".join(_toml_value(v) for v in value) + "]"


def format_toml(doc: Mapping[str, Mapping[str, Any]]) -> str:
    """TOML text of flat tables (``Calibration.to_toml_dict``), arrays kept on one line
    (tomli_w would spread them over many)."""
    parts = []
    for table, items in doc.items():
        lines = [f"[{table}]"] + [f"{k} = {_toml_value(v)}" for k, v in items.items()]
        parts.append("\n".join(lines) + "\n")
    return "\n".join(parts)

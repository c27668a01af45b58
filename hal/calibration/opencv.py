"""OpenCV calibrations: ``cv::FileStorage`` YAML or XML (``%YAML:1.0`` / ``%YAML 1.2`` /
``<opencv_storage>``) and plain YAML with the same names (flat lists, like ``outdoor_mei.yaml``):
``K`` (or ``camera_matrix``), ``D`` (or ``distortion_coefficients``), ``xi`` (no ``xi``:
pinhole), and the size in ``image_width``/``image_height`` if present. :func:`format_opencv`
writes the FileStorage YAML back (omni, pinhole)."""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from hal.calibration._values import (
    Fields,
    as_number_list,
    distortion4,
    first_key,
    nonnegative_xi,
    positive_focal,
)
from hal.calibration.types import Calibration, build
from hal.errors import CalibrationError


def _camera_matrix(f: Fields, key: str, value: Any) -> tuple[tuple, tuple, float]:
    """``(focal, center, skew)`` from a 3x3 K given as 9 numbers or a 3x3 array."""
    seq = as_number_list(value, flat=True)
    expected = "a 3x3 camera matrix [fx, s, cx, 0, fy, cy, 0, 0, 1]"
    if seq is None or len(seq) != 9:
        raise f.fail(key, expected, value)
    if not all(math.isfinite(v) for v in seq):
        raise f.fail(key, f"{expected} (finite)", seq)
    fx, s, cx, z1, fy, cy, z2, z3, one = seq
    if (z1, z2, z3) != (0.0, 0.0, 0.0) or abs(one - 1.0) > 1e-9:
        raise f.fail(key, expected, seq)
    return positive_focal(f, key, (fx, fy)), (cx, cy), s


def read_k_d_xi(path: Path, doc: Mapping[str, Any], size: tuple[int, int] | None) -> Calibration:
    """K, D, xi (OpenCV omnidir names and the plain-YAML spellings); no xi means pinhole."""
    f = Fields(str(path), doc)
    k_key = first_key(f, ("K", "camera_matrix", "cameraMatrix"))
    if k_key is None:
        raise f.fail("K", "the 3x3 camera matrix (also accepted: camera_matrix)")
    focal, center, skew = _camera_matrix(f, k_key, doc[k_key])
    d_key = first_key(f, ("D", "distortion_coefficients", "dist_coeffs", "distCoeffs"))
    distortion = None
    if d_key is not None:
        coeffs = f.numbers(d_key, None, "4 numbers [k1, k2, p1, p2]", flat=True)
        distortion = distortion4(f, d_key, coeffs)
    xi_key = first_key(f, ("xi", "Xi", "XI"))
    xi = None
    if xi_key is not None:
        xi = nonnegative_xi(f, xi_key, f.number(xi_key, "a number >= 0"))
    if f.has("image_width") or f.has("image_height"):
        w = f.number("image_width", "the image width in pixels")
        h = f.number("image_height", "the image height in pixels")
        file_size = f.check_size("image_width/image_height", (w, h))
        if size is not None and tuple(size) != file_size:
            raise f.fail("image_width/image_height", f"the given size {list(size)}", file_size)
        size = file_size
    elif size is None:
        raise f.fail("image_width/image_height", "the image size: pass --size W H")
    return build(
        str(path),
        model="pinhole" if xi is None else "omni",
        size=(int(size[0]), int(size[1])),
        center=center,
        focal=focal,
        xi=xi,
        distortion=distortion,
        skew=skew,
    )


def read_filestorage(path: Path, size: tuple[int, int] | None) -> Calibration:
    """OpenCV ``cv::FileStorage`` YAML/XML, read by OpenCV itself (``!!opencv-matrix`` etc.)."""
    import cv2

    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as exc:
        # OpenCV reports a truncated or malformed file as cv2.error (SystemError in some wrappers)
        cause = exc.__cause__ if isinstance(exc, SystemError) and exc.__cause__ else exc
        text = str(cause).strip().splitlines()[0] if str(cause).strip() else type(exc).__name__
        text = re.sub(r"^OpenCV\([^)]*\)\s*\S+:\d+:\s*error:\s*", "", text)
        raise CalibrationError(f"{path}: not a readable OpenCV FileStorage file: {text}") from None
    try:
        if not fs.isOpened():
            raise CalibrationError(f"{path}: OpenCV could not open it as FileStorage YAML/XML")
        doc: dict[str, Any] = {}
        root = fs.root()
        for key in root.keys() if root.isMap() else []:  # header only: no keys
            node = fs.getNode(key)
            if node.isMap():
                try:
                    mat = node.mat()
                except cv2.error:  # e.g. fewer data than rows x cols; an error only if K/D/xi
                    mat = None
                doc[key] = mat if mat is not None else "<map, not a readable opencv-matrix>"
            elif node.isSeq():
                doc[key] = [
                    node.at(i).real()
                    if node.at(i).isReal() or node.at(i).isInt()
                    else node.at(i).string()
                    for i in range(node.size())
                ]
            elif node.isInt() or node.isReal():
                doc[key] = node.real()
            elif node.isString():
                doc[key] = node.string()
    finally:
        fs.release()
    return read_k_d_xi(path, doc, size)


#: the product's models OpenCV's FileStorage layout here holds (omnidir's K, D, xi; no xi: pinhole)
OPENCV_MODELS = ("omni", "pinhole")


def format_opencv(calib: Calibration, target: str) -> tuple[str, list[str]]:
    """OpenCV ``cv::FileStorage`` YAML (XML for a ``.xml`` ``target``) of ``calib`` as
    ``cv::omnidir`` writes it: ``K`` (3x3,
    with the skew), ``D`` (1x4 k1 k2 p1 p2), ``xi`` (1x1; omitted for pinhole, which
    :func:`read_k_d_xi` reads back as pinhole), ``image_width``, ``image_height``. Written by
    OpenCV itself (doubles with 17 significant digits: exact).

    Returns
    -------
    (text, dropped)
        The file's text, and what of ``calib`` the format has no place for (mirror ring, IMU).

    Raises
    ------
    CalibrationError
        ``target``: a model other than omni or pinhole.
    """
    import cv2
    import numpy as np

    if calib.model not in OPENCV_MODELS:
        raise CalibrationError(
            f"{target}: the opencv format cannot hold the {calib.model} model (it holds "
            f"{', '.join(OPENCV_MODELS)}: cv::omnidir's K, D, xi)"
        )
    (fx, fy), (cx, cy) = calib.focal, calib.center
    K = np.array([[fx, calib.skew, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    # FileStorage's format from the name: XML for a .xml target, else YAML
    kind = ".xml" if Path(target).suffix.lower() == ".xml" else ".yaml"
    fs = cv2.FileStorage(kind, cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY)
    fs.write("image_width", int(calib.size[0]))
    fs.write("image_height", int(calib.size[1]))
    fs.write("K", K)
    fs.write("D", np.array([calib.distortion], dtype=np.float64))
    if calib.model == "omni":
        fs.write("xi", np.array([[calib.xi]], dtype=np.float64))
    text = fs.releaseAndGetString()
    parts = (("the mirror ring", calib.mirror), ("the IMU extrinsics", calib.imu))
    return text, [name for name, part in parts if part is not None]

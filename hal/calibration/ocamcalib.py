"""OCamCalib (Scaramuzza): ``calib_results.txt``, and the same fields as YAML (``ss``,
``invpol``, ``xy``, ``cde``, ``shape``). OCamCalib's centre is ``(row, column)``: it is swapped
into ``(cx, cy)``."""

from __future__ import annotations

import logging
import math
from pathlib import Path

from hal.calibration._values import Fields, ocam_polynomials
from hal.calibration.types import Calibration, MirrorRing, build
from hal.errors import CalibrationError

log = logging.getLogger(__name__)


def _ocam(
    f: Fields,
    size: tuple[int, int],
    pol: tuple[float, ...],
    inv: tuple[float, ...],
    center: tuple[float, float],
    affine: tuple[float, ...],
    mirror: MirrorRing | None,
) -> Calibration:
    """The ocam :class:`Calibration` of OCamCalib's fields (``pol`` and ``invpol`` checked)."""
    ocam_polynomials(f, pol, inv)
    return build(
        f.source,
        model="ocam",
        size=size,
        center=center,
        polynomial=pol,
        inverse_polynomial=inv,
        affine=affine,
        mirror=mirror,
    )


def _counted(f: Fields, key: str, values: tuple[float, ...]) -> tuple[float, ...]:
    """OCamCalib's ``n c0 c1 ...``: check the count and drop it."""
    if len(values) < 2 or values[0] != len(values) - 1:
        raise f.fail(key, "the coefficient count followed by that many coefficients", values)
    if not all(math.isfinite(v) for v in values):
        raise f.fail(key, "finite coefficients", values)
    return values[1:]


def read_ocam_txt(path: Path, text: str) -> Calibration:
    """OCamCalib ``calib_results.txt``: sections named by their ``#`` comment line."""
    sections = {
        "pol": "DIRECT mapping",
        "invpol": "inverse mapping",
        "center": "#center",
        "affine": "affine",
        "size": "image size",
        "roi": "ROI",
        "crop": "cropped",
    }
    values: dict[str, tuple[float, ...]] = {}
    current: str | None = None
    for number, line in enumerate(text.splitlines(), start=1):
        line = line.strip()
        if not line:
            continue
        if line.startswith("#"):
            current = next((k for k, tag in sections.items() if tag.lower() in line.lower()), None)
            continue
        if current is None or current in values:
            continue
        try:
            values[current] = tuple(float(x) for x in line.split())
        except ValueError:
            raise CalibrationError(
                f"{path}: line {number} ({current}): expected numbers, got {line[:40]!r}"
            ) from None
    f = Fields(str(path), values)
    what = {
        "pol": "the DIRECT mapping polynomial line",
        "invpol": "the inverse mapping polynomial line",
        "center": "the center line 'row column'",
        "affine": "the affine line 'c d e'",
        "size": "the image size line 'height width'",
    }
    for key, expected in what.items():
        if key not in values:
            raise f.fail(key, expected)
    pol = _counted(f, "pol", values["pol"])
    inv = _counted(f, "invpol", values["invpol"])
    row_col = f.numbers("center", 2, "2 numbers 'row column'")
    affine = f.numbers("affine", 3, "3 numbers 'c d e'")
    height_width = f.numbers("size", 2, "2 numbers 'height width'")
    size = f.check_size("size", (height_width[1], height_width[0]))
    center = (row_col[1], row_col[0])  # OCamCalib: xc is the row
    mirror = None
    if "roi" in values:  # omniunwarp's extra "ROI max min radius" line
        roi = f.numbers("roi", 2, "2 numbers 'max min' radius")
        if not 0.0 <= roi[1] < roi[0]:
            raise f.fail("roi", "0 <= min radius < max radius", list(roi))
        mirror = MirrorRing(center, (roi[1], roi[0]))
    if "crop" in values:
        log.info("%s: made on an image cropped by %s px (left, right)", path, values["crop"])
    return _ocam(f, size, pol, inv, center, affine, mirror)


def read_ocam_yaml(path: Path, doc: dict) -> Calibration:
    """OCamCalib's fields in a parsed YAML ``doc``: ``ss invpol xy cde shape``."""
    f = Fields(str(path), doc)
    pol = _counted(f, "ss", f.numbers("ss", None, "a list 'n, a0, a1, ...'"))
    inv = _counted(f, "invpol", f.numbers("invpol", None, "a list 'n, b0, b1, ...'"))
    row_col = f.numbers("xy", 2, "2 numbers [row, column] of the center")
    affine = f.numbers("cde", 3, "3 numbers [c, d, e]")
    hw = f.numbers("shape", 2, "2 numbers [height, width]")
    size = f.check_size("shape", (hw[1], hw[0]))
    return _ocam(f, size, pol, inv, (row_col[1], row_col[0]), affine, None)


def format_ocam_txt(calib: Calibration, target: str) -> tuple[str, list[str]]:
    """OCamCalib's ``calib_results.txt`` of an ocam ``calib``: its sections and comment lines
    (``pol`` and ``invpol`` with their counts, the centre as ``row column``, ``c d e``, ``height
    width``), and omniunwarp's ``ROI max min radius`` line for a mirror ring centred on the
    calibration's centre (the only ring the format holds). Floats by ``repr``: exact.

    Returns
    -------
    (text, dropped)
        The file's text, and what of ``calib`` the format has no place for (a ring elsewhere,
        the IMU).

    Raises
    ------
    CalibrationError
        ``target``: a model other than ocam.
    """
    if calib.model != "ocam":
        raise CalibrationError(
            f"{target}: the ocamcalib format cannot hold the {calib.model} model (it holds ocam)"
        )

    def row(values) -> str:
        return " ".join(repr(float(v)) for v in values)

    pol, inv = calib.polynomial, calib.inverse_polynomial
    cx, cy = calib.center
    sections = [
        (
            "#polynomial coefficients for the DIRECT mapping function (ocam_model.ss in MATLAB). "
            "These are used by cam2world",
            f"{len(pol)} {row(pol)}",
        ),
        (
            "#polynomial coefficients for the inverse mapping function (ocam_model.invpol in "
            "MATLAB). These are used by world2cam",
            f"{len(inv)} {row(inv)}",
        ),
        ('#center: "row" and "column", starting from 0 (C convention)', row((cy, cx))),
        ('#affine parameters "c", "d", "e"', row(calib.affine)),
        ('#image size: "height" and "width"', f"{calib.size[1]} {calib.size[0]}"),
    ]
    dropped = []
    ring = calib.mirror
    if ring is not None and ring.center == calib.center:
        sections.append(("#ROI max min radius", row((ring.radius[1], ring.radius[0]))))
    elif ring is not None:
        dropped.append("the mirror ring (its centre is not the calibration's)")
    if calib.imu is not None:
        dropped.append("the IMU extrinsics")
    return "".join(f"{head}\n\n{values}\n\n" for head, values in sections), dropped

"""Writing a calibration file: the product's TOML, or a Kalibr camchain, OpenCV omnidir
FileStorage YAML or OCamCalib ``calib_results.txt`` (:data:`FORMATS`), each read back equal by
:func:`~hal.calibration.load_calibration` for the models it holds (a model it cannot hold is
refused)."""

from __future__ import annotations

import os
import tempfile
from dataclasses import replace
from pathlib import Path

from hal.calibration.kalibr import format_kalibr
from hal.calibration.ocamcalib import format_ocam_txt
from hal.calibration.opencv import format_opencv
from hal.calibration.types import Calibration
from hal.errors import CalibrationError

#: the first line of a written calibration file
HEADER = "# omnihelm camera calibration (see README: calibration file format)\n"
#: the formats written, and the models each holds
FORMATS = {
    "toml": ("omni", "pinhole", "ocam", "ds", "eucm", "kb"),
    "kalibr": ("omni", "pinhole", "ds", "eucm", "kb"),
    "opencv": ("omni", "pinhole"),
    "ocamcalib": ("ocam",),
}
#: the format of an output file's suffix (.yaml is Kalibr's or OpenCV's: not guessed)
SUFFIXES = {".toml": "toml", ".txt": "ocamcalib", ".xml": "opencv"}


def format_for_path(path: str | os.PathLike[str]) -> str:
    """The format :func:`save_calibration` writes to ``path`` when none is given: by its suffix
    (:data:`SUFFIXES`), the product's TOML for any other but YAML.

    Raises
    ------
    CalibrationError
        ``.yaml``/``.yml``: Kalibr's and OpenCV's, so the format must be named.
    """
    suffix = Path(path).suffix.lower()
    if suffix in (".yaml", ".yml"):
        raise CalibrationError(
            f"{path}: a {suffix} calibration is kalibr's or opencv's: name the format "
            "(--to kalibr or --to opencv)"
        )
    return SUFFIXES.get(suffix, "toml")


def format_calibration(
    calib: Calibration, fmt: str, target: str = "calibration"
) -> tuple[str, list[str]]:
    """The text of ``calib`` in format ``fmt`` (one of :data:`FORMATS`).

    Returns
    -------
    (text, dropped)
        The text, and the parts of ``calib`` the format has no place for (e.g. ``"the mirror
        ring"`` in Kalibr's), which are not written.

    Raises
    ------
    CalibrationError
        An unknown format, or a model the format cannot hold (one line naming both).
    """
    if fmt == "toml":
        return HEADER + _relative_mask(calib, target).dumps(), []
    mirror = calib.mirror
    dropped_mask = [] if mirror is None or mirror.rig_mask is None else ["the rig mask"]
    if fmt == "kalibr":
        return format_kalibr(calib, target)  # it drops the mirror ring, and so its mask
    if fmt == "opencv":
        return format_opencv(calib, target)
    if fmt == "ocamcalib":
        text, dropped = format_ocam_txt(calib, target)
        return text, dropped + dropped_mask
    raise CalibrationError(
        f"{target}: unknown format {fmt!r}: expected one of {', '.join(FORMATS)}"
    )


def _relative_mask(calib: Calibration, target: str) -> Calibration:
    """``calib`` with its rig mask's path relative to ``target``'s folder when the mask is in
    it or below it (a calibration folder moves as a whole), else as it is."""
    mirror = calib.mirror
    if mirror is None or mirror.rig_mask is None or not os.path.isabs(mirror.rig_mask):
        return calib
    folder = Path(target).resolve().parent
    try:
        rel = Path(mirror.rig_mask).resolve().relative_to(folder)
    except ValueError:
        return calib
    return calib.with_mirror(replace(mirror, rig_mask=rel.as_posix()))


def save_calibration(
    calib: Calibration, path: str | os.PathLike[str], fmt: str | None = None
) -> list[str]:
    """Write ``calib`` in format ``fmt`` (default :func:`format_for_path`) atomically: a
    temporary file beside ``path``, then a rename.

    Returns
    -------
    list of str
        The parts of ``calib`` the format has no place for (not written; empty for TOML).

    Raises
    ------
    CalibrationError
        A model the format cannot hold, an unknown format, or a YAML path without ``fmt``.
    OSError
        The file cannot be written.
    """
    p = Path(path)
    text, dropped = format_calibration(calib, fmt or format_for_path(p), str(p))
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", dir=p.parent or ".")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.chmod(tmp, 0o644)  # mkstemp makes it 0600; a calibration is not a secret
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return dropped

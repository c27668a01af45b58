""":func:`load_calibration`: the reader of a calibration file picked from its content and
extension (the formats are in the package's docstring)."""

from __future__ import annotations

import os
import re
from pathlib import Path

from hal.calibration.kalibr import read_kalibr
from hal.calibration.ocamcalib import read_ocam_txt, read_ocam_yaml
from hal.calibration.opencv import read_filestorage, read_k_d_xi
from hal.calibration.toml import parse_toml
from hal.calibration.types import Calibration
from hal.errors import CalibrationError


def _read_yaml(
    path: Path, text: str, size: tuple[int, int] | None, camera: str | None
) -> Calibration:
    """YAML: a Kalibr camchain, OCamCalib fields, or plain K/D/Xi (by the keys it has)."""
    import yaml

    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise CalibrationError(f"{path}: not valid YAML: {problem}{where}") from None
    if not isinstance(doc, dict):
        raise CalibrationError(f"{path}: expected a YAML mapping of calibration keys")
    cams = sorted(k for k, v in doc.items() if isinstance(v, dict) and "camera_model" in v)
    if cams:
        return read_kalibr(path, doc, cams, camera)
    if "ss" in doc or "invpol" in doc:
        return read_ocam_yaml(path, doc)
    return read_k_d_xi(path, doc, size)


def load_calibration(
    path: str | os.PathLike[str],
    *,
    size: tuple[int, int] | None = None,
    camera: str | None = None,
) -> Calibration:
    """Read a calibration in any supported format (see the module docstring).

    Parameters
    ----------
    path
        The file. Format from its content (and extension for ``.toml``/``.xml``).
    size
        ``(width, height)`` for formats that do not store the image size (plain K/D/xi YAML);
        must agree with the file if it does store one.
    camera
        Kalibr camchain: which camera (``"cam0"``, default the first).

    Returns
    -------
    Calibration
        Fully checked.

    Raises
    ------
    CalibrationError
        Unreadable file, unknown format, missing key, wrong type, NaN/inf, focal <= 0, xi < 0, ...
        The message is one line naming the file and the key.
    """
    p = Path(path)
    calib = _load_any(p, size, camera)
    if calib.mirror is not None and calib.mirror.rig_mask is not None:
        try:
            calib.mirror.rig_scene(calib.size)
        except ValueError as exc:
            raise CalibrationError(f"{p}: key 'mirror.rig_mask': {exc}") from None
    try:
        calib.check_usable()
    except CalibrationError as exc:
        raise CalibrationError(str(exc).replace("calibration:", f"{p}:", 1)) from None
    if size is not None and calib.size != tuple(size):  # formats that store their own size
        raise CalibrationError(
            f"{p}: key 'size': expected the given size {list(size)}, got {list(calib.size)}"
        )
    return calib


def _load_any(p: Path, size: tuple[int, int] | None, camera: str | None) -> Calibration:
    """:func:`load_calibration` without the final size check: pick the reader, run it."""
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise CalibrationError(
            f"{p}: cannot read: {exc.strerror or exc}", errno=exc.errno
        ) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise CalibrationError(f"{p}: not a text calibration file (not UTF-8)") from None
    head = text.lstrip()[:200]
    if not head:
        raise CalibrationError(f"{p}: empty file: expected a calibration")
    suffix = p.suffix.lower()
    first_value = next(
        (ln.strip() for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")),
        "",
    )
    if suffix == ".toml" or re.match(r"\[(camera|mirror)\]", first_value):
        return Calibration.from_dict(parse_toml(text, str(p)), source=str(p))
    if head.startswith("%YAML") or head.startswith("<?xml") or "<opencv_storage>" in head:
        return read_filestorage(p, size)
    if suffix == ".xml":
        return read_filestorage(p, size)
    if re.match(r"[-+]?\.?\d", first_value):  # OCamCalib: comment lines, then bare numbers
        return read_ocam_txt(p, text)
    if suffix in (".yaml", ".yml") or re.match(r"^[A-Za-z_][\w-]*\s*:", head, re.M):
        return _read_yaml(p, text, size, camera)
    raise CalibrationError(
        f"{p}: unknown calibration format: expected the product TOML, OpenCV FileStorage "
        "YAML/XML, plain K/D/Xi YAML, a Kalibr camchain or OCamCalib calib_results.txt"
    )

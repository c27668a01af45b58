"""The rig's self-occlusion mask of one camera: the pixels where the helmet sees itself.

A catadioptric helmet camera sees its own rig on the mirror's ring: the mirror's support rod (a
radial band), cables, the helmet's visor. Those pixels carry no scene; their edges are long
"lines" at a fixed place in every frame. The mask is a file beside the calibration, named by its
``[mirror]`` table (``rig_mask = "rig-mask.png"``, a path relative to the calibration file's
folder), made by ``omnihelm calib mask`` (:mod:`pipeline.calibration.rig_mask`) from a recorded
walk.

The file: a single-channel 8-bit PNG (any lossless format OpenCV reads) of the calibration's
image size, **0 where the rig hides the scene, 255 elsewhere** (the convention of detector masks:
non-zero = usable); no other gray level. :func:`read_rig_mask` refuses anything else in one line.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from hal.image_file import decode_quietly

#: the gray level of a rig pixel and of a scene pixel in the file
RIG, SCENE = 0, 255

#: (path, mtime_ns, size) -> the checked scene mask (read once per file version)
_CACHE: dict[tuple[str, int, tuple[int, int]], np.ndarray] = {}


def read_rig_mask(path: str | os.PathLike[str], size: tuple[int, int] | None = None) -> np.ndarray:
    """The scene pixels of a rig mask file: (H, W) bool, True where the rig does not hide the
    scene (read-only; cached per file version).

    Parameters
    ----------
    path
        The mask file (module doc).
    size
        ``(width, height)`` the mask must have (the calibration's), or None.

    Raises
    ------
    ValueError
        One line naming the file: no such file, not an image, not a mask (colour, 16-bit, gray
        levels other than 0 and 255), or not of ``size``.
    """
    import cv2

    name = os.fspath(path)
    p = Path(name)
    if not p.is_file():
        raise ValueError(f"{name}: no such rig mask file")
    key = (str(p.resolve()), p.stat().st_mtime_ns, tuple(size) if size else (0, 0))
    if key in _CACHE:
        return _CACHE[key]
    data = np.fromfile(name, dtype=np.uint8)
    image = decode_quietly(data, cv2.IMREAD_UNCHANGED)
    if image is None:
        raise ValueError(f"{name}: not an image (expected a rig mask PNG: 0 = rig, 255 = scene)")
    if image.ndim != 2 or image.dtype != np.uint8:
        what = f"{image.shape[2]} channels" if image.ndim == 3 else f"{image.dtype} pixels"
        raise ValueError(
            f"{name}: not a rig mask: {what} (expected one 8-bit channel, 0 = rig, 255 = scene)"
        )
    levels = np.unique(image)
    other = levels[(levels != RIG) & (levels != SCENE)]
    if other.size:
        raise ValueError(
            f"{name}: not a rig mask: {levels.size} gray levels, e.g. {int(other[0])} "
            "(expected only 0 = rig and 255 = scene)"
        )
    h, w = image.shape
    if size is not None and (w, h) != (int(size[0]), int(size[1])):
        raise ValueError(
            f"{name}: the rig mask is {w}x{h}, the calibration is for {size[0]}x{size[1]}"
        )
    scene = np.ascontiguousarray(image == SCENE)
    scene.flags.writeable = False
    if len(_CACHE) > 8:
        _CACHE.clear()
    _CACHE[key] = scene
    return scene


def write_rig_mask(scene: np.ndarray, path: str | os.PathLike[str]) -> None:
    """Write the (H, W) bool ``scene`` mask (True = scene, False = rig) as a PNG (module doc).

    Raises
    ------
    ValueError
        Not a 2-D bool array, or a path that does not end in ``.png``.
    OSError
        The file cannot be written.
    """
    import cv2

    m = np.asarray(scene)
    if m.ndim != 2 or m.dtype != np.bool_:
        raise ValueError(f"rig mask: expected an (H, W) bool array, got {m.dtype} {m.shape}")
    name = os.fspath(path)
    if not name.lower().endswith(".png"):
        raise ValueError(f"{name}: a rig mask is written as PNG (expected a .png path)")
    ok, buf = cv2.imencode(".png", np.where(m, SCENE, RIG).astype(np.uint8))
    if not ok:  # pragma: no cover - OpenCV's PNG encoder does not fail on uint8
        raise OSError(f"{name}: PNG encoding failed")
    Path(name).write_bytes(buf.tobytes())


def mask_digest(path: str | os.PathLike[str]) -> str:
    """16 hex digits of the mask file's contents (what a calibration's fingerprint names), or
    ``"missing"`` when it cannot be read."""
    import hashlib

    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]
    except OSError:
        return "missing"


__all__ = ["RIG", "SCENE", "mask_digest", "read_rig_mask", "write_rig_mask"]

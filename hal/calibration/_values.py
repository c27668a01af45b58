"""Value checks shared by the calibration types and every reader: typed access to a file's keys,
number lists, and the one-line :class:`~hal.errors.CalibrationError` naming the source and key.

Nothing here knows :class:`~hal.calibration.types.Calibration`: the types and the readers both
build on it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from hal.errors import CalibrationError

#: the camera models of the product's format
MODELS = ("omni", "pinhole", "ocam", "ds", "eucm", "kb")
#: the models with the pinhole's focal lengths and principal point (all but ocam)
FOCAL_MODELS = ("omni", "pinhole", "ds", "eucm", "kb")
#: the models whose ``distortion`` is radial-tangential (k1 k2 p1 p2); kb's is its k1..k4
RADTAN_MODELS = ("omni", "pinhole")
#: largest |R R^T - I| entry (and |det R - 1|) accepted for an IMU rotation: 3-decimal entries
#: (0.707) pass, a scaled or sheared matrix does not
ROTATION_TOLERANCE = 1e-3

MISSING = object()


def all_finite(values: Sequence[Any]) -> bool:
    """True when every value is a finite int or float (not a bool)."""
    return all(
        isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in values
    )


def check(ok: bool, key: str, expected: str) -> None:
    """Raise ``calibration: key 'key': expected ...`` unless ``ok`` (a reader puts its source in
    place of ``calibration``: :func:`against`)."""
    if not ok:
        raise CalibrationError(f"calibration: key '{key}': expected {expected}")


def against(exc: CalibrationError, source: str) -> CalibrationError:
    """``exc`` reported against ``source`` (a file) instead of the bare ``calibration:``."""
    text = str(exc)
    if text.startswith("calibration:"):
        text = f"{source}:" + text[len("calibration:") :]
    return CalibrationError(text)


def quaternion_rotation(wxyz: Any) -> np.ndarray:
    """The (3, 3) float64 rotation of a unit quaternion ``[w, x, y, z]`` (Hamilton, active).

    Raises
    ------
    CalibrationError
        Not 4 finite numbers, or not of unit norm within :data:`ROTATION_TOLERANCE`.
    """
    q = np.array(wxyz, dtype=np.float64).reshape(-1)
    check(q.shape == (4,) and bool(np.all(np.isfinite(q))), "imu.quaternion_wxyz", "4 numbers")
    n = float(np.linalg.norm(q))
    check(abs(n - 1.0) <= ROTATION_TOLERANCE, "imu.quaternion_wxyz", f"unit norm, got {n:.4g}")
    w, x, y, z = q / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


class Fields:
    """Typed access to a file's keys; each failure names the file, the key and what was wanted."""

    def __init__(self, source: str, doc: Mapping[str, Any], prefix: str = "") -> None:
        self.source = source
        self.doc = doc
        self.prefix = prefix

    def fail(self, key: str, expected: str, value: Any = MISSING) -> CalibrationError:
        name = f"{self.prefix}{key}"
        if value is MISSING:
            return CalibrationError(f"{self.source}: missing key '{name}' ({expected})")
        shown = repr(value.ravel().tolist() if isinstance(value, np.ndarray) else value)
        shown = shown if len(shown) <= 60 else shown[:57] + "..."
        return CalibrationError(f"{self.source}: key '{name}': expected {expected}, got {shown}")

    def has(self, key: str) -> bool:
        return key in self.doc

    def raw(self, key: str, expected: str, default: Any = MISSING) -> Any:
        if key not in self.doc:
            if default is MISSING:
                raise self.fail(key, expected)
            return default
        return self.doc[key]

    def numbers(
        self, key: str, n: int | None, expected: str, default: Any = MISSING, *, flat=False
    ) -> Any:
        """A tuple of ``n`` finite numbers (any length if ``n`` is None)."""
        value = self.raw(key, expected, default)
        if value is default and default is not MISSING:
            return default
        seq = as_number_list(value, flat=flat)
        if seq is None or (n is not None and len(seq) != n):
            raise self.fail(key, expected, value)
        if not all(math.isfinite(v) for v in seq):
            raise self.fail(key, f"{expected} (finite)", value)
        return tuple(seq)

    def number(self, key: str, expected: str, default: Any = MISSING) -> Any:
        value = self.raw(key, expected, default)
        if value is default and default is not MISSING:
            return default
        if isinstance(value, list | tuple | np.ndarray) and np.size(value) == 1:
            value = np.asarray(value).ravel()[0].item()  # xi: [1.52] in plain YAML
        if not is_number(value):
            raise self.fail(key, expected, value)
        if not math.isfinite(value):
            raise self.fail(key, f"{expected} (finite)", value)
        return float(value)

    def size(self, key: str, expected: str = "[width, height] in pixels") -> tuple[int, int]:
        value = self.numbers(key, 2, expected)
        return self.check_size(key, value)

    def check_size(self, key: str, value: Sequence[float]) -> tuple[int, int]:
        if not all(v == int(v) and v > 0 for v in value):
            raise self.fail(key, "2 positive integers [width, height]", list(value))
        return (int(value[0]), int(value[1]))

    def string(self, key: str, expected: str, default: Any = MISSING) -> Any:
        value = self.raw(key, expected, default)
        if value is default and default is not MISSING:
            return default
        if not isinstance(value, str):
            raise self.fail(key, expected, value)
        return value

    def table(self, key: str, expected: str) -> Fields:
        """The sub-table ``key`` (a mapping), its keys named ``<prefix><key>.<name>``."""
        value = self.raw(key, expected)
        if not isinstance(value, Mapping):
            raise self.fail(key, expected, value)
        return Fields(self.source, value, f"{self.prefix}{key}.")


def is_number(value: Any) -> bool:
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool)


def as_number_list(value: Any, *, flat: bool = False) -> list[float] | None:
    """``value`` as a list of floats (a nested list flattened one level if ``flat``), or None."""
    if isinstance(value, np.ndarray):
        if not flat and value.ndim > 2:
            return None
        value = value.ravel().tolist()
    if not isinstance(value, list | tuple):
        return None
    if flat and any(isinstance(v, list | tuple) for v in value):
        value = [x for row in value for x in (row if isinstance(row, list | tuple) else [row])]
    if not all(is_number(v) for v in value):
        return None
    return [float(v) for v in value]


def first_key(f: Fields, names: Sequence[str]) -> str | None:
    """The first of ``names`` the file has."""
    return next((n for n in names if f.has(n)), None)


def positive_focal(f: Fields, key: str, focal: tuple[float, float]) -> tuple[float, float]:
    if min(focal) <= 0.0:
        raise f.fail(key, "focal lengths > 0", list(focal))
    return focal


def nonnegative_xi(f: Fields, key: str, xi: float) -> float:
    if xi < 0.0:
        raise f.fail(key, "xi >= 0", xi)
    return xi


def distortion4(f: Fields, key: str, values: tuple[float, ...]) -> tuple[float, ...]:
    """k1 k2 p1 p2 from 4 values, or 5 with k3 = 0 (OpenCV's pinhole layout)."""
    if len(values) == 5 and values[4] == 0.0:
        values = values[:4]
    if len(values) != 4:
        raise f.fail(key, "4 radial-tangential coefficients [k1, k2, p1, p2]", list(values))
    return values


def ring_radius(f: Fields, key: str, radius: tuple[float, float]) -> tuple[float, float]:
    """A mirror ring's ``(r_min, r_max)``, checked ``0 <= r_min < r_max``."""
    if not 0.0 <= radius[0] < radius[1]:
        raise f.fail(key, "0 <= r_min < r_max", list(radius))
    return radius


def ocam_polynomials(f: Fields, pol: tuple[float, ...], inv: tuple[float, ...]) -> None:
    """OCamCalib's ``pol`` and ``invpol``: at least 2 coefficients each, ``a0 < 0``."""
    if len(pol) < 2 or len(inv) < 2:
        raise f.fail("polynomial", "at least 2 coefficients", list(pol if len(pol) < 2 else inv))
    if pol[0] >= 0:
        raise f.fail("polynomial", "a0 < 0 (OCamCalib's convention)", pol[0])

"""Camera calibration: the product's TOML file, readers for the formats people already have.

The product's format (``calibration.toml``; keys exactly as below)::

    [camera]
    model = "omni"                 # "omni" (unified sphere) | "pinhole" | "ocam"
    size = [1280, 1024]            # width, height in pixels
    xi = 1.3217                    # omni only
    focal = [346.85, 346.78]       # fx, fy (omni, pinhole)
    center = [644.54, 520.33]      # cx, cy (column, row) in pixels
    distortion = [0.0731, 0.0754, 0.0006, -0.0010]   # k1 k2 p1 p2, optional
    skew = 0.9326                  # optional (K[0,1] of OpenCV omnidir); omitted when 0
    # ocam: polynomial = [...], inverse_polynomial = [...], affine = [c, d, e], center = [cx, cy]
    [mirror]                       # optional: the useful ring of a catadioptric image
    center = [644.5, 520.3]
    radius = [80.0, 500.0]         # r_min, r_max in pixels
    [imu]                          # optional: camera-IMU extrinsics, v_cam = R v_imu + t
    rotation = [[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]   # R, 3x3 row-major
    translation = [0.0, 0.0, 0.0]  # t, m: the IMU's origin in the camera frame
    # quaternion_wxyz = [w, x, y, z] is accepted instead of rotation (rotation is written)

Readers (:func:`load_calibration` picks one from the file's content and extension):

- the TOML above (strict: unknown keys are errors, they are usually typos);
- OpenCV ``cv::FileStorage`` YAML or XML (``%YAML:1.0`` / ``%YAML 1.2`` / ``<opencv_storage>``) with
  ``K`` (or ``camera_matrix``), ``D`` (or ``distortion_coefficients``), ``xi`` (no ``xi``: pinhole),
  and the size in ``image_width``/``image_height`` if present;
- plain YAML with ``K``, ``D``, ``Xi`` (flat lists, like ``outdoor_mei.yaml``);
- Kalibr camchain YAML (``camera_model: omni`` or ``pinhole``, ``distortion_model: radtan`` or
  ``none``, ``intrinsics: [xi, fu, fv, pu, pv]``, ``resolution: [w, h]``; ``T_cam_imu`` of a
  camchain-imucam file becomes :attr:`Calibration.imu`);
- OCamCalib ``calib_results.txt`` (and the same fields as YAML: ``ss``, ``invpol``, ``xy``,
  ``cde``, ``shape``). OCamCalib's centre is ``(row, column)``: it is swapped into ``(cx, cy)``.

A calibration made on a crop or a resized image is expressed by converting it
(:meth:`Calibration.cropped`, :meth:`Calibration.scaled`), not by extra keys.

Every failure is a :class:`~hal.errors.CalibrationError` with one line naming the file, the key and
what was expected; a calibration is either fully loaded and checked or not returned at all.
"""

from __future__ import annotations

import json
import logging
import math
import os
import re
import tempfile
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from hal.camera_model import CameraModel, OcamModel, OmniModel
from hal.errors import CalibrationError

log = logging.getLogger(__name__)

MODELS = ("omni", "pinhole", "ocam")
_MISSING = object()
#: largest image side accepted, pixels (a 100 MP sensor is 11648 x 8736; larger is a typo)
MAX_IMAGE_SIDE = 32768
#: a distortion must leave at least this share of the pixels that lift without it liftable
#: (sampled on a DISTORTION_GRID x DISTORTION_GRID grid over the image or its mirror ring)
MIN_LIFTED_SHARE = 0.5
DISTORTION_GRID = 24
#: largest |R R^T - I| entry (and |det R - 1|) accepted for an IMU rotation: 3-decimal entries
#: (0.707) pass, a scaled or sheared matrix does not
ROTATION_TOLERANCE = 1e-3
#: largest IMU-to-camera distance accepted, m (a helmet is smaller; catches mm or cm units)
MAX_IMU_OFFSET_M = 2.0


@dataclass(frozen=True, eq=False)
class ImuExtrinsics:
    """Where the IMU sits on the camera: ``v_cam = rotation @ v_imu + translation``.

    Attributes
    ----------
    rotation : numpy.ndarray
        (3, 3) float64, read-only: maps vectors of the IMU's frame into the camera's frame (its
        columns are the IMU's axes in camera coordinates). Gyro rates and specific forces turn
        with it alone: ``omega_cam = rotation @ omega_imu``.
    translation : numpy.ndarray
        (3,) float64, read-only, metres: the IMU's origin in the camera frame.

    Raises
    ------
    CalibrationError
        ``rotation`` is not a rotation (orthonormal with det +1 within
        :data:`ROTATION_TOLERANCE`), or ``translation`` is not 3 finite metres within
        :data:`MAX_IMU_OFFSET_M`.
    """

    rotation: np.ndarray
    translation: np.ndarray

    def __post_init__(self) -> None:
        try:
            R = np.array(self.rotation, dtype=np.float64)
            t = np.array(self.translation, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise CalibrationError("calibration: key 'imu': expected numbers") from None
        _check(R.shape == (3, 3) and np.all(np.isfinite(R)), "imu.rotation", "a 3x3 finite matrix")
        err = float(np.max(np.abs(R @ R.T - np.eye(3))))
        det = float(np.linalg.det(R))
        _check(
            err <= ROTATION_TOLERANCE and abs(det - 1.0) <= ROTATION_TOLERANCE,
            "imu.rotation",
            f"a rotation (orthonormal, det +1), got |R R^T - I| {err:.2g}, det {det:.4g}",
        )
        _check(t.shape == (3,) and np.all(np.isfinite(t)), "imu.translation", "3 finite numbers")
        dist = float(np.linalg.norm(t))
        _check(
            dist <= MAX_IMU_OFFSET_M,
            "imu.translation",
            f"metres, at most {MAX_IMU_OFFSET_M} m from the camera, got {dist:.3g} m",
        )
        R.setflags(write=False)
        t.setflags(write=False)
        object.__setattr__(self, "rotation", R)
        object.__setattr__(self, "translation", t)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ImuExtrinsics):
            return NotImplemented
        return bool(
            np.array_equal(self.rotation, other.rotation)
            and np.array_equal(self.translation, other.translation)
        )

    def __hash__(self) -> int:
        return hash((self.rotation.tobytes(), self.translation.tobytes()))

    @classmethod
    def from_matrix(cls, T: Any) -> ImuExtrinsics:
        """From a 4x4 ``T_cam_imu`` (``p_cam = T @ [p_imu, 1]``; Kalibr's convention), metres."""
        M = np.array(T, dtype=np.float64)
        _check(M.shape == (4, 4), "imu", "a 4x4 matrix T_cam_imu")
        _check(np.allclose(M[3], (0, 0, 0, 1)), "imu", "a 4x4 matrix with last row 0 0 0 1")
        return cls(M[:3, :3], M[:3, 3])

    @classmethod
    def from_quaternion(cls, wxyz: Any, translation: Any) -> ImuExtrinsics:
        """From a unit quaternion ``[w, x, y, z]`` of the rotation (Hamilton, active)."""
        q = np.array(wxyz, dtype=np.float64).reshape(-1)
        _check(q.shape == (4,) and np.all(np.isfinite(q)), "imu.quaternion_wxyz", "4 numbers")
        n = float(np.linalg.norm(q))
        _check(abs(n - 1.0) <= ROTATION_TOLERANCE, "imu.quaternion_wxyz", f"unit norm, got {n:.4g}")
        w, x, y, z = q / n
        R = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
            ]
        )
        return cls(R, translation)

    def matrix(self) -> np.ndarray:
        """The 4x4 float64 ``T_cam_imu``."""
        T = np.eye(4)
        T[:3, :3] = self.rotation
        T[:3, 3] = self.translation
        return T

    def inverse(self) -> tuple[np.ndarray, np.ndarray]:
        """``(R_imu_cam (3, 3), camera origin in the IMU frame (3,) m)``."""
        return self.rotation.T.copy(), -self.rotation.T @ self.translation

    def to_dict(self) -> dict[str, list]:
        """``{"rotation": 3x3 row-major nested list, "translation": [x, y, z] m}``."""
        return {"rotation": self.rotation.tolist(), "translation": self.translation.tolist()}


def imu_extrinsics_from_depthai(calibration: Any, socket: Any) -> ImuExtrinsics:
    """The IMU extrinsics of a DepthAI board's camera ``socket`` from its ``CalibrationHandler``
    (``device.readCalibration()``).

    DepthAI's ``getImuToCameraExtrinsics(socket)`` is the 4x4 transform of IMU coordinates into
    the camera's (the layout of ``getCameraExtrinsics(src, dst)``), translation in CENTIMETRES;
    an SDK without it has ``getCameraToImuExtrinsics(socket)``, the inverse.

    Raises
    ------
    CalibrationError
        The board has no IMU-camera link in its calibration (the SDK's RuntimeError), or the
        stored matrix is not a rigid transform.
    """
    try:
        if hasattr(calibration, "getImuToCameraExtrinsics"):
            M = np.array(calibration.getImuToCameraExtrinsics(socket, False), dtype=np.float64)
        else:
            M = np.linalg.inv(np.array(calibration.getCameraToImuExtrinsics(socket, False), float))
    except (RuntimeError, ValueError, np.linalg.LinAlgError) as exc:
        raise CalibrationError(f"DepthAI calibration: no IMU-to-camera extrinsics: {exc}") from None
    if M.shape != (4, 4):
        raise CalibrationError(f"DepthAI calibration: IMU extrinsics of shape {M.shape}, not 4x4")
    M[:3, 3] *= 0.01  # cm -> m
    try:
        return ImuExtrinsics.from_matrix(M)
    except CalibrationError as exc:
        text = str(exc).replace("calibration:", "DepthAI calibration:", 1)
        raise CalibrationError(text) from None


@dataclass(frozen=True)
class MirrorRing:
    """The useful ring of a catadioptric image.

    Attributes
    ----------
    center : (float, float)
        ``(cx, cy)`` of the ring in pixels.
    radius : (float, float)
        ``(r_min, r_max)`` in pixels: inside ``r_min`` the camera sees itself, outside ``r_max`` the
        mirror's support or nothing.
    """

    center: tuple[float, float]
    radius: tuple[float, float]

    def __post_init__(self) -> None:
        _check(len(self.center) == 2 and _all_finite(self.center), "mirror.center", "2 numbers")
        r = self.radius
        _check(len(r) == 2 and _all_finite(r), "mirror.radius", "2 numbers [r_min, r_max]")
        _check(0.0 <= r[0] < r[1], "mirror.radius", f"0 <= r_min < r_max, got {list(r)}")

    def to_dict(self) -> dict[str, list[float]]:
        """``{"center": [cx, cy], "radius": [r_min, r_max]}``."""
        return {"center": list(self.center), "radius": list(self.radius)}


@dataclass(frozen=True)
class Calibration:
    """Intrinsic calibration of one camera (plus the optional mirror ring).

    Attributes
    ----------
    model : str
        ``"omni"`` (unified sphere), ``"pinhole"`` (``xi = 0``) or ``"ocam"`` (Scaramuzza).
    size : (int, int)
        ``(width, height)`` in pixels.
    center : (float, float)
        ``(cx, cy)`` (column, row) in pixels.
    focal : (float, float) or None
        ``(fx, fy)`` in pixels (omni, pinhole).
    xi : float or None
        Mirror parameter (omni; always 0.0 for pinhole; None for ocam).
    distortion : (float, float, float, float) or None
        ``(k1, k2, p1, p2)`` (omni, pinhole; None is stored as zeros).
    skew : float
        ``K[0, 1]`` in pixels (omni, pinhole).
    polynomial, inverse_polynomial : tuple of float or None
        OCamCalib ``pol`` and ``invpol``, increasing powers (ocam).
    affine : (float, float, float) or None
        OCamCalib ``(c, d, e)`` (ocam).
    mirror : MirrorRing or None
        The useful ring, if known.
    imu : ImuExtrinsics or None
        Where the IMU sits on this camera (``v_cam = R v_imu + t``), if known.
    """

    model: str
    size: tuple[int, int]
    center: tuple[float, float]
    focal: tuple[float, float] | None = None
    xi: float | None = None
    distortion: tuple[float, float, float, float] | None = None
    skew: float = 0.0
    polynomial: tuple[float, ...] | None = None
    inverse_polynomial: tuple[float, ...] | None = None
    affine: tuple[float, float, float] | None = None
    mirror: MirrorRing | None = field(default=None)
    imu: ImuExtrinsics | None = None

    def __post_init__(self) -> None:
        _check(self.imu is None or isinstance(self.imu, ImuExtrinsics), "imu", "ImuExtrinsics")
        _check(self.model in MODELS, "model", f"one of {MODELS}, got {self.model!r}")
        _check(
            len(self.size) == 2 and all(isinstance(s, int) and s > 0 for s in self.size),
            "size",
            f"2 positive integers [width, height], got {self.size!r}",
        )
        _check(
            max(self.size) <= MAX_IMAGE_SIDE,
            "size",
            f"at most {MAX_IMAGE_SIDE} pixels per side, got {list(self.size)}",
        )
        _check(len(self.center) == 2 and _all_finite(self.center), "center", "2 finite numbers")
        if self.model == "ocam":
            for name in ("polynomial", "inverse_polynomial", "affine"):
                _check(getattr(self, name) is not None, name, "a value for model 'ocam'")
            try:
                self.camera_model()
            except ValueError as exc:
                raise CalibrationError(f"calibration: {exc}") from None
            return
        _check(self.focal is not None, "focal", "2 numbers [fx, fy]")
        f = self.focal
        _check(len(f) == 2 and _all_finite(f) and min(f) > 0, "focal", f"2 numbers > 0, got {f}")
        if self.model == "pinhole":
            _check(self.xi in (None, 0.0), "xi", "0 or absent for model 'pinhole'")
        else:
            xi = self.xi
            _check(xi is not None and math.isfinite(xi) and xi >= 0, "xi", f">= 0, got {xi}")
        d = self.distortion
        _check(d is None or (len(d) == 4 and _all_finite(d)), "distortion", "4 numbers")
        # one spelling per value, so equal calibrations compare equal (and print as floats)
        put = object.__setattr__
        put(self, "distortion", (0.0,) * 4 if d is None else tuple(float(k) for k in d))
        put(self, "focal", tuple(float(v) for v in f))
        put(self, "center", tuple(float(v) for v in self.center))
        put(self, "xi", 0.0 if self.model == "pinhole" else float(self.xi))
        put(self, "skew", float(self.skew))
        _check(math.isfinite(self.skew), "skew", "a finite number")

    def check_usable(self) -> None:
        """Refuse a distortion that leaves most of the image without rays (a fold close to the
        centre: ``[1e300, 1e300, 0, 0]``, or coefficients in the wrong units): with it, fewer
        than :data:`MIN_LIFTED_SHARE` of the pixels that lift without distortion (sampled over
        the image, or its mirror ring) have a ray. :func:`load_calibration` calls it (it builds
        the camera model: tens of ms, so not on every construction).

        Raises
        ------
        CalibrationError
            The distortion makes the model unusable.
        """
        if self.model == "ocam" or not any(self.distortion):
            return
        w, h = self.size
        u, v = np.meshgrid(
            np.linspace(0, w - 1, DISTORTION_GRID), np.linspace(0, h - 1, DISTORTION_GRID)
        )
        px = np.stack([u.ravel(), v.ravel()], axis=1)
        if self.mirror is not None:
            r = np.hypot(px[:, 0] - self.mirror.center[0], px[:, 1] - self.mirror.center[1])
            inside = (r >= self.mirror.radius[0]) & (r <= self.mirror.radius[1])
            px = px[inside] if inside.any() else px
        try:
            with np.errstate(all="ignore"):
                lifted = self.camera_model().lift(px, backend="numpy")
                plain = (
                    replace(self, distortion=(0.0,) * 4).camera_model().lift(px, backend="numpy")
                )
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            raise CalibrationError(
                f"calibration: key 'distortion': expected coefficients that keep the model "
                f"usable over the image; {list(self.distortion)} breaks it ({exc})"
            ) from None
        n_plain = int(np.count_nonzero(~np.isnan(plain[:, 0])))
        n = int(np.count_nonzero(~np.isnan(lifted[:, 0])))
        _check(
            n_plain == 0 or n >= MIN_LIFTED_SHARE * n_plain,
            "distortion",
            f"coefficients that keep the model usable over the image; with "
            f"{list(self.distortion)} only {100 * n / n_plain:.0f}% of the pixels sampled have a "
            "ray",
        )

    # ------------------------------------------------------------------ model
    def camera_model(self) -> CameraModel:
        """The :class:`~hal.camera_model.CameraModel` this calibration describes."""
        if self.model == "ocam":
            return OcamModel(
                self.size, self.polynomial, self.inverse_polynomial, self.center, self.affine
            )
        return OmniModel(
            self.size,
            self.xi if self.model == "omni" else 0.0,
            self.focal,
            self.center,
            self.distortion or (0.0, 0.0, 0.0, 0.0),
            self.skew,
        )

    # -------------------------------------------------------------- transforms
    def cropped(self, x0: int, y0: int, width: int, height: int) -> Calibration:
        """The calibration of ``image[y0:y0 + height, x0:x0 + width]``.

        Negative ``x0``/``y0`` (with a larger size) express the reverse: a calibration made on a
        crop, given for the full image.

        Parameters
        ----------
        x0, y0
            Column and row of the crop's top-left pixel in this calibration's image.
        width, height
            Size of the crop in pixels (> 0).
        """
        if width <= 0 or height <= 0:
            raise ValueError(f"crop size must be positive, got {width}x{height}")
        cx, cy = self.center
        mirror = None
        if self.mirror is not None:
            mx, my = self.mirror.center
            mirror = MirrorRing((mx - x0, my - y0), self.mirror.radius)
        return replace(
            self, size=(int(width), int(height)), center=(cx - x0, cy - y0), mirror=mirror
        )

    def scaled(self, factor: float) -> Calibration:
        """The calibration of this image resized by ``factor`` (e.g. 0.5 halves each side).

        Pixel centres map as ``u' = factor (u + 0.5) - 0.5``.

        Raises
        ------
        ValueError
            ``factor <= 0`` or the scaled size is not a whole number of pixels.
        """
        if not (factor > 0 and math.isfinite(factor)):
            raise ValueError(f"scale factor must be > 0, got {factor}")
        size_f = (self.size[0] * factor, self.size[1] * factor)
        size = (round(size_f[0]), round(size_f[1]))
        if max(abs(a - b) for a, b in zip(size_f, size, strict=True)) > 1e-6 or min(size) < 1:
            raise ValueError(f"scaling {self.size} by {factor} does not give whole pixels")

        def pt(p: tuple[float, float]) -> tuple[float, float]:
            return (factor * (p[0] + 0.5) - 0.5, factor * (p[1] + 0.5) - 0.5)

        mirror = None
        if self.mirror is not None:
            r0, r1 = self.mirror.radius
            mirror = MirrorRing(pt(self.mirror.center), (r0 * factor, r1 * factor))
        changes: dict[str, Any] = {"size": size, "center": pt(self.center), "mirror": mirror}
        if self.model == "ocam":
            # ray ~ (r, pol(r)) = (r'/s, pol(r'/s)) ~ (r', s pol(r'/s)): a_i' = a_i s^(1 - i)
            changes["polynomial"] = tuple(
                a * factor ** (1 - i) for i, a in enumerate(self.polynomial)
            )
            changes["inverse_polynomial"] = tuple(b * factor for b in self.inverse_polynomial)
        else:
            changes["focal"] = (self.focal[0] * factor, self.focal[1] * factor)
            changes["skew"] = self.skew * factor
        return replace(self, **changes)

    def with_mirror(self, mirror: MirrorRing | None) -> Calibration:
        """This calibration with another mirror ring."""
        return replace(self, mirror=mirror)

    def with_imu(self, imu: ImuExtrinsics | None) -> Calibration:
        """This calibration with other IMU extrinsics."""
        return replace(self, imu=imu)

    # ------------------------------------------------------------------ output
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict with the TOML's keys.

        Always has ``model``, ``size``, ``xi``, ``focal``, ``center``, ``distortion`` and
        ``mirror`` (null where the model has no such parameter; ``xi`` is 0 for pinhole);
        ``skew`` for omni/pinhole; ``polynomial``, ``inverse_polynomial``, ``affine`` for ocam;
        ``imu`` (``{"rotation", "translation"}`` or null).
        """
        ocam = self.model == "ocam"
        out: dict[str, Any] = {
            "model": self.model,
            "size": list(self.size),
            "xi": None if ocam else (self.xi if self.model == "omni" else 0.0),
            "focal": None if ocam else list(self.focal),
            "center": list(self.center),
            "distortion": None if ocam else list(self.distortion or (0.0, 0.0, 0.0, 0.0)),
        }
        if ocam:
            out["polynomial"] = list(self.polynomial)
            out["inverse_polynomial"] = list(self.inverse_polynomial)
            out["affine"] = list(self.affine)
        else:
            out["skew"] = self.skew
        out["mirror"] = None if self.mirror is None else self.mirror.to_dict()
        out["imu"] = None if self.imu is None else self.imu.to_dict()
        return out

    def to_toml_dict(self) -> dict[str, Any]:
        """The ``{"camera": {...}, "mirror": {...}, "imu": {...}}`` document
        :func:`save_calibration` writes."""
        flat = self.to_dict()
        keys = ["model", "size"]
        if self.model == "ocam":
            keys += ["center", "polynomial", "inverse_polynomial", "affine"]
        else:
            keys += (["xi"] if self.model == "omni" else []) + ["focal", "center", "distortion"]
            keys += ["skew"] if self.skew != 0.0 else []
        doc: dict[str, Any] = {"camera": {k: flat[k] for k in keys}}
        if self.mirror is not None:
            doc["mirror"] = self.mirror.to_dict()
        if self.imu is not None:
            doc["imu"] = self.imu.to_dict()
        return doc


def _all_finite(values: Sequence[Any]) -> bool:
    return all(
        isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in values
    )


def _check(ok: bool, key: str, expected: str) -> None:
    if not ok:
        raise CalibrationError(f"calibration: key '{key}': expected {expected}")


# ====================================================================== value helpers
class _Fields:
    """Typed access to a file's keys; each failure names the file, the key and what was wanted."""

    def __init__(self, source: str, doc: Mapping[str, Any], prefix: str = "") -> None:
        self.source = source
        self.doc = doc
        self.prefix = prefix

    def fail(self, key: str, expected: str, value: Any = _MISSING) -> CalibrationError:
        name = f"{self.prefix}{key}"
        if value is _MISSING:
            return CalibrationError(f"{self.source}: missing key '{name}' ({expected})")
        shown = repr(value.ravel().tolist() if isinstance(value, np.ndarray) else value)
        shown = shown if len(shown) <= 60 else shown[:57] + "..."
        return CalibrationError(f"{self.source}: key '{name}': expected {expected}, got {shown}")

    def has(self, key: str) -> bool:
        return key in self.doc

    def raw(self, key: str, expected: str, default: Any = _MISSING) -> Any:
        if key not in self.doc:
            if default is _MISSING:
                raise self.fail(key, expected)
            return default
        return self.doc[key]

    def numbers(
        self, key: str, n: int | None, expected: str, default: Any = _MISSING, *, flat=False
    ) -> Any:
        """A list of ``n`` finite numbers (any length if ``n`` is None)."""
        value = self.raw(key, expected, default)
        if value is default and default is not _MISSING:
            return default
        seq = _as_number_list(value, flat=flat)
        if seq is None or (n is not None and len(seq) != n):
            raise self.fail(key, expected, value)
        if not all(math.isfinite(v) for v in seq):
            raise self.fail(key, f"{expected} (finite)", value)
        return tuple(seq)

    def number(self, key: str, expected: str, default: Any = _MISSING) -> Any:
        value = self.raw(key, expected, default)
        if value is default and default is not _MISSING:
            return default
        if isinstance(value, list | tuple | np.ndarray) and np.size(value) == 1:
            value = np.asarray(value).ravel()[0].item()  # xi: [1.52] in plain YAML
        if not _is_number(value):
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

    def string(self, key: str, expected: str) -> str:
        value = self.raw(key, expected)
        if not isinstance(value, str):
            raise self.fail(key, expected, value)
        return value


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool)


def _as_number_list(value: Any, *, flat: bool = False) -> list[float] | None:
    if isinstance(value, np.ndarray):
        if not flat and value.ndim > 2:
            return None
        value = value.ravel().tolist()
    if not isinstance(value, list | tuple):
        return None
    if flat and any(isinstance(v, list | tuple) for v in value):
        value = [x for row in value for x in (row if isinstance(row, list | tuple) else [row])]
    if not all(_is_number(v) for v in value):
        return None
    return [float(v) for v in value]


def _positive_focal(f: _Fields, key: str, focal: tuple[float, float]) -> tuple[float, float]:
    if min(focal) <= 0.0:
        raise f.fail(key, "focal lengths > 0", list(focal))
    return focal


def _nonnegative_xi(f: _Fields, key: str, xi: float) -> float:
    if xi < 0.0:
        raise f.fail(key, "xi >= 0", xi)
    return xi


def _distortion4(f: _Fields, key: str, values: tuple[float, ...]) -> tuple[float, ...]:
    """k1 k2 p1 p2 from 4 values, or 5 with k3 = 0 (OpenCV's pinhole layout)."""
    if len(values) == 5 and values[4] == 0.0:
        values = values[:4]
    if len(values) != 4:
        raise f.fail(key, "4 radial-tangential coefficients [k1, k2, p1, p2]", list(values))
    return values


def _camera_matrix(f: _Fields, key: str, value: Any) -> tuple[tuple, tuple, float]:
    """``(focal, center, skew)`` from a 3x3 K given as 9 numbers or a 3x3 array."""
    seq = _as_number_list(value, flat=True)
    expected = "a 3x3 camera matrix [fx, s, cx, 0, fy, cy, 0, 0, 1]"
    if seq is None or len(seq) != 9:
        raise f.fail(key, expected, value)
    if not all(math.isfinite(v) for v in seq):
        raise f.fail(key, f"{expected} (finite)", seq)
    fx, s, cx, z1, fy, cy, z2, z3, one = seq
    if (z1, z2, z3) != (0.0, 0.0, 0.0) or abs(one - 1.0) > 1e-9:
        raise f.fail(key, expected, seq)
    return _positive_focal(f, key, (fx, fy)), (cx, cy), s


def _mirror(f: _Fields) -> MirrorRing:
    center = f.numbers("center", 2, "2 numbers [cx, cy]")
    radius = f.numbers("radius", 2, "2 numbers [r_min, r_max] in pixels")
    if not 0.0 <= radius[0] < radius[1]:
        raise f.fail("radius", "0 <= r_min < r_max", list(radius))
    return MirrorRing(center, radius)


def _build(source: str, **kwargs: Any) -> Calibration:
    """Construct the Calibration; any remaining inconsistency is reported against ``source``."""
    try:
        return Calibration(**kwargs)
    except CalibrationError as exc:
        raise CalibrationError(str(exc).replace("calibration:", f"{source}:", 1)) from None


# ====================================================================== readers
_CAMERA_KEYS = {
    "omni": {"model", "size", "xi", "focal", "center", "distortion", "skew"},
    "pinhole": {"model", "size", "focal", "center", "distortion", "skew"},
    "ocam": {"model", "size", "center", "polynomial", "inverse_polynomial", "affine"},
}


def _read_toml(path: Path, text: str) -> Calibration:
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CalibrationError(f"{path}: not valid TOML: {exc}") from None
    top = _Fields(str(path), doc)
    unknown = set(doc) - {"camera", "mirror", "imu"}
    if unknown:
        raise top.fail(sorted(unknown)[0], "only the tables [camera], [mirror], [imu]", "unknown")
    camera = top.raw("camera", "the [camera] table")
    if not isinstance(camera, dict):
        raise top.fail("camera", "a table [camera]", camera)
    f = _Fields(str(path), camera, "camera.")
    model = f.string("model", f"one of {MODELS}")
    if model not in MODELS:
        raise f.fail("model", f"one of {MODELS}", model)
    extra = set(camera) - _CAMERA_KEYS[model]
    if extra:
        key = sorted(extra)[0]
        raise f.fail(key, f"only the keys {sorted(_CAMERA_KEYS[model])} for model {model!r}", key)
    mirror = None
    if "mirror" in doc:
        if not isinstance(doc["mirror"], dict):
            raise top.fail("mirror", "a table [mirror]", doc["mirror"])
        mf = _Fields(str(path), doc["mirror"], "mirror.")
        extra = set(doc["mirror"]) - {"center", "radius"}
        if extra:
            raise mf.fail(sorted(extra)[0], "only the keys center, radius", "unknown")
        mirror = _mirror(mf)
    imu = _imu_table(top, doc["imu"]) if "imu" in doc else None
    size = f.size("size")
    center = f.numbers("center", 2, "2 numbers [cx, cy] in pixels")
    if model == "ocam":
        pol = f.numbers("polynomial", None, "a list of numbers (OCamCalib pol)")
        inv = f.numbers("inverse_polynomial", None, "a list of numbers (OCamCalib invpol)")
        affine = f.numbers("affine", 3, "3 numbers [c, d, e]")
        return _ocam(f, size, pol, inv, center, affine, mirror).with_imu(imu)
    focal = _positive_focal(f, "focal", f.numbers("focal", 2, "2 numbers [fx, fy] in pixels"))
    distortion = f.numbers("distortion", 4, "4 numbers [k1, k2, p1, p2]", None)
    skew = f.number("skew", "a number (pixels)", 0.0)
    xi = None
    if model == "omni":
        xi = _nonnegative_xi(f, "xi", f.number("xi", "a number >= 0"))
    return _build(
        str(path),
        model=model,
        size=size,
        center=center,
        focal=focal,
        xi=xi,
        distortion=distortion,
        skew=skew,
        mirror=mirror,
        imu=imu,
    )


_IMU_KEYS = {"rotation", "quaternion_wxyz", "translation"}


def _imu_table(top: _Fields, table: Any) -> ImuExtrinsics:
    """The ``[imu]`` table: ``rotation`` (3x3 rows) or ``quaternion_wxyz``, and ``translation``."""
    if not isinstance(table, dict):
        raise top.fail("imu", "a table [imu]", table)
    f = _Fields(top.source, table, "imu.")
    extra = set(table) - _IMU_KEYS
    if extra:
        raise f.fail(sorted(extra)[0], "only the keys rotation (or quaternion_wxyz), translation")
    if ("rotation" in table) == ("quaternion_wxyz" in table):
        raise f.fail("rotation", "either rotation (3x3 rows) or quaternion_wxyz [w, x, y, z]")
    translation = f.numbers("translation", 3, "3 numbers [x, y, z] in metres")
    try:
        if "quaternion_wxyz" in table:
            q = f.numbers("quaternion_wxyz", 4, "4 numbers [w, x, y, z]")
            return ImuExtrinsics.from_quaternion(q, translation)
        rows = table["rotation"]
        if not (
            isinstance(rows, list)
            and len(rows) == 3
            and all(_as_number_list(r) is not None and len(r) == 3 for r in rows)
        ):
            raise f.fail("rotation", "3 rows of 3 numbers [[r00, r01, r02], ...]", rows)
        return ImuExtrinsics(np.array(rows, dtype=np.float64), translation)
    except CalibrationError as exc:
        raise CalibrationError(str(exc).replace("calibration:", f"{top.source}:", 1)) from None


def _kalibr_imu(f: _Fields) -> ImuExtrinsics | None:
    """Kalibr's ``T_cam_imu`` (camchain-imucam.yaml): IMU -> this camera, metres."""
    if not f.has("T_cam_imu"):
        return None
    value = f.raw("T_cam_imu", "a 4x4 matrix")
    seq = _as_number_list(value, flat=True)
    if seq is None or len(seq) != 16:
        raise f.fail("T_cam_imu", "a 4x4 matrix (4 rows of 4 numbers)", value)
    try:
        return ImuExtrinsics.from_matrix(np.array(seq).reshape(4, 4))
    except CalibrationError as exc:
        detail = str(exc).split(": ", 1)[-1]
        raise CalibrationError(f"{f.source}: key '{f.prefix}T_cam_imu': {detail}") from None


def _ocam(
    f: _Fields,
    size: tuple[int, int],
    pol: tuple[float, ...],
    inv: tuple[float, ...],
    center: tuple[float, float],
    affine: tuple[float, ...],
    mirror: MirrorRing | None,
) -> Calibration:
    if len(pol) < 2 or len(inv) < 2:
        raise f.fail("polynomial", "at least 2 coefficients", list(pol if len(pol) < 2 else inv))
    if pol[0] >= 0:
        raise f.fail("polynomial", "a0 < 0 (OCamCalib's convention)", pol[0])
    return _build(
        f.source,
        model="ocam",
        size=size,
        center=center,
        polynomial=pol,
        inverse_polynomial=inv,
        affine=affine,
        mirror=mirror,
    )


def _counted(f: _Fields, key: str, values: tuple[float, ...]) -> tuple[float, ...]:
    """OCamCalib's ``n c0 c1 ...``: check the count and drop it."""
    if len(values) < 2 or values[0] != len(values) - 1:
        raise f.fail(key, "the coefficient count followed by that many coefficients", values)
    if not all(math.isfinite(v) for v in values):
        raise f.fail(key, "finite coefficients", values)
    return values[1:]


def _read_ocam_txt(path: Path, text: str) -> Calibration:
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
    f = _Fields(str(path), values)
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


def _read_yaml(path: Path, text: str, size: tuple[int, int] | None, camera: str | None):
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
        return _read_kalibr(path, doc, cams, camera)
    if "ss" in doc or "invpol" in doc:
        return _read_ocam_yaml(path, doc)
    return _read_k_d_xi(path, doc, size)


def _read_kalibr(path: Path, doc: dict, cams: list[str], camera: str | None) -> Calibration:
    name = camera or cams[0]
    if name not in doc or not isinstance(doc[name], dict):
        raise CalibrationError(f"{path}: no camera '{name}' (the file has {', '.join(cams)})")
    if camera is None and len(cams) > 1:
        log.info("%s: %d cameras, using %s", path, len(cams), name)
    f = _Fields(str(path), doc[name], f"{name}.")
    model = f.string("camera_model", "'omni' or 'pinhole'")
    if model not in ("omni", "pinhole"):
        raise f.fail("camera_model", "'omni' or 'pinhole' (others are not supported)", model)
    n = 5 if model == "omni" else 4
    layout = "[xi, fu, fv, pu, pv]" if model == "omni" else "[fu, fv, pu, pv]"
    intr = f.numbers("intrinsics", n, f"{n} numbers {layout}")
    xi = _nonnegative_xi(f, "intrinsics", intr[0]) if model == "omni" else None
    focal = _positive_focal(f, "intrinsics", intr[n - 4 : n - 2])
    dmodel = f.string("distortion_model", "'radtan' or 'none'") if f.has("distortion_model") else ""
    distortion = None
    if dmodel == "radtan":
        coeffs = f.numbers("distortion_coeffs", None, "4 numbers [k1, k2, p1, p2]")
        distortion = _distortion4(f, "distortion_coeffs", coeffs)
    elif dmodel not in ("", "none"):
        raise f.fail("distortion_model", "'radtan' or 'none' (others are not supported)", dmodel)
    res = f.size("resolution", "[width, height] in pixels")
    return _build(
        str(path),
        model=model,
        size=res,
        center=intr[n - 2 :],
        focal=focal,
        xi=xi,
        distortion=distortion,
        imu=_kalibr_imu(f),
    )


def _read_ocam_yaml(path: Path, doc: dict) -> Calibration:
    f = _Fields(str(path), doc)
    pol = _counted(f, "ss", f.numbers("ss", None, "a list 'n, a0, a1, ...'"))
    inv = _counted(f, "invpol", f.numbers("invpol", None, "a list 'n, b0, b1, ...'"))
    row_col = f.numbers("xy", 2, "2 numbers [row, column] of the center")
    affine = f.numbers("cde", 3, "3 numbers [c, d, e]")
    hw = f.numbers("shape", 2, "2 numbers [height, width]")
    size = f.check_size("shape", (hw[1], hw[0]))
    return _ocam(f, size, pol, inv, (row_col[1], row_col[0]), affine, None)


def _first_key(f: _Fields, names: Sequence[str]) -> str | None:
    return next((n for n in names if f.has(n)), None)


def _read_k_d_xi(path: Path, doc: Mapping[str, Any], size: tuple[int, int] | None) -> Calibration:
    """K, D, xi (OpenCV omnidir names and the plain-YAML spellings); no xi means pinhole."""
    f = _Fields(str(path), doc)
    k_key = _first_key(f, ("K", "camera_matrix", "cameraMatrix"))
    if k_key is None:
        raise f.fail("K", "the 3x3 camera matrix (also accepted: camera_matrix)")
    focal, center, skew = _camera_matrix(f, k_key, doc[k_key])
    d_key = _first_key(f, ("D", "distortion_coefficients", "dist_coeffs", "distCoeffs"))
    distortion = None
    if d_key is not None:
        coeffs = f.numbers(d_key, None, "4 numbers [k1, k2, p1, p2]", flat=True)
        distortion = _distortion4(f, d_key, coeffs)
    xi_key = _first_key(f, ("xi", "Xi", "XI"))
    xi = None
    if xi_key is not None:
        xi = _nonnegative_xi(f, xi_key, f.number(xi_key, "a number >= 0"))
    if f.has("image_width") or f.has("image_height"):
        w = f.number("image_width", "the image width in pixels")
        h = f.number("image_height", "the image height in pixels")
        file_size = f.check_size("image_width/image_height", (w, h))
        if size is not None and tuple(size) != file_size:
            raise f.fail("image_width/image_height", f"the given size {list(size)}", file_size)
        size = file_size
    elif size is None:
        raise f.fail("image_width/image_height", "the image size: pass --size W H")
    return _build(
        str(path),
        model="pinhole" if xi is None else "omni",
        size=(int(size[0]), int(size[1])),
        center=center,
        focal=focal,
        xi=xi,
        distortion=distortion,
        skew=skew,
    )


def _read_filestorage(path: Path, size: tuple[int, int] | None) -> Calibration:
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
    return _read_k_d_xi(path, doc, size)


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
        return _read_toml(p, text)
    if head.startswith("%YAML") or head.startswith("<?xml") or "<opencv_storage>" in head:
        return _read_filestorage(p, size)
    if suffix == ".xml":
        return _read_filestorage(p, size)
    if re.match(r"[-+]?\.?\d", first_value):  # OCamCalib: comment lines, then bare numbers
        return _read_ocam_txt(p, text)
    if suffix in (".yaml", ".yml") or re.match(r"^[A-Za-z_][\w-]*\s*:", head, re.M):
        return _read_yaml(p, text, size, camera)
    raise CalibrationError(
        f"{p}: unknown calibration format: expected the product TOML, OpenCV FileStorage "
        "YAML/XML, plain K/D/Xi YAML, a Kalibr camchain or OCamCalib calib_results.txt"
    )


def _toml_value(value: Any) -> str:
    """TOML text of a str, int, float or list of them (floats by ``repr``: exact round trip)."""
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(value)
    return "[" + ", ".join(_toml_value(v) for v in value) + "]"


def _format_toml(doc: Mapping[str, Mapping[str, Any]]) -> str:
    """Our two flat tables, arrays kept on one line (tomli_w would spread them over many)."""
    parts = []
    for table, items in doc.items():
        lines = [f"[{table}]"] + [f"{k} = {_toml_value(v)}" for k, v in items.items()]
        parts.append("\n".join(lines) + "\n")
    return "\n".join(parts)


def save_calibration(calib: Calibration, path: str | os.PathLike[str]) -> None:
    """Write ``calib`` in the product's TOML format (atomically: temp file then rename).

    Raises
    ------
    OSError
        The file cannot be written.
    """
    p = Path(path)
    body = _format_toml(calib.to_toml_dict())
    header = "# omnihelm camera calibration (see README: calibration file format)\n"
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", dir=p.parent or ".")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(header + body)
        os.chmod(tmp, 0o644)  # mkstemp makes it 0600; a calibration is not a secret
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


__all__ = [
    "MODELS",
    "Calibration",
    "ImuExtrinsics",
    "MirrorRing",
    "imu_extrinsics_from_depthai",
    "load_calibration",
    "save_calibration",
]

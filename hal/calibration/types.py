"""The calibration types: :class:`Calibration` (one camera's intrinsics, with its optional
:class:`MirrorRing` and :class:`ImuExtrinsics`), checked on construction.

A calibration is written and read as the product's TOML (:meth:`Calibration.dumps`,
:meth:`Calibration.loads`; :mod:`hal.calibration.toml`) and as a JSON-ready dict
(:meth:`Calibration.to_dict`, :meth:`Calibration.from_dict`, e.g. inside a place model);
:meth:`Calibration.fingerprint` names its parameters in 16 hex digits.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from hal.calibration._values import (
    MODELS,
    RADTAN_MODELS,
    ROTATION_TOLERANCE,
    Fields,
    against,
    all_finite,
    as_number_list,
    check,
    quaternion_rotation,
)
from hal.calibration.toml import format_toml, parse_toml
from hal.camera_model import (
    CameraModel,
    DoubleSphereModel,
    EucmModel,
    KannalaBrandtModel,
    OcamModel,
    OmniModel,
)
from hal.errors import CalibrationError

#: largest image side accepted, pixels (a 100 MP sensor is 11648 x 8736; larger is a typo)
MAX_IMAGE_SIDE = 32768
#: a distortion must leave at least this share of the pixels that lift without it liftable
#: (sampled on a DISTORTION_GRID x DISTORTION_GRID grid over the image or its mirror ring)
MIN_LIFTED_SHARE = 0.5
DISTORTION_GRID = 24
#: largest IMU-to-camera distance accepted, m (a helmet is smaller; catches mm or cm units)
MAX_IMU_OFFSET_M = 2.0
#: largest camera-IMU time offset accepted, s (real ones are ms; catches ms or ns units)
MAX_IMU_TIME_OFFSET_S = 1.0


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
    time_offset_s : float
        Seconds, Kalibr's ``timeshift_cam_imu`` and its sign: IMU time = camera time + offset
        (an IMU sample stamped ``t_imu`` was taken at camera time ``t_imu - time_offset_s``).

    Raises
    ------
    CalibrationError
        ``rotation`` is not a rotation (orthonormal with det +1 within
        :data:`ROTATION_TOLERANCE`), or ``translation`` is not 3 finite metres within
        :data:`MAX_IMU_OFFSET_M`.
    """

    rotation: np.ndarray
    translation: np.ndarray
    time_offset_s: float = 0.0

    def __post_init__(self) -> None:
        try:
            R = np.array(self.rotation, dtype=np.float64)
            t = np.array(self.translation, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise CalibrationError("calibration: key 'imu': expected numbers") from None
        check(R.shape == (3, 3) and np.all(np.isfinite(R)), "imu.rotation", "a 3x3 finite matrix")
        err = float(np.max(np.abs(R @ R.T - np.eye(3))))
        det = float(np.linalg.det(R))
        check(
            err <= ROTATION_TOLERANCE and abs(det - 1.0) <= ROTATION_TOLERANCE,
            "imu.rotation",
            f"a rotation (orthonormal, det +1), got |R R^T - I| {err:.2g}, det {det:.4g}",
        )
        check(t.shape == (3,) and np.all(np.isfinite(t)), "imu.translation", "3 finite numbers")
        dist = float(np.linalg.norm(t))
        check(
            dist <= MAX_IMU_OFFSET_M,
            "imu.translation",
            f"metres, at most {MAX_IMU_OFFSET_M} m from the camera, got {dist:.3g} m",
        )
        try:
            dt = float(self.time_offset_s)
        except (TypeError, ValueError):
            dt = float("nan")
        check(
            np.isfinite(dt) and abs(dt) <= MAX_IMU_TIME_OFFSET_S,
            "imu.time_offset_s",
            f"seconds within +-{MAX_IMU_TIME_OFFSET_S}, got {self.time_offset_s!r}",
        )
        R.setflags(write=False)
        t.setflags(write=False)
        object.__setattr__(self, "rotation", R)
        object.__setattr__(self, "translation", t)
        object.__setattr__(self, "time_offset_s", dt)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ImuExtrinsics):
            return NotImplemented
        return bool(
            np.array_equal(self.rotation, other.rotation)
            and np.array_equal(self.translation, other.translation)
            and self.time_offset_s == other.time_offset_s
        )

    def __hash__(self) -> int:
        return hash((self.rotation.tobytes(), self.translation.tobytes(), self.time_offset_s))

    @classmethod
    def from_matrix(cls, T: Any) -> ImuExtrinsics:
        """From a 4x4 ``T_cam_imu`` (``p_cam = T @ [p_imu, 1]``; Kalibr's convention), metres."""
        M = np.array(T, dtype=np.float64)
        check(M.shape == (4, 4), "imu", "a 4x4 matrix T_cam_imu")
        check(np.allclose(M[3], (0, 0, 0, 1)), "imu", "a 4x4 matrix with last row 0 0 0 1")
        return cls(M[:3, :3], M[:3, 3])

    @classmethod
    def from_quaternion(cls, wxyz: Any, translation: Any) -> ImuExtrinsics:
        """From a unit quaternion ``[w, x, y, z]`` of the rotation (Hamilton, active)."""
        return cls(quaternion_rotation(wxyz), translation)

    def matrix(self) -> np.ndarray:
        """The 4x4 float64 ``T_cam_imu``."""
        T = np.eye(4)
        T[:3, :3] = self.rotation
        T[:3, 3] = self.translation
        return T

    def inverse(self) -> tuple[np.ndarray, np.ndarray]:
        """``(R_imu_cam (3, 3), camera origin in the IMU frame (3,) m)``."""
        return self.rotation.T.copy(), -self.rotation.T @ self.translation

    def to_dict(self) -> dict[str, Any]:
        """``{"rotation": 3x3 row-major nested list, "translation": [x, y, z] m,
        "time_offset_s": s}`` (the offset only when it is not 0)."""
        out: dict[str, Any] = {
            "rotation": self.rotation.tolist(),
            "translation": self.translation.tolist(),
        }
        if self.time_offset_s:
            out["time_offset_s"] = self.time_offset_s
        return out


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
    rig_mask : str or None
        The rig's self-occlusion mask file (:mod:`hal.calibration.rig_mask`: 0 where the rig
        hides the scene), or None. :meth:`contains` and :meth:`mask` leave its rig pixels out.
    """

    center: tuple[float, float]
    radius: tuple[float, float]
    rig_mask: str | None = None

    def __post_init__(self) -> None:
        check(len(self.center) == 2 and all_finite(self.center), "mirror.center", "2 numbers")
        r = self.radius
        check(len(r) == 2 and all_finite(r), "mirror.radius", "2 numbers [r_min, r_max]")
        check(0.0 <= r[0] < r[1], "mirror.radius", f"0 <= r_min < r_max, got {list(r)}")
        check(
            self.rig_mask is None or (isinstance(self.rig_mask, str) and self.rig_mask != ""),
            "mirror.rig_mask",
            "the path of a rig mask file",
        )
        # one spelling per value, so equal rings compare equal (and print as floats)
        object.__setattr__(self, "center", (float(self.center[0]), float(self.center[1])))
        object.__setattr__(self, "radius", (float(r[0]), float(r[1])))

    def rig_scene(self, size: tuple[int, int] | None = None) -> np.ndarray | None:
        """(H, W) bool of :attr:`rig_mask`: True where the rig does not hide the scene; None
        without a rig mask.

        Raises
        ------
        ValueError
            The file is missing, not a mask, or not of ``size`` (``(width, height)``).
        """
        if self.rig_mask is None:
            return None
        from hal.calibration.rig_mask import read_rig_mask

        return read_rig_mask(self.rig_mask, size)

    def without_rig_mask(self) -> MirrorRing:
        """This ring without its rig mask."""
        return replace(self, rig_mask=None)

    def contains(self, u: Any, v: Any, margin: float = 0.0) -> np.ndarray:
        """Which points ``(u, v)`` (column, row; px; arrays that broadcast) lie on the ring.

        True where ``r_min + margin <= |(u, v) - center| <= r_max - margin``: ``margin`` (px,
        >= 0) keeps away from the blurred rims.

        Raises
        ------
        ValueError
            ``margin`` negative or not finite.
        """
        if not (math.isfinite(margin) and margin >= 0.0):
            raise ValueError(f"mirror ring margin: expected finite pixels >= 0, got {margin}")
        cx, cy = self.center
        lo, hi = self.radius[0] + margin, self.radius[1] - margin
        # squared radii: no square root per pixel
        du = np.asarray(u, dtype=np.float64) - cx
        dv = np.asarray(v, dtype=np.float64) - cy
        r2 = du**2 + dv**2
        inside = (r2 >= lo * lo) & (r2 <= hi * hi) if lo <= hi else np.zeros(r2.shape, bool)
        scene = self.rig_scene()
        if scene is None:
            return inside
        # the rig mask at the nearest pixel; points off the image are not the rig's
        h, w = scene.shape
        col = np.rint(np.broadcast_to(np.asarray(u, dtype=np.float64), inside.shape))
        row = np.rint(np.broadcast_to(np.asarray(v, dtype=np.float64), inside.shape))
        on = inside & (col >= 0) & (col < w) & (row >= 0) & (row < h)
        hidden = np.zeros(inside.shape, dtype=bool)
        hidden[on] = ~scene[row[on].astype(np.intp), col[on].astype(np.intp)]
        return inside & ~hidden

    def mask(self, shape: tuple[int, int], margin: float = 0.0) -> np.ndarray:
        """The ring's valid pixels: the one definition of the mirror mask.

        Parameters
        ----------
        shape
            ``(height, width)`` of the image, pixels.
        margin
            Pixels (>= 0) kept away from both rims (see :meth:`contains`).

        Returns
        -------
        (H, W) bool, C-contiguous
            :meth:`contains` of every pixel centre (integer column and row).

        Raises
        ------
        ValueError
            A negative size or margin.
        """
        h, w = int(shape[0]), int(shape[1])
        if h < 0 or w < 0:
            raise ValueError(f"mirror ring mask: expected a (height, width) >= 0, got {shape}")
        if self.rig_mask is not None:
            self.rig_scene((w, h))  # a mask of another size is refused, not sampled
        v, u = np.ogrid[0:h, 0:w]
        return np.ascontiguousarray(self.contains(u, v, margin))

    def to_dict(self) -> dict[str, Any]:
        """``{"center": [cx, cy], "radius": [r_min, r_max]}``, and ``"rig_mask": path`` when it
        has one (so rings without one keep their dicts and fingerprints)."""
        out: dict[str, Any] = {"center": list(self.center), "radius": list(self.radius)}
        if self.rig_mask is not None:
            out["rig_mask"] = self.rig_mask
        return out


@dataclass(frozen=True)
class Calibration:
    """Intrinsic calibration of one camera (plus the optional mirror ring and IMU extrinsics).

    Checked on construction; as text :meth:`dumps` / :meth:`loads` (the product's TOML), as data
    :meth:`to_dict` / :meth:`from_dict`, named by :meth:`fingerprint`.

    Attributes
    ----------
    model : str
        ``"omni"`` (unified sphere), ``"pinhole"`` (``xi = 0``), ``"ocam"`` (Scaramuzza),
        ``"ds"`` (double sphere), ``"eucm"`` (extended unified) or ``"kb"`` (Kannala-Brandt,
        Kalibr's ``pinhole-equi``, OpenCV's fisheye).
    size : (int, int)
        ``(width, height)`` in pixels.
    center : (float, float)
        ``(cx, cy)`` (column, row) in pixels.
    focal : (float, float) or None
        ``(fx, fy)`` in pixels (every model but ocam).
    xi : float or None
        Mirror parameter (omni, >= 0; always 0.0 for pinhole), the double sphere's ``xi`` (ds,
        any sign); None for the others.
    distortion : (float, float, float, float) or None
        ``(k1, k2, p1, p2)`` (omni, pinhole; None is stored as zeros), ``(k1, k2, k3, k4)`` (kb;
        None is stored as zeros); None for ocam, ds, eucm.
    skew : float
        ``K[0, 1]`` in pixels (omni, pinhole; 0 for the others).
    polynomial, inverse_polynomial : tuple of float or None
        OCamCalib ``pol`` and ``invpol``, increasing powers (ocam).
    affine : (float, float, float) or None
        OCamCalib ``(c, d, e)`` (ocam).
    mirror : MirrorRing or None
        The useful ring, if known.
    imu : ImuExtrinsics or None
        Where the IMU sits on this camera (``v_cam = R v_imu + t``), if known.
    alpha : float or None
        ``alpha`` in ``[0, 1)`` of ds and eucm; None for the others.
    beta : float or None
        ``beta > 0`` of eucm; None for the others.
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
    alpha: float | None = None
    beta: float | None = None

    def __post_init__(self) -> None:
        check(self.imu is None or isinstance(self.imu, ImuExtrinsics), "imu", "ImuExtrinsics")
        check(self.model in MODELS, "model", f"one of {MODELS}, got {self.model!r}")
        check(
            len(self.size) == 2 and all(isinstance(s, int) and s > 0 for s in self.size),
            "size",
            f"2 positive integers [width, height], got {self.size!r}",
        )
        check(
            max(self.size) <= MAX_IMAGE_SIDE,
            "size",
            f"at most {MAX_IMAGE_SIDE} pixels per side, got {list(self.size)}",
        )
        check(len(self.center) == 2 and all_finite(self.center), "center", "2 finite numbers")
        if self.model == "ocam":
            for name in ("polynomial", "inverse_polynomial", "affine"):
                check(getattr(self, name) is not None, name, "a value for model 'ocam'")
            try:
                self.camera_model()
            except ValueError as exc:
                raise CalibrationError(f"calibration: {exc}") from None
            return
        check(self.focal is not None, "focal", "2 numbers [fx, fy]")
        f = self.focal
        check(len(f) == 2 and all_finite(f) and min(f) > 0, "focal", f"2 numbers > 0, got {f}")
        model = self.model
        if model == "pinhole":
            check(self.xi in (None, 0.0), "xi", "0 or absent for model 'pinhole'")
        elif model == "omni":
            xi = self.xi
            check(xi is not None and math.isfinite(xi) and xi >= 0, "xi", f">= 0, got {xi}")
        elif model == "ds":
            xi = self.xi
            check(xi is not None and math.isfinite(xi), "xi", f"a finite number, got {xi}")
        else:
            check(self.xi is None, "xi", f"absent for model {model!r}")
        alpha, beta = self.alpha, self.beta
        if model in ("ds", "eucm"):
            check(
                alpha is not None and math.isfinite(alpha) and 0.0 <= alpha < 1.0,
                "alpha",
                f"a number in [0, 1) for model {model!r}, got {alpha}",
            )
        else:
            check(alpha is None, "alpha", f"absent for model {model!r}")
        if model == "eucm":
            check(
                beta is not None and math.isfinite(beta) and beta > 0.0,
                "beta",
                f"a number > 0 for model 'eucm', got {beta}",
            )
        else:
            check(beta is None, "beta", f"absent for model {model!r}")
        d = self.distortion
        if model in ("ds", "eucm"):
            check(d is None, "distortion", f"absent for model {model!r} (it has none)")
        else:
            layout = "[k1, k2, k3, k4]" if model == "kb" else "[k1, k2, p1, p2]"
            check(d is None or (len(d) == 4 and all_finite(d)), "distortion", f"4 numbers {layout}")
        check(math.isfinite(self.skew), "skew", "a finite number")
        if model not in RADTAN_MODELS:
            check(self.skew == 0.0, "skew", f"0 for model {model!r} (it has no skew)")
        # one spelling per value, so equal calibrations compare equal (and print as floats)
        put = object.__setattr__
        if model not in ("ds", "eucm"):
            put(self, "distortion", (0.0,) * 4 if d is None else tuple(float(k) for k in d))
        put(self, "focal", tuple(float(v) for v in f))
        put(self, "center", tuple(float(v) for v in self.center))
        if model in ("omni", "pinhole", "ds"):
            put(self, "xi", 0.0 if model == "pinhole" else float(self.xi))
        put(self, "skew", float(self.skew))
        if alpha is not None:
            put(self, "alpha", float(alpha))
        if beta is not None:
            put(self, "beta", float(beta))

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
        if self.model not in (*RADTAN_MODELS, "kb") or not any(self.distortion):
            return
        w, h = self.size
        u, v = np.meshgrid(
            np.linspace(0, w - 1, DISTORTION_GRID), np.linspace(0, h - 1, DISTORTION_GRID)
        )
        px = np.stack([u.ravel(), v.ravel()], axis=1)
        if self.mirror is not None:
            inside = self.mirror.contains(px[:, 0], px[:, 1])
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
        share = 100 * n / n_plain if n_plain else 100.0  # the message is built before the check
        check(
            n_plain == 0 or n >= MIN_LIFTED_SHARE * n_plain,
            "distortion",
            f"coefficients that keep the model usable over the image; with "
            f"{list(self.distortion)} only {share:.0f}% of the pixels sampled have a ray",
        )

    # ------------------------------------------------------------------ model
    def camera_model(self) -> CameraModel:
        """The :class:`~hal.camera_model.CameraModel` this calibration describes."""
        if self.model == "ocam":
            return OcamModel(
                self.size, self.polynomial, self.inverse_polynomial, self.center, self.affine
            )
        if self.model == "ds":
            return DoubleSphereModel(self.size, self.xi, self.alpha, self.focal, self.center)
        if self.model == "eucm":
            return EucmModel(self.size, self.alpha, self.beta, self.focal, self.center)
        if self.model == "kb":
            return KannalaBrandtModel(self.size, self.focal, self.center, self.distortion)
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
        ``alpha`` for ds and eucm, ``beta`` for eucm (absent for the others, so the older
        models' dicts and fingerprints are unchanged); ``imu`` (``{"rotation", "translation"}``
        or null).
        """
        model = self.model
        ocam = model == "ocam"
        out: dict[str, Any] = {
            "model": model,
            "size": list(self.size),
            "xi": self.xi if model in ("omni", "ds") else (0.0 if model == "pinhole" else None),
            "focal": None if ocam else list(self.focal),
            "center": list(self.center),
            "distortion": None if self.distortion is None else list(self.distortion),
        }
        if ocam:
            out["polynomial"] = list(self.polynomial)
            out["inverse_polynomial"] = list(self.inverse_polynomial)
            out["affine"] = list(self.affine)
        elif model in RADTAN_MODELS:
            out["skew"] = self.skew
        if self.alpha is not None:
            out["alpha"] = self.alpha
        if self.beta is not None:
            out["beta"] = self.beta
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
        elif self.model == "ds":
            keys += ["xi", "alpha", "focal", "center"]
        elif self.model == "eucm":
            keys += ["alpha", "beta", "focal", "center"]
        elif self.model == "kb":
            keys += ["focal", "center", "distortion"]
        else:
            keys += (["xi"] if self.model == "omni" else []) + ["focal", "center", "distortion"]
            keys += ["skew"] if self.skew != 0.0 else []
        doc: dict[str, Any] = {"camera": {k: flat[k] for k in keys}}
        if self.mirror is not None:
            doc["mirror"] = self.mirror.to_dict()
        if self.imu is not None:
            doc["imu"] = self.imu.to_dict()
        return doc

    def dumps(self) -> str:
        """The product's TOML text of this calibration (:meth:`loads` reads it back equal)."""
        return format_toml(self.to_toml_dict())

    def fingerprint(self) -> str:
        """16 hex digits naming every parameter (SHA-256 of :meth:`to_dict` as sorted JSON):
        equal calibrations have the same, any changed parameter another."""
        doc = self.to_dict()
        if self.mirror is not None and self.mirror.rig_mask is not None:
            from hal.calibration.rig_mask import mask_digest

            # the mask's contents, not where the file is
            doc["mirror"]["rig_mask"] = mask_digest(self.mirror.rig_mask)
        text = json.dumps(doc, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    # ------------------------------------------------------------------- input
    @classmethod
    def loads(cls, text: str, *, source: str = "calibration") -> Calibration:
        """The calibration of the product's TOML ``text`` (the format of the package docstring),
        checked as :func:`~hal.calibration.load_calibration` checks a file (:meth:`check_usable`).

        Parameters
        ----------
        text
            TOML text, e.g. of :meth:`dumps`.
        source
            What messages name (the file's path).

        Raises
        ------
        CalibrationError
            Not TOML, an unknown table or key, a missing or wrong value: one line naming
            ``source`` and the key.
        """
        calib = cls.from_dict(parse_toml(text, source), source=source)
        try:
            calib.check_usable()
        except CalibrationError as exc:
            raise against(exc, source) from None
        return calib

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any], *, source: str = "calibration") -> Calibration:
        """The inverse of :meth:`to_dict` (also what a place model stores).

        ``model``, ``size`` and ``center`` are required, and the model's parameters (``focal``
        and, for omni and ds, ``xi``; ``alpha`` for ds and eucm, ``beta`` for eucm;
        ``polynomial``, ``inverse_polynomial``, ``affine`` for ocam); ``distortion``, ``skew``,
        ``mirror`` and ``imu`` may be absent or null.

        Raises
        ------
        CalibrationError
            A missing key or a wrong value: one line naming ``source`` and the key.
        """
        if not isinstance(doc, Mapping):
            raise CalibrationError(
                f"{source}: expected a mapping of calibration keys, got {type(doc).__name__}"
            )
        f = Fields(source, doc)
        model = f.string("model", f"one of {MODELS}")
        if model not in MODELS:
            raise f.fail("model", f"one of {MODELS}", model)
        kwargs: dict[str, Any] = {
            "model": model,
            "size": f.size("size"),
            "center": f.numbers("center", 2, "2 numbers [cx, cy] in pixels"),
        }
        if model == "ocam":
            for key in ("polynomial", "inverse_polynomial"):
                kwargs[key] = f.numbers(key, None, "a list of numbers")
            kwargs["affine"] = f.numbers("affine", 3, "3 numbers [c, d, e]")
        else:
            kwargs["focal"] = f.numbers("focal", 2, "2 numbers [fx, fy] in pixels")
            xi = doc.get("xi")
            kwargs["xi"] = None if xi is None else f.number("xi", "a number")
            if doc.get("distortion") is not None:
                layout = "[k1, k2, k3, k4]" if model == "kb" else "[k1, k2, p1, p2]"
                kwargs["distortion"] = f.numbers("distortion", 4, f"4 numbers {layout}")
            kwargs["skew"] = f.number("skew", "a number (pixels)", 0.0)
            for key in ("alpha", "beta"):
                if doc.get(key) is not None:
                    kwargs[key] = f.number(key, "a number")
        try:
            if doc.get("mirror") is not None:
                mf = f.table("mirror", "a mapping {center, radius}")
                kwargs["mirror"] = MirrorRing(
                    mf.numbers("center", 2, "2 numbers [cx, cy]"),
                    mf.numbers("radius", 2, "2 numbers [r_min, r_max] in pixels"),
                    mf.string("rig_mask", "the path of a rig mask file", None),
                )
            if doc.get("imu") is not None:
                imf = f.table("imu", "a mapping {rotation, translation}")
                rows = imf.raw("rotation", "3 rows of 3 numbers")
                if not (
                    isinstance(rows, list | tuple | np.ndarray)
                    and len(rows) == 3
                    and all(as_number_list(r) is not None and len(r) == 3 for r in rows)
                ):
                    raise imf.fail("rotation", "3 rows of 3 numbers", rows)
                kwargs["imu"] = ImuExtrinsics(
                    np.array([as_number_list(r) for r in rows]),
                    imf.numbers("translation", 3, "3 numbers [x, y, z] in metres"),
                    imf.number("time_offset_s", "a number (seconds)", 0.0),
                )
            return cls(**kwargs)
        except CalibrationError as exc:
            raise against(exc, source) from None


def build(source: str, **kwargs: Any) -> Calibration:
    """A :class:`Calibration` of ``kwargs``; any inconsistency is reported against ``source``."""
    try:
        return Calibration(**kwargs)
    except CalibrationError as exc:
        raise against(exc, source) from None

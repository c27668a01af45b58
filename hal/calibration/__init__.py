"""Camera calibration: the product's TOML file, readers for the formats people already have.

The product's format (``calibration.toml``; keys exactly as below)::

    [camera]
    model = "omni"                 # omni (unified sphere) | pinhole | ocam | ds | eucm | kb
    size = [1280, 1024]            # width, height in pixels
    xi = 1.3217                    # omni only
    focal = [346.85, 346.78]       # fx, fy (omni, pinhole)
    center = [644.54, 520.33]      # cx, cy (column, row) in pixels
    distortion = [0.0731, 0.0754, 0.0006, -0.0010]   # k1 k2 p1 p2, optional
    skew = 0.9326                  # optional (K[0,1] of OpenCV omnidir); omitted when 0
    # ocam: polynomial = [...], inverse_polynomial = [...], affine = [c, d, e], center = [cx, cy]
    # ds (double sphere): xi, alpha, focal, center; eucm: alpha, beta, focal, center;
    # kb (Kannala-Brandt): focal, center, distortion = [k1, k2, k3, k4]
    [mirror]                       # optional: the useful ring of a catadioptric image
    center = [644.5, 520.3]
    radius = [80.0, 500.0]         # r_min, r_max in pixels
    [imu]                          # optional: camera-IMU extrinsics, v_cam = R v_imu + t
    rotation = [[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]   # R, 3x3 row-major
    translation = [0.0, 0.0, 0.0]  # t, m: the IMU's origin in the camera frame
    time_offset_s = 0.0            # optional: IMU time = camera time + offset (Kalibr's sign)
    # quaternion_wxyz = [w, x, y, z] is accepted instead of rotation (rotation is written)

Readers (:func:`load_calibration` picks one from the file's content and extension), one module
each:

- the TOML above (strict: unknown keys are errors, they are usually typos; :mod:`.toml`,
  :meth:`Calibration.loads`);
- OpenCV ``cv::FileStorage`` YAML or XML (``%YAML:1.0`` / ``%YAML 1.2`` / ``<opencv_storage>``) with
  ``K`` (or ``camera_matrix``), ``D`` (or ``distortion_coefficients``), ``xi`` (no ``xi``: pinhole),
  and the size in ``image_width``/``image_height`` if present; plain YAML with ``K``, ``D``,
  ``Xi`` (flat lists, like ``outdoor_mei.yaml``) (:mod:`.opencv`);
- Kalibr camchain YAML (``camera_model`` omni, pinhole, ds or eucm, ``distortion_model`` radtan,
  equidistant (pinhole: Kannala-Brandt, ``kb``) or none, ``intrinsics``, ``resolution: [w, h]``;
  ``T_cam_imu`` and ``timeshift_cam_imu`` of a camchain-imucam file become
  :attr:`Calibration.imu`; :mod:`.kalibr`);
- OCamCalib ``calib_results.txt`` (and the same fields as YAML: ``ss``, ``invpol``, ``xy``,
  ``cde``, ``shape``). OCamCalib's centre is ``(row, column)``: it is swapped into ``(cx, cy)``
  (:mod:`.ocamcalib`);
- a DepthAI board's stored camera-IMU extrinsics (:func:`imu_extrinsics_from_depthai`,
  :mod:`.depthai`).

:func:`save_calibration` (:mod:`.writer`) writes the TOML, or a Kalibr camchain, OpenCV omnidir
FileStorage YAML or OCamCalib ``calib_results.txt`` (``format=``, :data:`FORMATS`; each read back
equal); the types are in :mod:`.types`.

A calibration made on a crop or a resized image is expressed by converting it
(:meth:`Calibration.cropped`, :meth:`Calibration.scaled`), not by extra keys.

Every failure is a :class:`~hal.errors.CalibrationError` with one line naming the file, the key and
what was expected; a calibration is either fully loaded and checked or not returned at all.
"""

from hal.calibration._values import MODELS
from hal.calibration.depthai import imu_extrinsics_from_depthai
from hal.calibration.load import load_calibration
from hal.calibration.types import Calibration, ImuExtrinsics, MirrorRing
from hal.calibration.writer import FORMATS, format_for_path, save_calibration

__all__ = [
    "FORMATS",
    "MODELS",
    "Calibration",
    "ImuExtrinsics",
    "MirrorRing",
    "imu_extrinsics_from_depthai",
    "format_for_path",
    "load_calibration",
    "save_calibration",
]

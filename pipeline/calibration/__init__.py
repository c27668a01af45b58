"""Calibrating a helmet with its own software: the camera from checkerboard images
(``omnihelm calib camera``), the camera-IMU rotation and time offset from a head turn
(``omnihelm calib imu``).

- :mod:`.board`: the board's points and its corners found in an image (OpenCV's detectors,
  inside the mirror ring's mask); a failure is a :class:`~.board.Detection` with its reason.
- :mod:`.mei_init`: the initial unified-model estimate of Mei and Rives (2007): xi = 1, the
  centre from the mirror ring, the generalised focal from line images (the board's rows and
  columns), the board poses by a homography on the lifted points.
- :mod:`.scaramuzza`: Scaramuzza's linear estimate of the OCam polynomial model.
- :mod:`.refine`: robust nonlinear refinement of the intrinsics and all board poses with
  analytic sparse Jacobians, and the parameters' standard deviations.
- :mod:`.camera`: the whole chain, :func:`~.camera.calibrate_camera`; :mod:`.result` what it
  found (:class:`~.result.CameraCalibration`).
- :mod:`.imu`: the camera's rotation rate from vision against the gyro's: the time offset by
  cross-correlation, the rotation by a closed-form alignment, then a joint refinement.
"""

"""Camera calibration from checkerboard images (``omnihelm calib camera``).

- :mod:`.board`: the board's points and its corners found in an image (OpenCV's detectors,
  inside the mirror ring's mask); a failure is a :class:`~.board.Detection` with its reason.
- :mod:`.mei_init`: the initial unified-model estimate of Mei and Rives (2007): xi = 1, the
  centre from the mirror ring, the generalised focal from line images (the board's rows and
  columns), the board poses by a homography on the lifted points.
- :mod:`.scaramuzza`: Scaramuzza's linear estimate of the OCam polynomial model.
- :mod:`.refine`: robust nonlinear refinement of the intrinsics and all board poses with
  analytic sparse Jacobians, and the parameters' standard deviations.
- :mod:`.camera`: the whole chain, :func:`~.camera.calibrate_camera`.
"""

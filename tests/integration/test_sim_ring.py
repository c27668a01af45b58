"""The mirror ring estimated from simulated frames alone agrees with the simulator's calibration.

This ties the simulator (sim) to the ring estimator (hal.mirror_ring) that users run on real
images: a simulated frame must carry the same cues that the real catadioptric images have (the
mirror's soft rim at r_max over the dark, uneven camera housing and its bevel, the rig's
support rod crossing the ring, the camera's own dark reflection inside r_min).
"""

from __future__ import annotations

import numpy as np

from hal.mirror_ring import estimate_mirror_ring
from sim.session import SimOptions, SimSession


def test_ring_of_simulated_frames_matches_their_calibration():
    session = SimSession(SimOptions(building=1, frames=300))
    view = session.view()
    truth = view.calibration.mirror
    r_min_errors = []
    for k in range(0, 300, 50):  # rooms, corridors, a door, outdoors
        ring = estimate_mirror_ring(view.render(k, noise=8.0, lines=False).image)
        assert np.hypot(*np.subtract(ring.center, truth.center)) < 1.0, k
        assert abs(ring.radius[1] - truth.radius[1]) < 1.0, k
        r_min_errors.append(abs(ring.radius[0] - truth.radius[0]))
    # A dark floor right at the reflection's edge can merge with it (frame 0 of this walk: r_min
    # 14 px too large), as it can on a real camera; most frames must give the reflection itself.
    assert np.median(r_min_errors) < 2.0, r_min_errors
    assert sum(e < 2.0 for e in r_min_errors) >= len(r_min_errors) - 1, r_min_errors


def test_ring_of_the_parabolic_mirror_at_1280x1024_and_cut():
    """The simulator's mirror is parabolic (xi = 1; the real outdoor one is hyperbolic, Mei xi
    1.52): at 1280x1024, and cut by the frame at 0.7 r_max below the centre (issue 17 item 6).
    Measured: centre 0.02-0.28 px off, score 0.69 (0.77 cut)."""
    from hal.mirror_ring import RingSettings

    session = SimSession(SimOptions(building=1, frames=300))
    view = session.view(size=(1280, 1024))
    truth = view.calibration.mirror
    for k in (50, 150):
        image = view.render(k, noise=8.0, lines=False).image
        cut = np.ascontiguousarray(image[: int(truth.center[1] + 0.7 * truth.radius[1])])
        for img in (image, cut):
            ring = estimate_mirror_ring(img)
            assert np.hypot(*np.subtract(ring.center, truth.center)) < 1.0, k
            assert abs(ring.radius[1] - truth.radius[1]) < 1.5, k
            assert ring.confidence >= RingSettings().min_confidence

"""The same simulated scene at 640x480 and 1280x1024 gives the same lines and place labels.

The finer frame is analysed at the working pixel angle (``[lines] working_pixel_deg``: 1280x1024
reduced by 2, :meth:`pipeline.lines.BearingTable.working`); the geometric settings are angles
(:class:`pipeline.lines.LineConfig`) turned into each camera's pixels, the smallest line an
a-contrario count of support pixels; the comparison is
:mod:`pipeline.eval.scale`'s (its figures on more frames: ``python -m tools.scale_invariance``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.eval.scale import analyse, match_lines, place_labels
from pipeline.lines import BearingTable, LineConfig
from pipeline.place import PlaceConfig

SMALL, LARGE = (640, 480), (1280, 1024)
#: building 1's route: a room (frame 0, where the layout is a closed box) and corridors
FRAMES = (0, 90, 150, 210)


@pytest.fixture(scope="module")
def scene():
    from sim.session import SimOptions, SimSession

    session = SimSession(SimOptions(building=1, walk="route", frames=300))
    views = {s: session.view("omni", s, 0) for s in (SMALL, LARGE)}
    place = PlaceConfig()
    frames = {s: [analyse(v, k, place) for k in FRAMES] for s, v in views.items()}
    return session, views, frames


def _arc_ratios(small, large):
    ratios, lengths = [], []
    for a, b in zip(small, large, strict=True):
        for i, j in match_lines(a, b):
            ratios.append(b.arcs[j] / a.arcs[i])
            lengths.append(math.degrees(a.arcs[i]))
    return np.array(ratios), np.array(lengths)


def test_the_same_lines_at_both_sizes(scene):
    """The lines the coarser frame can hold (at least its smallest line's angle) are found at
    both sizes, about as many (the finer frame is reduced to the working pixel angle: 499 and
    499 here, 2.4x as many at its own pixels), and each matched line keeps its angular length
    (the long ones within 3.0 %, median: the issue's 5 %; 5.3 % at the finer frame's own
    pixels)."""
    _, views, frames = scene
    small = [f.lines for f in frames[SMALL]]
    large = [f.lines for f in frames[LARGE]]
    table = BearingTable.from_calibration(views[SMALL].calibration)
    shortest = math.radians(LineConfig().min_pixels(table.n_valid) * table.pixel_deg)
    n_small = sum(int((ls.arcs >= shortest).sum()) for ls in small)
    n_large = sum(int((ls.arcs >= shortest).sum()) for ls in large)
    # analysed at the same working pixel angle, the finer frame holds about the same lines
    assert 0.9 * n_small <= n_large <= 1.3 * n_small
    ratios, lengths = _arc_ratios(small, large)
    assert len(ratios) > 0.3 * n_small
    # no bias, and a long line's length within 5 % (median); a short line's ends are a pixel
    # or two off at either size (10-20 % of a 7-deg line: 10 % median over all matched lines)
    assert np.median(ratios) == pytest.approx(1.0, abs=0.03)
    assert np.median(np.abs(ratios - 1.0)) < 0.15
    long = lengths >= 20.0
    assert long.sum() >= 20
    # the target, 5 %: 3.0 % here (5.3 % with the finer frame at its own pixels)
    assert np.median(np.abs(ratios[long] - 1.0)) < 0.05


def test_the_same_place_label_at_both_sizes(scene):
    """A LIS model made at each size from the same frames labels held-out frames alike (1-NN on
    20 frames: a frame between two places may go either way at one size, so 3 of 4)."""
    session, views, _ = scene
    train = [int(k) for k in np.linspace(0, session.walk.n_frames - 1, 20)]
    test = [k + 7 for k in FRAMES]
    small = place_labels(views[SMALL], train, test, PlaceConfig())
    large = place_labels(views[LARGE], train, test, PlaceConfig())
    assert sum(a == b for a, b in zip(small, large, strict=True)) >= 3

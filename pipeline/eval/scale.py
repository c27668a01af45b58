"""The same scene at two image sizes: the same lines, place label and layout? (issue 17 item 5)

Used by ``python -m tools.scale_invariance`` (the simulator's route through the helmet's
calibration at each size, :func:`compare`) and ``omnihelm eval real`` (the real rooms through
helmet-640 and helmet-1280, :func:`pipeline.eval.real.run`). Compared, for every size against the
first:

- **lines**: each line of the first size is matched to the line of the other size whose plane
  normal is within ``normal_deg`` (1 deg) and whose points pass within ``overlap_deg`` (1 deg)
  of its middle point (:func:`match_lines`; each line of the other size matched at most once,
  the longest first); the figures (:func:`arc_figures`) are the median of
  ``|arc_other / arc_first - 1|`` over the matched lines (the angular length,
  :attr:`pipeline.lines.LineSet.arcs`), for all of them and for those of at least
  :data:`LONG_DEG` (a short line's ends, a pixel or two off at either size, are 10-20 % of a
  7-deg line), and the median ratio itself (a bias); target (issue 17): within 5 %, median;
- **layout**: the width and length (the floor polygon's extent along its two axes,
  :func:`extent`) of the other size against the first's, the larger of the two relative
  differences (:func:`extent_rel`); target: within 5 %;
- **place**: the labels of the same frames by a LIS model made at each size, alike.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from pipeline.geometry import floor_size
from pipeline.layout import Layout, recover_layout
from pipeline.lines import BearingTable, LineSet, extract_lines
from pipeline.place import PlaceConfig, PlaceModel, nearest
from pipeline.vanishing import classify_lines

#: the first size is the reference
SIZES = ((640, 480), (1280, 1024))
#: frames of building 1's 300-frame route compared (rooms, corridors and doors)
FRAMES = (0, 45, 90, 150, 210, 270)
#: a line at least this long (deg) is "long" in :func:`arc_figures`
LONG_DEG = 20.0
#: the issue's bound on the lines' angular length and on the layout's extent (relative)
TARGET_REL = 0.05


@dataclass(frozen=True)
class Frame:
    """One frame at one size: its lines, their labels and its layout."""

    size: tuple[int, int]
    lines: LineSet
    layout: Layout


def match_lines(
    a: LineSet, b: LineSet, normal_deg: float = 1.0, overlap_deg: float = 1.0
) -> list[tuple[int, int]]:
    """Pairs ``(i, j)`` of the same scene line in ``a`` and ``b`` (see the module docstring);
    both in the same camera frame."""
    if len(a) == 0 or len(b) == 0:
        return []
    cos = np.abs(a.normals @ b.normals.T)
    used: set[int] = set()
    pairs = []
    for i in np.argsort(-a.arcs):
        j = int(np.argmax(cos[i]))
        if cos[i, j] < math.cos(math.radians(normal_deg)) or j in used:
            continue
        pts = a.line_bearings(int(i))
        mid = pts[len(pts) // 2]
        gap = float(np.min(np.arccos(np.clip(b.line_bearings(j) @ mid, -1.0, 1.0))))
        if gap > math.radians(overlap_deg):
            continue
        used.add(j)
        pairs.append((int(i), j))
    return pairs


def arc_figures(pairs: Iterable[tuple[LineSet, LineSet]]) -> dict:
    """The lines' figures (module docstring) over the frames' ``(first size, other size)``
    line sets: ``lines`` [n_first, n_other], ``matched``, ``matched_long``,
    ``arc_rel_median``, ``arc_rel_median_long``, ``arc_ratio_median`` (None without a match)."""
    rel, rel_long, ratio, n_ref, n_other = [], [], [], 0, 0
    for la, lb in pairs:
        n_ref += len(la)
        n_other += len(lb)
        for i, j in match_lines(la, lb):
            ratio.append(float(lb.arcs[j] / la.arcs[i]))
            rel.append(abs(ratio[-1] - 1.0))
            if math.degrees(la.arcs[i]) >= LONG_DEG:
                rel_long.append(rel[-1])
    return {
        "lines": [n_ref, n_other],
        "matched": len(rel),
        "matched_long": len(rel_long),
        "arc_rel_median": float(np.median(rel)) if rel else None,
        "arc_rel_median_long": float(np.median(rel_long)) if rel_long else None,
        "arc_ratio_median": float(np.median(ratio)) if ratio else None,
    }


def extent(layout: Layout | None) -> tuple[float, float] | None:
    """``(width, length)`` of a layout's floor polygon along its walls (m; width the smaller,
    :func:`pipeline.geometry.floor_size`: what the voice says), or None without a layout."""
    if layout is None or layout.floor_polygon is None:
        return None
    return floor_size(layout.floor_polygon)


def extent_rel(a: tuple[float, float] | None, b: tuple[float, float] | None) -> float | None:
    """The larger relative difference of width and length of ``b`` against ``a`` (None when
    either has no layout)."""
    if a is None or b is None:
        return None
    return float(max(abs(b[0] / a[0] - 1.0), abs(b[1] / a[1] - 1.0)))


def analyse(view, k: int, place: PlaceConfig) -> Frame:
    """Lines and layout of frame ``k`` of ``view`` (a :class:`sim.session.SimView`), the layout
    by :func:`pipeline.layout.recover_layout` with the true down and camera height."""
    table = BearingTable.from_calibration(view.calibration)
    image = view.render(k, lines=False).image
    lines = extract_lines(image, table, place.lines)
    R_wc, _ = view.camera_pose(k)
    up = R_wc.T @ np.array([0.0, 0.0, 1.0])
    vps, labels = classify_lines(lines, up, place.vanishing)
    height = view.truth(k)["camera_height"]
    layout = recover_layout(lines, labels, vps, height, down_cam=-up, model="omni")
    return Frame(view.size, lines, layout)


def place_labels(view, train: list[int], test: list[int], place: PlaceConfig) -> list[str]:
    """1-NN labels of ``test`` frames by a LIS model of the ``train`` frames, both at the
    view's size."""
    table = BearingTable.from_calibration(view.calibration)
    describer = place.describer(table)

    def describe(k: int) -> np.ndarray:
        image = view.render(k, lines=False).image
        return np.asarray(describer.describe(image).values, dtype=np.float32)

    names = [str(view.truth(k)["place"]) for k in train]
    values = np.stack([describe(k) for k in train])
    model = PlaceModel.from_describer(describer, values, names, view.calibration)
    return [nearest(model, describe(k))[0] for k in test]


def compare(session, frames, sizes=SIZES, place: PlaceConfig | None = None, train=()) -> dict:
    """The figures of the module docstring for ``frames`` of ``session`` (a
    :class:`sim.session.SimSession`) at ``sizes`` (the first the reference); place labels only
    with ``train`` frames."""
    place = place or PlaceConfig()
    views = [session.view("omni", s, 0) for s in sizes]
    per = {s: [analyse(v, k, place) for k in frames] for s, v in zip(sizes, views, strict=True)}
    ref = sizes[0]
    out: dict = {"frames": list(frames), "sizes": [list(s) for s in sizes], "versus": {}}
    labels_ref = place_labels(views[0], list(train), list(frames), place) if train else None
    for s, view in zip(sizes[1:], views[1:], strict=True):
        row = arc_figures((fa.lines, fb.lines) for fa, fb in zip(per[ref], per[s], strict=True))
        row["layouts"] = []
        for fa, fb in zip(per[ref], per[s], strict=True):
            ea, eb = extent(fa.layout), extent(fb.layout)
            row["layouts"].append({"reference": ea, "other": eb, "rel": extent_rel(ea, eb)})
        if labels_ref is not None:
            labels = place_labels(view, list(train), list(frames), place)
            row["place"] = {"reference": labels_ref, "other": labels}
        out["versus"]["x".join(map(str, s))] = row
    return out


__all__ = [
    "FRAMES",
    "LONG_DEG",
    "SIZES",
    "TARGET_REL",
    "Frame",
    "analyse",
    "arc_figures",
    "compare",
    "extent",
    "extent_rel",
    "match_lines",
    "place_labels",
]

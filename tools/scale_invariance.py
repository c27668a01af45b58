"""The same simulated scene at two image sizes: the same lines, place label and layout?

``python -m tools.scale_invariance [--building 1] [--frames 0,45,...] [--sizes 640x480,1280x1024]
[--json]`` renders the frames of a simulated route through the simulator's helmet calibration at
each size (:func:`sim.session.default_calibration`: the same mirror, scaled) and compares, for
every size against the first:

- **lines**: each line of the first size is matched to the line of the other size whose plane
  normal is within ``normal_deg`` (1 deg) and whose points pass within ``overlap_deg`` (1 deg)
  of its middle point (each line of the other size matched at most once, the longest first);
  the figure is the median of ``|arc_other / arc_first - 1|`` over the matched lines (the
  angular length, :attr:`pipeline.lines.LineSet.arcs`), for all of them and for those of at
  least 20 deg (a short line's ends, a pixel or two off at either size, are 10-20 % of a
  7-deg line), and the median ratio itself (a bias);
- **layout**: :func:`pipeline.layout.recover_layout` with the true down and camera height; the
  width and length (the floor polygon's extent along its two axes) of the other size against
  the first's;
- **place**: 1-NN labels of held-out frames by a LIS model made at the same size from the
  training frames (every other frame of the route), against the labels at the first size.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass

import numpy as np

from pipeline.layout import Layout, recover_layout
from pipeline.lines import BearingTable, LineSet, extract_lines
from pipeline.place import PlaceConfig, PlaceModel, nearest
from pipeline.vanishing import classify_lines

#: the first size is the reference
SIZES = ((640, 480), (1280, 1024))
#: frames of building 1's 300-frame route compared (rooms, corridors and doors)
FRAMES = (0, 45, 90, 150, 210, 270)


@dataclass(frozen=True)
class Frame:
    """One frame at one size: its lines, their labels and its layout."""

    size: tuple[int, int]
    lines: LineSet
    layout: Layout


def match_lines(
    a: LineSet, b: LineSet, normal_deg: float = 1.0, overlap_deg: float = 1.0
) -> list[tuple[int, int]]:
    """Pairs ``(i, j)`` of the same scene line in ``a`` and ``b`` (see the module docstring)."""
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


def extent(layout: Layout) -> tuple[float, float] | None:
    """``(width, length)`` of a layout's floor polygon along its axes (m; width the smaller), or
    None without a layout."""
    if layout.floor_polygon is None:
        return None
    p = np.asarray(layout.floor_polygon)
    w, h = np.ptp(p[:, 0]), np.ptp(p[:, 1])
    return float(min(w, h)), float(max(w, h))


def analyse(view, k: int, place: PlaceConfig) -> Frame:
    """Lines and layout of frame ``k`` of ``view`` (a :class:`sim.session.SimView`)."""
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
    classes = sorted(set(names))
    model = PlaceModel(
        descriptors=np.stack([describe(k) for k in train]),
        labels=np.array([classes.index(n) for n in names]),
        classes=tuple(classes),
        descriptor="lis",
        n=place.lis.n,
        metric="quadrant-l1",
        calibration=view.calibration.to_dict(),
        fingerprint=view.calibration.fingerprint(),
    )
    return [nearest(model, describe(k))[0] for k in test]


def compare(session, frames, sizes=SIZES, place: PlaceConfig | None = None, train=()) -> dict:
    """The figures of the module docstring for ``frames`` of ``session`` at ``sizes`` (the
    first the reference); place labels only with ``train`` frames."""
    place = place or PlaceConfig()
    views = [session.view("omni", s, 0) for s in sizes]
    per = {s: [analyse(v, k, place) for k in frames] for s, v in zip(sizes, views, strict=True)}
    ref = sizes[0]
    out: dict = {"frames": list(frames), "sizes": [list(s) for s in sizes], "versus": {}}
    labels_ref = place_labels(views[0], list(train), list(frames), place) if train else None
    for s, view in zip(sizes[1:], views[1:], strict=True):
        rel, rel_long, ratio, n_ref, n_other = [], [], [], 0, 0
        layouts = []
        for fa, fb in zip(per[ref], per[s], strict=True):
            n_ref += len(fa.lines)
            n_other += len(fb.lines)
            for i, j in match_lines(fa.lines, fb.lines):
                ratio.append(fb.lines.arcs[j] / fa.lines.arcs[i])
                r = abs(ratio[-1] - 1.0)
                rel.append(r)
                if math.degrees(fa.lines.arcs[i]) >= 20.0:
                    rel_long.append(r)
            ea, eb = extent(fa.layout), extent(fb.layout)
            layouts.append(
                {
                    "reference": ea,
                    "other": eb,
                    "rel": None
                    if ea is None or eb is None
                    else max(abs(eb[0] / ea[0] - 1), abs(eb[1] / ea[1] - 1)),
                }
            )
        row = {
            "lines": [n_ref, n_other],
            "matched": len(rel),
            "matched_long": len(rel_long),
            "arc_rel_median": float(np.median(rel)) if rel else None,
            "arc_rel_median_long": float(np.median(rel_long)) if rel_long else None,
            "arc_ratio_median": float(np.median(ratio)) if ratio else None,
            "layouts": layouts,
        }
        if labels_ref is not None:
            labels = place_labels(view, list(train), list(frames), place)
            row["place"] = {"reference": labels_ref, "other": labels}
        out["versus"]["x".join(map(str, s))] = row
    return out


def main(argv=None) -> int:
    from sim.session import SimOptions, SimSession, parse_size

    p = argparse.ArgumentParser(prog="python -m tools.scale_invariance", description=__doc__)
    p.add_argument("--building", type=int, default=1)
    p.add_argument("--frames", default=",".join(map(str, FRAMES)))
    p.add_argument("--sizes", default=",".join("x".join(map(str, s)) for s in SIZES))
    p.add_argument("--train", type=int, default=30, help="training frames of the place model")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    try:
        frames = [int(x) for x in args.frames.split(",")]
        sizes = [parse_size(x) for x in args.sizes.split(",")]
    except ValueError as exc:
        p.error(str(exc))
    if len(sizes) < 2:
        p.error("--sizes: expected at least two sizes")
    session = SimSession(SimOptions(building=args.building, walk="route", frames=300))
    n = session.walk.n_frames
    train = [k for k in np.linspace(0, n - 1, args.train).astype(int) if k not in frames]
    out = compare(session, frames, sizes, train=train)
    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    for name, row in out["versus"].items():
        print(f"{'x'.join(map(str, sizes[0]))} against {name}, frames {frames}")
        print(f"  lines {row['lines'][0]} / {row['lines'][1]}, matched {row['matched']}")
        print(f"  angular length, median ratio {row['arc_ratio_median']:.3f}")
        print(f"  angular length, median |ratio - 1|: {row['arc_rel_median']:.3f} (all matched),")
        print(f"    {row['arc_rel_median_long']:.3f} ({row['matched_long']} of >= 20 deg)")
        for k, lay in zip(frames, row["layouts"], strict=True):
            fmt = lambda e: "none" if e is None else f"{e[0]:.2f} x {e[1]:.2f} m"  # noqa: E731
            rel = "" if lay["rel"] is None else f" ({100 * lay['rel']:.1f} %)"
            print(f"  frame {k}: layout {fmt(lay['reference'])} / {fmt(lay['other'])}{rel}")
        if "place" in row:
            a, b = row["place"]["reference"], row["place"]["other"]
            same = sum(x == y for x, y in zip(a, b, strict=True))
            print(f"  place labels: {same} of {len(a)} the same ({a} / {b})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

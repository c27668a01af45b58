"""Room layout from one frame's vanishing-point-classified lines: the floor plan around the wearer.

Method (after Omedes et al., layout from a single catadioptric image: hypotheses from the lines,
scored by the consistency of every line with the surface it would lie on, as in Lee et al.'s
orientation map; the same steps and priors for every place):

1. **Frame.** The vertical vanishing point gives ``up`` (its sign from ``down_cam``, the IMU's
   gravity, else the camera's nominal down); VP2 projected on the horizontal plane gives the
   axis ``a``, and ``b = up x a``.
2. **Wall candidates.** A horizontal line (class VP2 or VP3) whose bearings all lie below the
   horizon may be a wall-floor boundary on the floor plane ``z = -h`` (h = the camera's height
   above the floor); one all above the horizon a wall-ceiling boundary on ``z = +c`` (``c``
   unknown, so its distance is known per unit of ``c``). A VP2 line is a wall ``b = const``
   along ``a``, a VP3 line a wall ``a = const``; its distance is the median of its points'
   perpendicular coordinates. Lines within ``min_elevation_deg`` of the horizon are left out
   (their distance is ill-conditioned). A wall-floor boundary is the lowest horizontal line of
   its wall at its azimuths, so a floor candidate loses a pixel of weight for every pixel of a
   vertical line whose ray meets the floor before it at its azimuths (a rail or a board's
   lower edge on the wall, with the wall's vertical lines below it:
   :func:`_discount_contradicted`).
3. **Box hypotheses.** For each ceiling height ``c`` tried (the ratios of a floor and a ceiling
   candidate of one side, else a grid; a known ceiling, and with it a lower level of the walls'
   upper lines where the floor/ceiling pairs agree on one: a cable trunking under a ceiling
   boundary out of view), each of the four sides takes its
   ``per_side`` strongest floor candidates and ceiling candidates (scaled by ``c``), or no wall
   (an open side, as a corridor's end), and walls out of view that a corner places (a wall
   nearer than the floor's lowest ray has no boundary line in view: an adjacent wall's
   distance times the azimuth ratio of a vertical line at their corner, :func:`_corner_walls`,
   kept only with that adjacent wall; where no corner shows a line, the bound that a vertical
   line whose foot is out of view sets, the wall meeting the rim's ray at its azimuth:
   :func:`_rim_walls`). Every combination is a box ``(+a, -a, +b, -b, c)``.
   With several heights the height is chosen first (:func:`_best_box`): the boxes whose walls
   only the floor candidates place (metric whatever ``c``), scored with the boundary term of
   the upper lines at each ``c`` (the height where the sides' wall-ceiling lines fall on the
   floor lines' walls) plus, when estimated, a prior from typical ceiling heights; the height
   is then measured from the upper lines on that box's walls, and the boxes at it are searched.
   Estimated, the step takes a floor line for a wall's foot only where it is the lowest of its
   wall: a nearer floor line at its azimuths, with wall between them on the orientation map,
   takes its pixels there (a rail on the wall is not its foot; :func:`_lowest_on_wall`).
4. **Score.** Each edge pixel's ray meets one surface of a box; the pixel is consistent when
   its line's class can lie there (a vertical line on a wall; a line along ``a`` on the floor,
   the ceiling or a wall ``b = const``; along ``b`` likewise). The box of most consistent pixels
   wins (a numba kernel, :mod:`pipeline.kernels.layout`; a ray in one quadrant meets only two
   sides, so the score splits into four tables and every combination is summed exactly).
   Clutter lines count against every hypothesis alike; a real wall is where the evidence of
   walls ends and that of floor and ceiling begins. A boundary term adds the candidate lines
   that lie on a box's walls (explained as their floor or ceiling boundaries), weighted by
   ``boundary_weight``: without it a wall's own boundary lines, horizontal, would be as
   consistent on the floor of a larger box. With the ceiling estimated, an upper line counts
   there on a wall that a floor line measures too (a wall seen at both its boundaries, Flint
   et al.'s and PanoContext's pairing), or where the wall's floor boundary is out of view
   (:func:`_boundary_support`): alone, read at an estimate, a cable trunking's lip or a
   ceiling tray's rails put a corridor's wall where there is none. An orientation term (Lee,
   Hebert, Kanade 2009) adds the share of the image's directions whose surface orientation,
   from the sweeps of the lines that bound them (:func:`_orientation_evidence`), the box
   explains: the floor between a rug's edge and the wall is floor there, which the box on the
   rug's edge makes wall.
5. **Result.** The floor is the box; an open side stops at the farthest evidence of the walls
   along it. Beyond the box, its walls are stepped (a rectangle added beyond a part of a wall or
   cut from the floor, repeated: a Manhattan polygon, an L, a U, a T,
   :func:`pipeline.layout_shapes.refine_shape`), each step scored with the same consistency and
   taken only when its new walls' boundaries are seen as the layout's own walls' are, and the
   wall it removes is not. Walls are the floor's closed edges; openings are doorways: a lintel
   line on a wall over a gap in its floor boundary
   (:func:`pipeline.layout_shapes.wall_openings`).

Assumptions: a Manhattan world (walls along two orthogonal horizontal directions), a flat floor
and ceiling, a known camera height, a room that a rectilinear polygon describes from where the
camera stands (the parts it sees; a part out of view is not added). When they fail
the result is "no layout" with the reason (:attr:`Layout.reason`), never a made-up polygon: no
horizontal vanishing point, no wall-floor boundary seen (no scale), fewer than two opposite
walls, lines that fit no box (consistency below ``min_consistency``), or walls whose boundaries
the lines hardly measure (confidence below ``min_confidence``; "walls too near" when most of
the outline is nearer than the floor's lowest ray, where no floor boundary can be seen).

**Confidence** (:func:`_confidence`): the box score (Lee et al.'s orientation consistency) is
no measure of being right: clutter counts against every box alike, and on real rooms wrong
boxes score as high as right ones (0.95-1.10). What tells them apart is what the boundary
evidence of the Manhattan layout methods (Lee et al. 2009; Flint et al.; Zhang et al.'s
PanoContext) measures: how much of the chosen walls' outline is under a seen wall-floor or
wall-ceiling boundary line. A wall placed by a line seen through a door, or by a rug's edge,
has its boundary measured only over that line's short span. The coverage is lowered where the
layout explains less of the orientation map (the surfaces the image's lines show) than a right
layout does on the simulator: walls whose boundaries are all seen can still enclose a floor the
image does not show (a room beyond the door the camera stands in). With the ceiling estimated,
an upper line measures its wall only when the height is measured on the layout itself: a
stretch of one of its walls seen at both boundaries, the floor line under the upper one (the
column pairing of Flint et al. and PanoContext). Otherwise the height rests on lines the layout
does not keep as walls, and only the floor lines' share counts.

Coordinates: metres on the floor plane, origin below the camera; ``x`` is the camera's x axis
projected on the floor plane (along the vertical), ``y = up x x``: the camera frame's x and y
(up to the sign of y) when its optical axis is vertical.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from pipeline.geometry import nominal_down
from pipeline.kernels.layout import (
    _boundary_lines,
    _floor_before_lines,
    _lowest_weights,
    _orientation_map,
    _orientation_quadrant_scores,
    _quadrant_scores,
    polygon_consistency,
    step_gains,
    stepped_polygon,
    wall_coverage,
)
from pipeline.layout_shapes import (
    ShapeConfig,
    ceiling_observed,
    edge_support,
    refine_shape,
    wall_openings,
)
from pipeline.lines import LineSet
from pipeline.tunables import check_ranges, tunable
from pipeline.vanishing import HORIZONTAL_1, HORIZONTAL_2, VERTICAL, VanishingPoints

#: the sides of a box, in the order of its distances
SIDES = ("+a", "-a", "+b", "-b")

#: ceiling heights above the camera tried when no wall shows both boundaries, m (16 % apart)
CEILING_GRID = np.exp(np.linspace(math.log(0.2), math.log(5.0), 22))


@dataclass(frozen=True)
class LayoutConfig:
    """Tunables of :func:`recover_layout` (see the module docstring for the steps; ``[layout]``
    of the configuration). Lengths in m, angles in degrees; the defaults were chosen on the
    simulator's buildings (``omnihelm eval layout``). On a real helmet the one to set is
    ``ceiling_height_m`` when the building's ceilings are known.

    Attributes
    ----------
    min_elevation_deg
        Candidate lines with a point closer than this to the horizon are not used (3 deg).
    min_line_pixels
        Shorter candidate lines are not used (12 edge pixels).
    min_wall_m, max_range_m
        Walls nearer or farther than these are not tried (0.3 m, 15 m).
    per_side
        Floor and ceiling candidates tried per side, the strongest (6 each).
    ceiling_height_m
        The ceiling's height above the floor when it is known (an installation setting); None:
        estimated (see :func:`_ceiling_hypotheses`). Known, the walls' upper lines are still
        tried at a lower level when the lines agree on one (a cable trunking under a ceiling
        boundary out of view, :func:`_upper_line_level`).
    min_ceiling_m, max_ceiling_m
        The ceiling heights above the floor that are possible at all (2 m, 6 m): no walkway
        has a lower ceiling.
    max_ceilings
        Ceiling hypotheses tried at most (12).
    max_evidence
        Edge pixels scored at most (every k-th beyond it): 2500.
    min_consistency
        Below this share of consistent pixels, no box fits: "no layout" (0.6).
    min_confidence
        Below this share of the walls' outline their boundary lines measure (the coverage,
        :attr:`Layout.evidence`), "no layout" with the reason (0.3; see :func:`_confidence` and
        ``docs/layout.md`` for what it was chosen on).
    merge_m, merge_rel
        A candidate within ``max(merge_m, merge_rel * distance)`` of a wall supports it
        (0.15 m, 5 %).
    boundary_weight
        Weight of the boundary term: the candidate lines a box explains as its walls' floor or
        ceiling boundaries, as a share of all evidence when every candidate is explained
        (0.25; of 0.25, 0.5 and 1.0 the best on the simulated eval frames, see the README).
    ceiling_prior_m, ceiling_prior_log_sd, ceiling_prior_weight
        The prior on an estimated ceiling's height above the floor (:func:`_ceiling_prior`):
        log-normal, median 2.6 m, log standard deviation 0.15 (2.25-3.0 m at one sigma), weight
        0.02 of the evidence at one sigma squared.
    opening_min_m, opening_max_m
        Gaps of this length in a wall's evidence are openings (0.6 m, 2.5 m).
    orientation_weight
        Weight of the orientation term (:func:`_orientation_evidence`): the share of the
        orientation map's labelled directions whose orientation the box explains, times this
        times the edge pixels scored (0.5: half the edge term's; 0: off). Of 0.5, 1 and 2 the
        best on the real panoramas through helmet-640 and mei-1230 (``docs/layout.md``), and
        no worse through helmet-1280 and helmet-tilt10, which did not take part in the choice.
    orientation_sample_deg
        Spacing of the orientation map's directions on the sphere (3 deg).
    corner_walls
        Walls out of view placed by their corners tried per side at most
        (:func:`_corner_walls`; 4; 0: off).
    rim_walls, rim_tol_deg
        Walls nearer than the rim bounded by a vertical line whose foot is out of view tried
        per side at most (:func:`_rim_walls`; 2; 0: off), and how near the lowest elevation
        seen a vertical line's lowest pixel must be for its foot to count as cut (2 deg: the
        evidence is thinned to ``max_evidence`` pixels, several pixels apart along a line).
        Chosen on the real panoramas through helmet-640 and helmet-1280 (1 to 4 per side give
        the same layouts there; 1 deg finds no line at the rim), checked on the simulator
        (``docs/layout.md``).
    shapes
        The shapes beyond the box (Manhattan polygons;
        :class:`pipeline.layout_shapes.ShapeConfig`).
    """

    min_elevation_deg: float = tunable(3.0, ge=0, lt=45)
    min_line_pixels: int = tunable(12, ge=1)
    min_wall_m: float = tunable(0.3, gt=0)
    max_range_m: float = tunable(15.0, gt=0)
    per_side: int = tunable(6, ge=1)
    ceiling_height_m: float | None = tunable(None, gt=0)
    min_ceiling_m: float = tunable(2.0, gt=0)
    max_ceiling_m: float = tunable(6.0, gt=0)
    max_ceilings: int = tunable(12, ge=1)
    max_evidence: int = tunable(2500, ge=1)
    min_consistency: float = tunable(0.6, ge=0, le=1)
    min_confidence: float = tunable(0.3, ge=0, le=1)
    merge_m: float = tunable(0.15, gt=0)
    merge_rel: float = tunable(0.05, ge=0)
    boundary_weight: float = tunable(0.25, ge=0)
    ceiling_prior_m: float = tunable(2.6, gt=0)
    ceiling_prior_log_sd: float = tunable(0.15, gt=0)
    ceiling_prior_weight: float = tunable(0.02, ge=0)
    opening_min_m: float = tunable(0.6, ge=0)
    opening_max_m: float = tunable(2.5, gt=0)
    orientation_weight: float = tunable(0.5, ge=0)
    orientation_sample_deg: float = tunable(3.0, gt=0, le=20)
    corner_walls: int = tunable(4, ge=0)
    rim_walls: int = tunable(2, ge=0)
    rim_tol_deg: float = tunable(2.0, gt=0, le=10)
    shapes: ShapeConfig = ShapeConfig()

    def __post_init__(self) -> None:
        check_ranges(self)
        if not self.opening_min_m < self.opening_max_m:
            raise ValueError(
                f"opening_min_m = {self.opening_min_m}: expected < opening_max_m "
                f"({self.opening_max_m})"
            )
        if not self.min_ceiling_m < self.max_ceiling_m:
            raise ValueError(
                f"min_ceiling_m = {self.min_ceiling_m}: expected < max_ceiling_m "
                f"({self.max_ceiling_m})"
            )


@dataclass(frozen=True)
class Wall:
    """One wall on the floor plan: its ends ``start``, ``end`` (m, floor frame), the layout axis
    it runs along (0: ``a``, 1: ``b``) and the edge pixels of the boundary lines on it."""

    start: tuple[float, float]
    end: tuple[float, float]
    axis: int
    pixels: int


@dataclass(frozen=True)
class Layout:
    """The layout of one frame.

    Attributes
    ----------
    floor_polygon : (K, 2) float64 or None
        The floor's outline, counter-clockwise, m, floor frame; None: no layout.
    reason : str
        Why there is no layout ("" when there is one).
    walls : list of Wall
    openings : list of ((x, y), (x, y))
        Gaps in the walls (doorways), their two ends.
    open_sides : list of str
        Sides with no wall, of :data:`SIDES`.
    boundary_px : (M, 2) float64
        Image pixels of the boundary lines on the walls.
    axes : (3, 3) float64 or None
        Rows ``a``, ``b``, ``up`` in the camera frame.
    ceiling_m : float or None
        The height above the camera of the walls' upper boundary lines: the ceiling, or a
        line along the walls under it (a cable trunking) when that fits better.
    consistency : float
        Share of edge pixels consistent with the layout plus the boundary term (0..1.25; no
        probability: wrong boxes reach 1.0 too).
    confidence : float
        In [0, 1]: the share of the closed walls' length under their wall-floor or
        wall-ceiling boundary lines (the wall-floor lines' alone when the ceiling is estimated
        and measured on none of its walls), lowered where the layout explains less of the
        orientation map than a right one (:func:`_confidence`). Also set on a layout refused
        for its coverage.
    evidence : dict
        The confidence's parts: ``coverage`` (the share under boundary lines), ``floor``,
        ``upper`` (the shares under floor, upper lines), ``both`` (under both at once),
        ``walls`` (closed walls), ``consistency``, ``orientation`` (the share of the
        orientation map the layout explains; absent without one), ``height_measured`` (1.0
        when the upper lines' height is known or measured on a wall of the layout, else 0.0),
        ``near`` (the share of the outline nearer than the floor's lowest ray).
    timings : dict of str to float
        ``total_ms``.
    """

    floor_polygon: np.ndarray | None
    reason: str = ""
    walls: list[Wall] = field(default_factory=list)
    openings: list[tuple[tuple[float, float], tuple[float, float]]] = field(default_factory=list)
    open_sides: list[str] = field(default_factory=list)
    boundary_px: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    axes: np.ndarray | None = None
    ceiling_m: float | None = None
    consistency: float = 0.0
    confidence: float = 0.0
    evidence: dict = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict:
        """The JSON of ``omnihelm layout`` (see the README)."""
        if self.floor_polygon is None:
            return {"floor_polygon": None, "reason": self.reason}
        return {
            "floor_polygon": _round(self.floor_polygon),
            "walls": [{"from": _round(w.start), "to": _round(w.end)} for w in self.walls],
            "openings": [{"from": _round(p), "to": _round(q)} for p, q in self.openings],
            "open_sides": list(self.open_sides),
            "ceiling_above_camera_m": None if self.ceiling_m is None else round(self.ceiling_m, 3),
            "consistency": round(self.consistency, 3),
            "confidence": round(self.confidence, 3),
            "boundary_px": _round(self.boundary_px, 1),
        }


def _round(a, digits: int = 3) -> list:
    return np.round(np.asarray(a, dtype=np.float64), digits).tolist()


@dataclass
class _Candidate:
    """A horizontal line taken as a wall's floor (or ceiling) boundary."""

    axis: int  # 0: a wall along a (b = offset, sides +b/-b); 1: along b (a = offset, +a/-a)
    offset: float  # perpendicular coordinate: m (floor), per unit of c (ceiling)
    lo: float  # its extent along the wall, same unit
    hi: float
    weight: int  # edge pixels
    ceiling: bool
    line: int
    #: the stretches ((lo, hi), ...) of [lo, hi] a frame saw, when fused from several frames'
    #: pieces with gaps between them (:func:`pipeline.layout_fusion.merge`), and the gaps
    #: where nothing stands in front of the wall (:func:`_hidden_stretches`); empty: all of it
    seen: tuple = ()

    def spans(self) -> tuple:
        """The stretches of its extent seen: ``seen``, else ``((lo, hi),)``."""
        return self.seen or ((self.lo, self.hi),)


def floor_frame(vps: VanishingPoints, down_cam) -> np.ndarray:
    """(3, 3): rows ``a``, ``b``, ``up`` (camera frame); ``down_cam`` sets the sign of up.

    Raises ValueError when there is no horizontal vanishing point.
    """
    v = np.asarray(vps.vertical, dtype=np.float64)
    up = -v if v @ np.asarray(down_cam, dtype=np.float64) > 0 else v
    up = up / np.linalg.norm(up)
    h0 = np.asarray(vps.horizontal, dtype=np.float64)[0]
    if not np.all(np.isfinite(h0)):
        raise ValueError("no horizontal vanishing point: the walls' directions are unknown")
    a = h0 - (h0 @ up) * up
    a /= np.linalg.norm(a)
    return np.stack([a, np.cross(up, a), up])


def recover_layout(
    lines: LineSet,
    labels: np.ndarray,
    vps: VanishingPoints,
    camera_height: float,
    *,
    down_cam=None,
    model: str = "omni",
    config: LayoutConfig = LayoutConfig(),
    clock=time.perf_counter,
) -> Layout:
    """The layout of one frame (see the module docstring).

    Parameters
    ----------
    lines, labels, vps
        From :func:`pipeline.lines.extract_lines` and :func:`pipeline.vanishing.classify_lines`.
    camera_height
        The camera's height above the floor, m (> 0).
    down_cam : (3,) float, optional
        Gravity (down) in the camera frame, e.g. from the IMU; sets which side of the horizon is
        the floor. None: the model's nominal down (:func:`pipeline.geometry.nominal_down`).
    model
        The calibration's model name, for the nominal down.
    config
        Tunables.
    clock
        Seconds counter for the timing (injectable).

    Raises
    ------
    ValueError
        A camera height that is not a positive number; labels of another length.
    """
    t0 = clock()
    evidence = layout_evidence(
        lines, labels, vps, camera_height, down_cam=down_cam, model=model, config=config
    )
    return layout_from_evidence(evidence, lines, config=config, clock=clock, t0=t0)


@dataclass(frozen=True)
class LayoutEvidence:
    """What the box search takes of a frame (steps 1-2 of the module docstring); one frame's
    (:func:`layout_evidence`) or several frames' moved into one
    (:mod:`pipeline.layout_fusion`).

    Attributes
    ----------
    axes : (3, 3) float64 or None
        Rows ``a``, ``b``, ``up`` in the camera frame; None: no frame (``reason`` says why).
    candidates : list of _Candidate
        The wall candidates (floor offsets in m, upper ones per unit of the ceiling's height),
        discounted (:func:`_discount_contradicted`). ``line`` is the frame's line index, -1 for
        a candidate of another frame.
    bearings : (P, 3) float64
        The classified lines' pixels, layout frame (thinned to ``max_evidence``).
    classes : (P,) int8
        Their line classes.
    camera_height : float
        m above the floor.
    reason : str
        Why there is no frame ("" when there is one).
    labels : (L,) int8 or None
        The frame's line classes (:func:`pipeline.vanishing.classify_lines`), for the
        orientation map of the lines the search is given (:func:`_orientation_evidence`).
    """

    axes: np.ndarray | None
    candidates: list = field(default_factory=list)
    bearings: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    classes: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int8))
    camera_height: float = 1.0
    reason: str = ""
    labels: np.ndarray | None = None


def layout_evidence(
    lines: LineSet,
    labels: np.ndarray,
    vps: VanishingPoints,
    camera_height: float,
    *,
    down_cam=None,
    model: str = "omni",
    config: LayoutConfig = LayoutConfig(),
) -> LayoutEvidence:
    """Steps 1-2 of the module docstring on one frame: its floor frame, wall candidates and
    scored pixels (the parameters and errors of :func:`recover_layout`)."""
    h = float(camera_height)
    if not (h > 0 and math.isfinite(h)):
        raise ValueError(
            f"camera_height: expected a positive number of metres, got {camera_height}"
        )
    labels = np.asarray(labels)
    if labels.shape != (len(lines),):
        raise ValueError(f"labels: expected shape ({len(lines)},), got {labels.shape}")
    if down_cam is None:
        down_cam = nominal_down(model)
    try:
        axes = floor_frame(vps, down_cam)
    except ValueError as exc:
        return LayoutEvidence(None, camera_height=h, reason=str(exc))
    cands = _candidates(lines, labels, axes, h, config)
    cands = _discount_contradicted(cands, lines, labels, axes, h, config)
    B, cls = _evidence(lines, labels, axes, config)
    return LayoutEvidence(axes, cands, B, cls, h, labels=labels)


def layout_from_evidence(
    evidence: LayoutEvidence,
    lines: LineSet,
    *,
    config: LayoutConfig = LayoutConfig(),
    clock=time.perf_counter,
    t0: float | None = None,
) -> Layout:
    """Steps 3-5 of the module docstring: the layout of ``evidence``; ``lines`` are the frame's
    whose line indices the candidates carry (for :attr:`Layout.boundary_px`); ``t0`` the
    clock's start of the timing (None: now)."""
    t0 = clock() if t0 is None else t0
    axes, cands, h = evidence.axes, evidence.candidates, evidence.camera_height
    B, cls = evidence.bearings, evidence.classes

    def none(reason: str, axes=None, consistency: float = 0.0) -> Layout:
        ms = {"total_ms": 1e3 * (clock() - t0)}
        return Layout(None, reason=reason, axes=axes, consistency=consistency, timings=ms)

    if axes is None:
        return none(evidence.reason)
    if not any(not c.ceiling for c in cands) and config.ceiling_height_m is None:
        return none("no wall-floor boundary seen: the scale is unknown", axes)
    orient = None
    if evidence.labels is not None:
        orient = _orientation_evidence(lines, evidence.labels, axes, B, cls, config)
    cands = _hidden_stretches(cands, orient, config)
    box, score, ceiling = _best_box(cands, B, cls, h, config, orient)
    fraction = score / max(len(B), 1)
    closed = [math.isfinite(d) for d in box]
    if fraction < config.min_consistency:
        return none(f"the lines fit no Manhattan box ({100 * fraction:.0f}% consistent)", axes)
    if not ((closed[0] and closed[1]) or (closed[2] and closed[3])):
        return none("no two opposite walls seen: the floor is not enclosed", axes, fraction)
    support = _support(cands, box, ceiling, config)
    extent = _box_extent(box, support, ceiling, config)
    observed = ceiling_observed(cands, ceiling, config)
    shape = refine_shape(box, extent, ceiling, observed, cands, B, cls, h, config)
    walls, openings, used = _walls(shape, cands, ceiling, _plan_rotation(axes), config)
    rim = _rim_distance(B, h)
    confidence, evidence = _confidence(shape, cands, ceiling, fraction, config, orient, h, rim)
    # refused on the boundary measure alone: the orientation's discount says a layout may be
    # another room's (what the wearer hears), not that its walls are unmeasured
    coverage = evidence.get("coverage", 0.0)
    if coverage < config.min_confidence:
        measured = (
            f"the walls' boundary lines measure {100 * coverage:.0f}% of the outline "
            f"(confidence below {config.min_confidence})"
        )
        if evidence.get("near", 0.0) >= 0.5:  # most of it where no floor boundary is in view
            measured = (
                f"walls too near: {100 * evidence['near']:.0f}% of the outline is nearer than "
                f"the floor's lowest ray reaches ({rim:.1f} m), out of view; {measured}"
            )
        refused = none(measured, axes, fraction)
        return replace(refused, confidence=confidence, evidence=evidence)
    used = [i for i in used if i >= 0]  # lines of other frames have no pixels here
    boundary = np.concatenate([lines.line_pixels(i) for i in used]) if used else np.zeros((0, 2))
    return Layout(
        floor_polygon=shape.vertices @ _plan_rotation(axes).T,
        walls=walls,
        openings=openings,
        open_sides=[n for n, c in zip(SIDES, closed, strict=True) if not c],
        boundary_px=boundary,
        axes=axes,
        ceiling_m=ceiling,
        consistency=fraction,
        confidence=confidence,
        evidence=evidence,
        timings={"total_ms": 1e3 * (clock() - t0)},
    )


def _hidden_stretches(cands, orient, config: LayoutConfig) -> list:
    """``cands`` with each gap of a fused line (between the stretches its frames saw,
    :attr:`_Candidate.seen`) counted as seen unless the orientation map (``orient``,
    :func:`_orientation_evidence`) shows another surface in front of the line's wall there:
    then a wall stands across the gap, and the stretches are two walls in line (a room's wall
    and the next room's, seen through a door), not one wall hidden in between.

    Why: a fused line's extent is the hull of its pieces, and the box search takes it (a wall
    hidden between two pieces, by furniture or a person, is the same wall: counting the seen
    stretches alone dropped the simulator's fused confidences from 0.66 to 0.49 on the moving
    walk). But the coverage (the confidence, a polygon step's new walls) counts what the hull
    claims: on pano_27 through the helmet (every frame a 3.0 x 3.6 m box) a piece 3.6-7.4 m
    along one side, beyond the next wall, joined one 1.5-2.4 m along the other, and the static
    window became a 3.6 x 5.6 m L at confidence 0.81. Lee, Hebert and Kanade 2009's orientation
    map says which: the directions along the gap at the camera's height (horizontal, so the
    same for an upper line, whose offset is per unit of the ceiling's height, at any ceiling),
    at the map's own spacing, each looked up at the map's nearest sample within that spacing;
    a sample labelled with another orientation than the line's wall (the next wall of a corner
    nearer than the gap) contradicts it, an unlabelled one says nothing."""
    if orient is None or not any(x.seen for x in cands):
        return cands
    step = math.radians(config.orientation_sample_deg)
    cos_near = math.cos(step)
    S, label = orient
    near_horizon = np.abs(S[:, 2]) <= math.sin(step)  # the only samples within step of a ray
    S, label = S[near_horizon], label[near_horizon]
    if not len(S):
        return cands
    # every gap's directions at once: (candidate, gap) per direction
    gaps, rays = [], []
    for i, x in enumerate(cands):
        u = abs(x.offset)
        for (_, g0), (g1, _) in zip(x.seen[:-1], x.seen[1:], strict=True):
            # along the gap at about the map's spacing in azimuth
            n = max(2, math.ceil(abs(math.atan2(g1, u) - math.atan2(g0, u)) / step) + 1)
            t = np.linspace(g0, g1, n)
            off = np.full(n, x.offset)
            rays.append(np.stack([t, off] if x.axis == 0 else [off, t], axis=1))
            gaps.append((i, g0, g1, n))
    xy = np.concatenate(rays)
    dots = (xy / np.maximum(np.linalg.norm(xy, axis=1), 1e-12)[:, None]) @ S[:, :2].T
    j = dots.argmax(axis=1)
    seen_as = np.where(dots[np.arange(len(j)), j] >= cos_near, label[j], 0)
    spans = {i: list(x.seen) for i, x in enumerate(cands) if x.seen}
    start = 0
    for i, g0, g1, n in gaps:
        wall = 3 if cands[i].axis == 0 else 2  # a line along a lies on a wall b = const
        shown = seen_as[start : start + n]
        start += n
        if not np.any((shown > 0) & (shown != wall)):
            spans[i].append((g0, g1))
    return [replace(x, seen=stretches(spans[i])) if x.seen else x for i, x in enumerate(cands)]


def stretches(spans) -> tuple:
    """The union of a line's pieces' extents ``spans`` [(lo, hi), ...] as its stretches, in
    order (:attr:`_Candidate.seen`); ``()`` when it is one stretch (its extent, the hull of the
    pieces, says it all)."""
    merged: list[list[float]] = []
    for lo, hi in sorted(spans):
        if merged and lo <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], hi)
        else:
            merged.append([lo, hi])
    return () if len(merged) <= 1 else tuple((a, b) for a, b in merged)


def _covered(spans, lo: float, hi: float) -> float:
    """Length of [lo, hi] covered by the union of ``spans`` [(a, b), ...]."""
    total, reach = 0.0, lo
    for a, b in sorted(spans):
        a, b = max(a, reach), min(b, hi)
        if b > a:
            total += b - a
            reach = b
    return total


def _confidence(
    shape,
    cands,
    ceiling: float,
    fraction: float,
    config: LayoutConfig,
    orient=None,
    h=None,
    rim: float | None = None,
):
    """(confidence in [0, 1], its parts): how much of the layout the lines measure.

    Follows the boundary evidence of the Manhattan layout literature (Lee, Hebert, Kanade 2009;
    Flint et al.'s hypothesis scoring; Zhang et al.'s PanoContext): a wall is known where its
    wall-floor or wall-ceiling boundary is seen. ``coverage``: the share of the closed walls'
    length under their boundary lines (floor or upper, on the wall within the merge tolerance;
    the union of their extents; of a fused line, the stretches a frame saw and the gaps
    between them that no other wall stands in front of: :attr:`_Candidate.seen`). ``both``:
    the share covered by a floor and an upper line at once (two measurements of the wall's
    distance, independent with a known ceiling).
    ``orientation``: the share of the orientation map's labelled directions (``orient``,
    :func:`_orientation_evidence`; ``h`` the floor's depth below the camera, m) whose surface
    the layout explains (:func:`_orientation_agreement`). ``near`` (with ``rim``, the floor's
    nearest seen distance, m, :func:`_rim_distance`): the share of the closed walls' length
    nearer than the rim, where their floor boundary is out of view (what "walls too near"
    says when the layout is refused).

    ``height_measured``: the ceiling known, or a floor and an upper line's stretches overlapping
    on a closed wall (tested on the spans themselves: the estimated height measured on a wall
    of the layout);
    when it is not, the confidence starts from ``floor``, not ``coverage``: the upper lines'
    walls lie at a height nothing in the layout measures.

    The confidence is the coverage, lowered by the orientation's shortfall below
    :data:`ORIENTATION_AGREEMENT` (what a right layout explains on the simulator): walls whose
    boundaries are seen, around a floor the image's surfaces do not show, are another room's
    (seen through its door) or a part of the room only. Without an orientation map it is the
    coverage.
    """
    length = floor_cov = upper_cov = any_cov = both_cov = near = 0.0
    paired = config.ceiling_height_m is not None  # the upper lines' height measured
    support = edge_support(shape, cands, ceiling, config)
    for (_, offset, lo, hi, closed), mine in zip(shape.edges(), support, strict=True):
        if not closed or hi <= lo:
            continue
        length += hi - lo
        if rim is not None and abs(offset) < rim:  # the part of the wall inside the rim
            w = math.sqrt(rim**2 - offset**2)
            near += max(0.0, min(hi, w) - max(lo, -w))
        fl = [span for x in mine if not x.ceiling for span in x.spans()]
        up = [(a * ceiling, b * ceiling) for x in mine if x.ceiling for a, b in x.spans()]
        f, u, a = _covered(fl, lo, hi), _covered(up, lo, hi), _covered(fl + up, lo, hi)
        floor_cov, upper_cov, any_cov = floor_cov + f, upper_cov + u, any_cov + a
        both_cov += f + u - a
        # tested on the spans themselves: f + u - a is 0 only up to rounding
        paired = paired or any(min(b0, b1, hi) > max(a0, a1, lo) for a0, b0 in fl for a1, b1 in up)
    if length <= 0:
        return 0.0, {}
    parts = {
        "coverage": any_cov / length,
        "floor": floor_cov / length,
        "upper": upper_cov / length,
        "both": both_cov / length,
        "walls": int(shape.closed.sum()),
        "consistency": fraction,
    }
    if rim is not None:
        parts["near"] = near / length
    # an upper line places its wall at its ratio times the height: unmeasured, not in metres
    parts["height_measured"] = float(paired)
    confidence = parts["coverage"] if paired else parts["floor"]
    agreement = (
        None if orient is None or h is None else _orientation_agreement(shape, orient, h, ceiling)
    )
    if agreement is not None:
        parts["orientation"] = agreement
        confidence *= min(1.0, agreement / ORIENTATION_AGREEMENT)
    return float(confidence), parts


#: the share of the orientation map's labelled directions a right layout explains: the median
#: over the simulator's layouts with IoU >= 0.6 (57 of 64, ``omnihelm eval layout --buildings
#: 1 2 3 4 5 --frames 40``, both ceiling modes: quartiles 0.90, 0.92, 0.94)
ORIENTATION_AGREEMENT = 0.915


def _orientation_agreement(shape, orient, h: float, ceiling: float) -> float | None:
    """The share of the orientation map's labelled samples (``orient``: samples (N, 3) layout
    frame, orientations (N,) int8 of :func:`_orientation_evidence`) whose orientation the
    layout gives: 1 floor/ceiling where the sample's ray meets the floor (``h`` m below the
    camera) or the ceiling (``ceiling`` m above) before the outline of ``shape``, else the
    wall it meets (2: ``a = const``, 3: ``b = const``); a ray leaving by an open side explains
    nothing. None when no sample is labelled."""
    S, label = orient
    seen = label > 0
    if not seen.any():
        return None
    S, label = S[seen], label[seen]
    x, y, z = S[:, 0], S[:, 1], S[:, 2]
    best = np.full(len(S), np.inf)
    given = np.zeros(len(S), np.int8)
    V, n = shape.vertices, len(shape.vertices)
    with np.errstate(divide="ignore", invalid="ignore"):
        for k in range(n):
            p, q = V[k], V[(k + 1) % n]
            if abs(q[1] - p[1]) < 1e-9:  # along a, at b = p[1]: a wall b = const
                t, along, lo, hi, wall = p[1] / y, x, min(p[0], q[0]), max(p[0], q[0]), 3
            else:
                t, along, lo, hi, wall = p[0] / x, y, min(p[1], q[1]), max(p[1], q[1]), 2
            hit = (t > 0) & (t * along >= lo) & (t * along <= hi) & (t < best)
            best[hit] = t[hit]
            given[hit] = wall if shape.closed[k] else 0
        plane = np.where(z < 0, h / -z, np.where(z > 0, ceiling / z, np.inf))
    given = np.where(plane < best, 1, given)
    return float(np.mean(given == label))


def _plan_rotation(axes: np.ndarray) -> np.ndarray:
    """(2, 2): (a, b) coordinates -> the output floor frame (camera x projected, y = up x x)."""
    a, b, up = axes
    x = np.array([1.0, 0.0, 0.0]) - up[0] * up
    if np.linalg.norm(x) < 1e-6:  # camera x vertical (never on a helmet): use its z
        x = np.array([0.0, 0.0, 1.0]) - up[2] * up
    x /= np.linalg.norm(x)
    y = np.cross(up, x)
    return np.array([[a @ x, b @ x], [a @ y, b @ y]])


def _point(axis: int, offset: float, t: float) -> np.ndarray:
    """The (a, b) point at ``t`` along the wall of ``axis`` at ``offset``."""
    return np.array([t, offset]) if axis == 0 else np.array([offset, t])


def _candidates(
    lines: LineSet, labels: np.ndarray, axes: np.ndarray, h: float, config: LayoutConfig
) -> list[_Candidate]:
    """The horizontal lines wholly below (floor) or above (ceiling) the horizon.

    Vectorised over the lines' points (a frame has a few hundred lines; a loop of numpy calls per
    line was half of the layout's time).
    """
    sin_min = math.sin(math.radians(config.min_elevation_deg))
    idx = np.flatnonzero((labels == HORIZONTAL_1) | (labels == HORIZONTAL_2))
    counts = (lines.offsets[idx + 1] - lines.offsets[idx]).astype(np.int64)
    keep = counts >= config.min_line_pixels
    idx, counts = idx[keep], counts[keep]
    if not len(idx):
        return []
    starts = np.cumsum(counts) - counts  # of each line in the gathered points
    points = np.repeat(lines.offsets[idx] - starts, counts) + np.arange(counts.sum())
    B = np.ascontiguousarray(lines.bearings[points] @ axes.T)  # (P, 3): a, b, up
    axis = np.where(labels[idx] == HORIZONTAL_1, 0, 1).astype(np.int64)  # VP2 lines run along a
    n = len(idx)
    below, above = np.empty(n, np.bool_), np.empty(n, np.bool_)
    median, lo, hi = np.empty(n), np.empty(n), np.empty(n)
    _boundary_lines(B, starts, counts, axis, h, sin_min, below, above, median, lo, hi)
    return [
        _Candidate(
            int(axis[k]),
            float(median[k]),
            float(lo[k]),
            float(hi[k]),
            int(counts[k]),
            bool(above[k]),
            int(idx[k]),
        )
        for k in np.flatnonzero(below | above)
    ]


def _discount_contradicted(
    cands, lines: LineSet, labels: np.ndarray, axes: np.ndarray, h: float, config: LayoutConfig
) -> list[_Candidate]:
    """The candidates with each floor candidate's weight less the vertical-line pixels that lie
    on the floor before it at its azimuths; those left with no weight are dropped.

    A wall-floor boundary is the lowest horizontal line of its wall at its azimuths: the wall's
    vertical lines (door frames, locker and cabinet edges, pipes) end at it, and below it in
    the image is floor, where no vertical line lies. A horizontal line higher on the wall (a
    dado or chair rail, a cabinet top, a board's lower edge), read as a floor boundary, lies
    farther than the wall by ``h / (h - its height)`` (about twice at 0.9 m), and the wall's
    vertical lines below it contradict it: their rays meet the floor before it (by more than
    the merge tolerance, so the wall's own foot does not count). Each contradicting pixel
    takes one of the candidate's own pixels, as the box score counts pixels. Upper candidates
    are left as they are (the same rule above them was mixed on the eval frames, see the README).

    ``cands`` are :func:`_candidates`'s (floor offsets and extents in m), ``lines``/``labels``
    the frame's, ``axes`` (3, 3) the layout frame, ``h`` the camera height (m). Returns the
    candidates in their order, discounted ones as copies (the weights that rank them, enter the
    boundary term and :attr:`Wall.pixels`).
    """
    floor = [i for i, c in enumerate(cands) if not c.ceiling]
    if not floor:
        return cands
    sin_min = math.sin(math.radians(config.min_elevation_deg))
    V = lines.bearings[np.repeat(labels, np.diff(lines.offsets)) == VERTICAL] @ axes.T
    V = V[V[:, 2] < -sin_min]
    points = np.ascontiguousarray(V[:, :2] * (h / -V[:, 2])[:, None])
    offset = np.array([cands[i].offset for i in floor], np.float64)
    tol = np.maximum(config.merge_m, config.merge_rel * np.abs(offset))
    n = np.zeros(len(floor))
    _floor_before_lines(
        points,
        np.array([cands[i].axis for i in floor], np.int64),
        offset,
        np.array([cands[i].lo for i in floor], np.float64),
        np.array([cands[i].hi for i in floor], np.float64),
        tol,
        n,
    )
    weight = {i: cands[i].weight - int(k) for i, k in zip(floor, n, strict=True)}
    return [  # new candidates, not dataclasses.replace (8x its cost), the same fields
        _Candidate(c.axis, c.offset, c.lo, c.hi, weight[i], c.ceiling, c.line, c.seen)
        if i in weight
        else c
        for i, c in enumerate(cands)
        if weight.get(i, 1) > 0
    ]


def _evidence(lines: LineSet, labels: np.ndarray, axes: np.ndarray, config: LayoutConfig):
    """Bearings (layout frame) and classes of the classified lines' pixels, thinned."""
    point_labels = np.repeat(labels, np.diff(lines.offsets))
    keep = np.flatnonzero(point_labels > 0)
    keep = keep[:: max(1, math.ceil(len(keep) / config.max_evidence))]
    return np.ascontiguousarray(lines.bearings[keep] @ axes.T), point_labels[keep].astype(np.int8)


@functools.lru_cache(maxsize=4)
def _sphere_directions(spacing_deg: float) -> np.ndarray:
    """(N, 3) float64: unit directions about ``spacing_deg`` apart, evenly over the sphere (a
    Fibonacci lattice: ``N = 4 pi / spacing^2``)."""
    n = max(int(4 * math.pi / math.radians(spacing_deg) ** 2), 8)
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(1.0 - z**2)
    phi = i * math.pi * (3.0 - math.sqrt(5.0))
    out = np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)
    out.setflags(write=False)
    return out


#: azimuth sectors (about the camera's z axis) in which the image's field of view is judged
_FOV_SECTORS = 36


@functools.lru_cache(maxsize=4)
def _sphere_fov_keys(spacing_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Of :func:`_sphere_directions` ``(spacing_deg)``: (N,) float64 the angle of each from the
    camera's z axis, rad, and (N,) int64 its azimuth sector of :data:`_FOV_SECTORS` (made once:
    the field of view of every search is judged on them)."""
    S = _sphere_directions(spacing_deg)
    st = np.arccos(np.clip(S[:, 2], -1.0, 1.0))
    ss = ((np.arctan2(S[:, 1], S[:, 0]) + math.pi) / (2 * math.pi) * _FOV_SECTORS).astype(
        np.int64
    ) % _FOV_SECTORS
    st.setflags(write=False)
    ss.setflags(write=False)
    return st, ss


#: a line's pixel within this angle of a swept line touches it (a corner, a vertical line
#: standing on a floor line) and does not stop the sweep, deg (a few pixels of the lines' fit)
TOUCH_DEG = 1.0


def _orientation_evidence(
    lines: LineSet, labels: np.ndarray, axes: np.ndarray, B: np.ndarray, cls, config
):
    """(samples (N, 3) float64 layout frame, their orientation (N,) int8): Lee, Hebert,
    Kanade 2009's orientation map (:func:`pipeline.kernels.layout._orientation_map`, the line
    sweeps of the paper done on the sphere) at directions ``orientation_sample_deg`` apart in
    the camera's field of view; None when the weight is 0 or there are no lines.

    The field of view is the one the lines show: the band of angles from the camera's z axis
    their pixels span, in the azimuth sectors (10 deg) where any lies (a mirror cut by the
    frame has none in the cut). The map's region is then a share of the seen sphere, not of
    the image's pixels (the same at every image size). Sweeps stop at the thinned evidence
    pixels ``B`` of class ``cls`` (:func:`_evidence`).
    """
    if config.orientation_weight <= 0:
        return None
    point_labels = np.repeat(labels, np.diff(lines.offsets))
    used = np.flatnonzero(labels > 0)
    if not len(used) or not len(B):
        return None
    cam = lines.bearings[point_labels > 0]
    theta = np.arccos(np.clip(cam[:, 2], -1.0, 1.0))
    sector = ((np.arctan2(cam[:, 1], cam[:, 0]) + math.pi) / (2 * math.pi) * _FOV_SECTORS).astype(
        np.int64
    ) % _FOV_SECTORS
    seen = np.zeros(_FOV_SECTORS, bool)
    seen[sector] = True
    S = _sphere_directions(float(config.orientation_sample_deg))
    st, ss = _sphere_fov_keys(float(config.orientation_sample_deg))
    S = S[(st >= theta.min()) & (st <= theta.max()) & seen[ss]]
    samples = np.ascontiguousarray(S @ axes.T)
    counts = np.diff(lines.offsets)[used]
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    points = np.ascontiguousarray(lines.bearings[point_labels > 0] @ axes.T)
    out = np.zeros(len(samples), np.int8)
    _orientation_map(
        points,
        offsets,
        labels[used].astype(np.int8),
        B,
        np.asarray(cls, np.int8),
        samples,
        math.sin(math.radians(config.min_elevation_deg)),
        math.radians(TOUCH_DEG),
        out,
    )
    return samples, out


def _side_distances(cands, side: int, c: float, observed: bool, config) -> np.ndarray:
    """(2 per_side + 1,): the distances tried for the wall of ``side`` at ceiling ``c``; inf:
    open (and padding)."""
    axis = 1 if side < 2 else 0
    sign = 1.0 if side % 2 == 0 else -1.0
    found = []
    for ceiling in (False, True) if observed else (False,):
        sel = [x for x in cands if x.axis == axis and x.offset * sign > 0 and x.ceiling == ceiling]
        sel.sort(key=lambda x: -x.weight)
        found += [abs(x.offset) * (c if ceiling else 1.0) for x in sel[: config.per_side]]
    found = [d for d in found if config.min_wall_m <= d <= config.max_range_m]
    out = np.full(2 * config.per_side + 1, np.inf)
    out[: len(found)] = found
    return out


def _best_box(cands, B: np.ndarray, cls: np.ndarray, h: float, config: LayoutConfig, orient=None):
    """(box distances (+a, -a, +b, -b; inf: open), its score, its ceiling above the camera).

    With several heights to try (the estimated hypotheses, or a known ceiling and the lower level
    of :func:`_upper_line_level`) the height is chosen first, by the evidence that depends on
    it: boxes whose walls only the floor lines place (metric whatever the ceiling), scored with
    the boundary term of the upper lines at each height, so that a height wins where the upper
    lines of the sides fall on the walls of the floor lines (one height shared by every side);
    an estimated height also gets a prior from typical ceilings (:func:`_ceiling_prior`) and is
    then measured from the upper lines on that box's walls (:func:`_refine_ceiling`). Without
    that step the upper lines placing walls made every height fit about as well: at a low one
    they put all four walls within a metre, where the mirror's -45..+25 deg see only walls and
    every line finds a wall it may lie on. Then the box search at the chosen height, the upper
    lines placing walls too (a wall nearer than the camera height has its floor boundary below
    the mirror's view; clutter hides others).
    """
    known = config.ceiling_height_m is not None
    # estimated, the step's floor lines are the lowest of their walls (:func:`_lowest_on_wall`)
    step = cands if known else _lowest_on_wall(cands, h, orient, config)
    ceilings, observed = _ceiling_hypotheses(step, h, config)
    if observed and len(ceilings) > 1:
        prior = None if known else _ceiling_prior(ceilings, h, config) * len(B)
        box, _, c = _best_box_at(step, B, cls, h, ceilings, True, config, False, prior, orient)
        if not known:
            c = _refine_ceiling(cands, box, c, config)
        ceilings = np.array([c])
    return _best_box_at(cands, B, cls, h, ceilings, observed, config, orient=orient, corners=True)


def _lowest_on_wall(cands, h: float, orient, config: LayoutConfig) -> list[_Candidate]:
    """The candidates with each floor candidate's weight less the pixels of the nearer floor
    candidates of its side that lie at its azimuths with a wall between them; those left with
    no weight are dropped (the ceiling step's floor lines, :func:`_best_box`).

    A wall-floor boundary is the lowest horizontal line of its wall at its azimuths (Delage,
    Lee and Ng 2006's floor-wall boundary, the lowest edge of the wall in each image column;
    Lee, Hebert and Kanade 2009's walls, whose sweeps below the horizon stop at their lowest
    line): at one azimuth, above a floor line that is a wall's foot is that wall, so a farther
    floor candidate at the same azimuth (higher in the image) is a line on the wall (a rail, a
    board's lower edge, read at ``h / (h - z)`` times the wall's distance) and cannot be that
    wall's floor boundary. When the nearer line is a free-standing object's foot, the farther
    may be the wall's, seen over the object: then the floor shows between them. So a nearer
    candidate contradicts a farther one only where Lee et al.'s orientation map
    (``orient``, :func:`_orientation_evidence`) labels more of the directions between them
    (their azimuths in common, the floor between the two distances, each beyond the other's
    merge tolerance) as the side's wall than as floor; with no map, or no labelled direction
    between them, nothing is taken. As :func:`_discount_contradicted` counts, each
    contradicting pixel takes one of the farther line's own over their common azimuths (the
    pixels of each taken evenly over its azimuths). No constant is added.

    The box search gets the candidates unchanged (its score decides between a wall and what
    stands before it); only the ceiling step, whose walls and floor/ceiling pairs take a floor
    line for a wall's foot, takes the lowest. ``h`` is the camera height (m).
    """
    floor = [i for i, c in enumerate(cands) if not c.ceiling]
    if len(floor) < 2 or orient is None:
        return cands
    samples, labels = orient
    down = (samples[:, 2] < 0) & (labels > 0)
    S, labels_down = samples[down], labels[down]
    on_floor = S[:, :2] * (h / -S[:, 2])[:, None]  # (a, b) where each direction meets the floor
    weight = {}
    for axis in (0, 1):  # a wall along a (b = offset, labelled 3 on the map) or along b (2)
        wall_label = 3 if axis == 0 else 2
        for sign in (1.0, -1.0):
            mine = [i for i in floor if cands[i].axis == axis and cands[i].offset * sign > 0]
            if len(mine) < 2:
                continue
            perp = on_floor[:, 1 - axis] * sign
            ahead = perp > 0
            az = np.arctan2(on_floor[ahead, axis], perp[ahead])  # from the wall's normal
            perp, lab = perp[ahead], labels_down[ahead]
            d = np.array([abs(cands[i].offset) for i in mine])
            w = np.array([cands[i].weight for i in mine], np.float64)
            a0 = np.arctan2([cands[i].lo for i in mine], d)
            a1 = np.arctan2([cands[i].hi for i in mine], d)
            span = np.maximum(a1 - a0, 1e-9)
            tol = np.maximum(config.merge_m, config.merge_rel * d)
            left = _lowest_weights(
                np.ascontiguousarray(perp, np.float64),
                np.ascontiguousarray(az, np.float64),
                np.ascontiguousarray(lab, np.int64),
                d.astype(np.float64),
                tol.astype(np.float64),
                a0,
                a1,
                w,
                span,
                wall_label,
            )
            for u, i in enumerate(mine):
                if not np.isnan(left[u]):  # a nearer line contradicts it
                    weight[i] = int(round(left[u]))
    if not weight:
        return cands
    return [
        _Candidate(c.axis, c.offset, c.lo, c.hi, weight[i], c.ceiling, c.line, c.seen)
        if i in weight
        else c
        for i, c in enumerate(cands)
        if weight.get(i, 1) > 0
    ]


def _refine_ceiling(cands, box, c: float, config: LayoutConfig) -> float:
    """The ceiling height (above the camera, m) that the upper lines on the walls of ``box``
    (placed by the floor lines) give, each ``wall distance / its offset per unit of c``: their
    weighted median in log; ``c`` when no upper line is on a wall."""
    logs, weights = [], []
    for side, d in enumerate(box):
        if not math.isfinite(d):
            continue
        axis = 1 if side < 2 else 0
        sign = 1.0 if side % 2 == 0 else -1.0
        tol = max(config.merge_m, config.merge_rel * d)
        for x in cands:
            if x.ceiling and x.axis == axis and x.offset * sign > 0:
                if abs(abs(x.offset) * c - d) < tol:
                    logs.append(math.log(d / abs(x.offset)))
                    weights.append(x.weight)
    if not logs:
        return c
    order = np.argsort(logs)
    cw = np.cumsum(np.asarray(weights, np.float64)[order])
    return float(math.exp(logs[order[int(np.searchsorted(cw, 0.5 * cw[-1]))]]))


def _ceiling_prior(ceilings: np.ndarray, h: float, config: LayoutConfig) -> np.ndarray:
    """(K,): the log-normal prior on the ceiling's height above the floor, ``h + ceilings``, as a
    share of the evidence: ``-w z^2 / 2``, ``z = ln(H / ceiling_prior_m) / ceiling_prior_log_sd``.

    Interior ceilings are mostly 2.4-3.0 m (building codes ask for 2.1-2.5 m at least); the
    prior only decides between hypotheses the lines support about as well.
    """
    z = np.log((h + np.asarray(ceilings)) / config.ceiling_prior_m) / config.ceiling_prior_log_sd
    return -config.ceiling_prior_weight * 0.5 * z**2


def _ceiling_hypotheses(cands, h: float, config: LayoutConfig) -> tuple[np.ndarray, bool]:
    """The heights above the camera (m) of the walls' upper lines worth trying, and whether the
    upper candidates place walls.

    A known ceiling height is tried, and a lower level of the walls' upper lines when the lines
    say so (:func:`_upper_line_level`). Otherwise the ratio of a floor and a ceiling
    candidate on the same side is the ceiling of a wall seen at both its boundaries: the
    heaviest ratios (4 % bins) between ``min_ceiling_m`` and ``max_ceiling_m`` above the floor
    are tried. Without such a pair the ceiling is not observable and only floor candidates
    place walls; the grid then only sets where the ceiling begins.
    """
    known = config.ceiling_height_m
    lo, hi = config.min_ceiling_m - h, config.max_ceiling_m - h
    if known is not None:
        lo, hi = min(lo, known - h), max(hi, known - h)
    ratios, weights = [], []
    for side in range(4):
        axis = 1 if side < 2 else 0
        sign = 1.0 if side % 2 == 0 else -1.0
        mine = [x for x in cands if x.axis == axis and x.offset * sign > 0]
        floors = sorted((x for x in mine if not x.ceiling), key=lambda x: -x.weight)
        ceilings = sorted((x for x in mine if x.ceiling), key=lambda x: -x.weight)
        for f in floors[: config.per_side]:
            for g in ceilings[: config.per_side]:
                r = f.offset / g.offset
                if lo <= r <= hi:
                    ratios.append(r)
                    weights.append(min(f.weight, g.weight))
    if known is not None:
        return _upper_line_level(ratios, weights, max(known - h, 0.05), config), True
    if not ratios:
        return np.array([c for c in CEILING_GRID if lo <= c <= hi] or [max(lo, 0.05)]), False
    bins = np.round(np.log(ratios) / 0.04)
    keys, inverse = np.unique(bins, return_inverse=True)
    mass = np.bincount(inverse, weights=weights)
    top = np.argsort(-mass)[: config.max_ceilings]
    logr, w = np.log(ratios), np.asarray(weights, np.float64)
    return np.array([np.exp(np.average(logr, weights=(inverse == t) * w)) for t in top]), True


def _upper_line_level(ratios, weights, c: float, config: LayoutConfig) -> np.ndarray:
    """The levels (above the camera, m) to try for the walls' upper lines when the ceiling is
    known to be ``c``: ``c`` and, when the floor/upper pairs of the sides (``ratios``, their
    ``weights``) agree on one lower level (4 % bins) more than on ``c``, that level too; the
    ceiling step of :func:`_best_box` chooses.

    Why: the highest horizontal line seen on a wall is its ceiling boundary only when that is in
    view; in a narrow corridor it is above the mirror's field (a 2.5 m ceiling 1.1 m away is
    34 deg up) and the line is a cable trunking or a cornice under it. Taken at ``c`` it would put
    the wall ``c / level`` times too far. Levels above ``c`` are impossible and not tried.
    """
    if not ratios:
        return np.array([c])
    r, w = np.asarray(ratios), np.asarray(weights, np.float64)
    tol = config.merge_rel
    at_c = w[np.abs(np.log(r / c)) < tol].sum()
    below = r < c * (1 - tol)
    if not below.any():
        return np.array([c])
    bins = np.round(np.log(r[below]) / 0.04)
    keys, inverse = np.unique(bins, return_inverse=True)
    mass = np.bincount(inverse, weights=w[below])
    t = int(np.argmax(mass))
    if mass[t] <= at_c:
        return np.array([c])
    return np.array([c, np.exp(np.average(np.log(r[below]), weights=(inverse == t) * w[below]))])


def _best_box_at(
    cands,
    B,
    cls,
    h: float,
    ceilings: np.ndarray,
    observed: bool,
    config,
    walls_from_ceiling: bool | None = None,
    prior: np.ndarray | None = None,
    orient=None,
    corners: bool = False,
):
    """:func:`_best_box` over the given ceilings: the upper candidates count in the boundary term
    if ``observed``, and place walls if ``walls_from_ceiling`` (default: ``observed``);
    ``prior`` (K,) is added to every box of its ceiling; ``orient`` (the samples and labels of
    :func:`_orientation_evidence`, or None) adds the orientation term; ``corners`` adds the
    walls out of view that their corners place (:func:`_corner_walls`; not in the ceiling
    step, which scores the floor lines' boxes). The score returned leaves the orientation term
    out (it is the consistency's numerator)."""
    if walls_from_ceiling is None:
        walls_from_ceiling = observed
    if walls_from_ceiling:
        dist = np.stack(
            [[_side_distances(cands, s, c, True, config) for s in range(4)] for c in ceilings]
        )
    else:  # the floor lines' walls do not depend on the ceiling
        one = np.stack([_side_distances(cands, s, 1.0, False, config) for s in range(4)])
        dist = np.repeat(one[None], len(ceilings), axis=0)
    placed_by = {}
    if corners and config.corner_walls > 0:
        dist, placed_by = _corner_walls(dist, B, cls, h, config)
    if corners and config.rim_walls > 0:
        dist = _rim_walls(dist, B, cls, h, config, placed_by)
    # the distances are packed before their inf padding: one inf (an open side) is enough
    n_open = int((~np.isfinite(dist)).sum(axis=2).min())
    dist = np.ascontiguousarray(dist[:, :, : dist.shape[2] - max(n_open - 1, 0)])
    K, _, N = dist.shape
    weights = np.ones(len(B))
    q = {}
    for sa, ia in ((1.0, 0), (-1.0, 1)):
        for sb, ib in ((1.0, 2), (-1.0, 3)):
            out = np.zeros((K, N, N))
            _quadrant_scores(
                B, cls, weights, sa, sb, dist[:, ia].copy(), dist[:, ib].copy(), ceilings, h, out
            )
            q[ia, ib] = out
    om = _orientation_tables(orient, dist, ceilings, h, len(B), config)
    if om is not None:
        for key in q:
            q[key] = q[key] + om[key]
    # boundary support: a candidate line on a side's wall is explained as its boundary; with
    # the ceiling estimated, an upper line on a wall a floor line measures too, or where the
    # wall's floor boundary is out of view
    rim = _rim_distance(B, h) if config.ceiling_height_m is None else None
    sup = np.stack(
        [
            _boundary_support(cands, s, dist[:, s], ceilings, observed, config, rim)
            for s in range(4)
        ],
        axis=1,
    )
    sup *= config.boundary_weight * len(B) / max(sum(x.weight for x in cands), 1)
    if prior is not None:
        sup[:, 0] += np.asarray(prior, np.float64)[:, None]
    k, i0, i1, j0, j1 = _argmax_box(q, sup)
    while placed_by:  # a wall its corner places stands only with the wall of that corner
        idx = (i0, i1, j0, j1)
        wrong = [
            s
            for s in range(4)
            if (k, s, idx[s]) in placed_by
            and not any(
                abs(dist[k, t, idx[t]] - d) < max(config.merge_m, config.merge_rel * d)
                for t, d in placed_by[k, s, idx[s]]
            )
        ]
        if not wrong:
            break
        for s in wrong:
            sup[k, s, idx[s]] = -np.inf
        k, i0, i1, j0, j1 = _argmax_box(q, sup)
    score = (
        q[0, 2][k, i0, j0]
        + q[0, 3][k, i0, j1]
        + q[1, 2][k, i1, j0]
        + q[1, 3][k, i1, j1]
        + sup[k, 0, i0]
        + sup[k, 1, i1]
        + sup[k, 2, j0]
        + sup[k, 3, j1]
    )
    box = (dist[k, 0, i0], dist[k, 1, i1], dist[k, 2, j0], dist[k, 3, j1])
    score = float(score)
    if om is not None:  # the consistency's numerator is the edge and boundary terms alone
        score -= float(
            om[0, 2][k, i0, j0] + om[0, 3][k, i0, j1] + om[1, 2][k, i1, j0] + om[1, 3][k, i1, j1]
        )
    return tuple(float(d) for d in box), score, float(ceilings[k])


def _corner_walls(dist: np.ndarray, B: np.ndarray, cls: np.ndarray, h: float, config):
    """``dist`` (K, 4, N) with, per ceiling and side, up to ``corner_walls`` more distances:
    walls whose floor boundary is out of view, placed by a corner; and which adjacent wall
    places each, ``{(k, side, slot): [(adjacent side, its distance), ...]}``.

    A wall nearer than the floor's lowest ray reaches (the rim: ``h / tan`` of the lowest
    elevation the edge pixels ``B`` show) has no wall-floor boundary in view, and its
    wall-ceiling boundary is above the mirror's field too in a small room, so no candidate
    line places it and the box search would give the room beyond the next line seen (a floor
    line through a door, a rug's edge). Its distance is still fixed by a corner: a Manhattan
    box's corner azimuths fix its shape up to scale (Lee, Hebert, Kanade 2009's corner
    reasoning; Zhang et al.'s PanoContext), and the vertical line standing at the junction of
    two walls gives the corner's azimuth; with the adjacent wall's distance ``d`` from its own
    boundary (floor or ceiling line, whichever is in view) the corner at azimuth ``(u, v)``
    (the wall's normal and the adjacent wall's normal coordinates of the vertical line's
    bearing) places the wall at ``d |u| / |v|``. Tried only where that corner's foot is
    nearer than the rim (else its boundary would be in view), beyond ``min_wall_m`` and not
    within the merge tolerance of a distance already tried; the strongest (vertical-line
    pixels at the corner's azimuth, 1-deg bins) first. Such a wall has no boundary term and
    no coverage in the confidence (it is not measured by a boundary line), and
    :func:`_best_box_at` keeps it only in a box with the adjacent wall that placed it.
    """
    V = B[cls == VERTICAL]
    if not len(V):
        return dist, {}
    lowest = math.asin(min(max(-float(B[:, 2].min()), 1e-6), 1.0))
    rim = h / math.tan(lowest)
    _, inverse = np.unique(
        np.round(np.arctan2(V[:, 1], V[:, 0]) / math.radians(1.0)), return_inverse=True
    )
    weight = np.bincount(inverse)
    uv = np.stack([np.bincount(inverse, V[:, i]) for i in (0, 1)], axis=1)  # mean direction
    uv = uv[np.argsort(-weight, kind="stable")]  # the strongest corners first
    K, _, N = dist.shape
    M = config.corner_walls
    out = np.full((K, 4, N + M), np.inf)
    out[:, :, :N] = dist
    placed_by: dict = {}
    for k in range(K):
        if k and np.array_equal(dist[k], dist[k - 1]):  # the floor lines' walls, every c
            out[k] = out[k - 1]
            placed_by.update({(k, s, i): by for (kk, s, i), by in placed_by.items() if kk == k - 1})
            continue
        for side in range(4):
            n, sign = (0 if side < 2 else 1), (1.0 if side % 2 == 0 else -1.0)
            own, other = uv[:, n] * sign, uv[:, 1 - n]  # along the side's normal, the other's
            tried = [float(d) for d in dist[k, side] if math.isfinite(d)]
            n_found = len(tried)
            proposals = []  # (corner rank, the wall's rank, x, adjacent side, its distance)
            for t in (2, 3) if n == 0 else (0, 1):
                d = dist[k, t][np.isfinite(dist[k, t])]
                at = (own > 0) & (other * (1.0 if t % 2 == 0 else -1.0) > 0)
                if not len(d) or not at.any():
                    continue
                rank = np.flatnonzero(at)
                x = d[None, :] * (own[rank] / np.abs(other[rank]))[:, None]  # (corners, walls)
                ok = (x >= config.min_wall_m) & (np.hypot(x, d[None, :]) < rim)
                for i, j in zip(*np.nonzero(ok), strict=True):
                    proposals.append((int(rank[i]), int(j), float(x[i, j]), t, float(d[j])))
            for *_, x, t, d in sorted(proposals):  # the strongest corners and walls first
                near = [
                    i
                    for i, f in enumerate(tried)
                    if abs(x - f) < max(config.merge_m, config.merge_rel * f)
                ]
                if near:  # tried already; a corner wall may have several corners
                    if near[0] >= n_found:
                        placed_by[k, side, near[0]].append((t, d))
                    continue
                if len(tried) - n_found < M:
                    placed_by[k, side, len(tried)] = [(t, d)]
                    tried.append(x)
            out[k, side, : len(tried)] = tried
    return out, placed_by


def _rim_distance(B: np.ndarray, h: float) -> float:
    """The floor's nearest distance in view, m: ``h / tan`` of the lowest elevation the edge
    pixels ``B`` (layout frame) show (the mirror's lowest ray, as the lines see it); inf
    without pixels below the horizon."""
    if not len(B) or float(B[:, 2].min()) >= 0:
        return math.inf
    return h / math.tan(math.asin(min(-float(B[:, 2].min()), 1.0)))


def _rim_walls(
    dist: np.ndarray, B: np.ndarray, cls: np.ndarray, h: float, config, placed_by=None
) -> np.ndarray:
    """``dist`` (K, 4, N) with, per ceiling and side, up to ``rim_walls`` more distances: walls
    nearer than the rim whose corners show no vertical line, bounded by the vertical surfaces
    that hide the floor at the rim.

    A vertical line whose lowest pixel is at the lowest elevation the edge pixels show (within
    ``rim_tol_deg``: its foot is cut by the mirror's field) stands nearer than the rim (``h /
    tan`` of that elevation) at its azimuth: there the floor is not seen, something vertical
    is in front of it (Lee, Hebert, Kanade 2009's occlusion reasoning: a surface hides what is
    behind it). A room's wall at that azimuth is then at most at the rim: the distance at which
    the wall of a side meets the rim's ray there, ``rim |u|`` (``u`` the line's horizontal
    direction along the side's normal). Tried per side for the strongest such lines (their
    pixels), not within the merge tolerance of a distance tried already; the box score decides
    (a line of furniture in front of a farther wall makes the bound wrong, and the edge term
    sees it). Such a wall has no boundary term and no coverage in the confidence: it is an
    upper bound, not a measurement.

    ``placed_by`` (:func:`_corner_walls`'s ``{(k, side, slot): [(adjacent side, distance),
    ...]}``, changed in place): a bound within the merge tolerance of a distance tried already
    is not tried again, and when that distance is a corner wall, its key is removed: the corner
    wall then stands with any adjacent wall, as the rim's bound does. :func:`_best_box_at`
    keeps a corner wall only in a box with the adjacent wall that placed it; without this a
    rim bound merged into a corner wall lost its own standing (pano_14 through helmet-640
    with the ceiling given: the rim's 1.42 m merged into a corner wall at 1.36 m that stood
    only with an upper line's wall at 0.67 m, and the box took the next room's wall at 4.58 m;
    ``docs/layout.md``, "A known ceiling, room by room").
    """
    V = B[cls == VERTICAL]
    rim = _rim_distance(B, h)
    placed_by = {} if placed_by is None else placed_by
    if not len(V) or not math.isfinite(rim):
        return dist
    lowest = math.atan(h / rim)
    el = np.arcsin(np.clip(V[:, 2], -1.0, 1.0))
    _, inverse = np.unique(
        np.round(np.arctan2(V[:, 1], V[:, 0]) / math.radians(1.0)), return_inverse=True
    )
    weight = np.bincount(inverse)
    reach = np.full(len(weight), np.inf)
    np.minimum.at(reach, inverse, el)
    at_rim = reach <= -lowest + math.radians(config.rim_tol_deg)
    if not at_rim.any():
        return dist
    uv = np.stack([np.bincount(inverse, V[:, i]) for i in (0, 1)], axis=1)
    uv /= np.maximum(np.linalg.norm(uv, axis=1), 1e-12)[:, None]
    order = [i for i in np.argsort(-weight, kind="stable") if at_rim[i]]
    K, _, N = dist.shape
    M = config.rim_walls
    out = np.full((K, 4, N + M), np.inf)
    out[:, :, :N] = dist
    for k in range(K):
        for side in range(4):
            n, sign = (0 if side < 2 else 1), (1.0 if side % 2 == 0 else -1.0)
            tried = [float(d) for d in out[k, side] if math.isfinite(d)]
            n_found = len(tried)
            for i in order:
                x = rim * uv[i, n] * sign
                if x < config.min_wall_m or len(tried) - n_found >= M:
                    continue
                near = [
                    j
                    for j, f in enumerate(tried)
                    if abs(x - f) < max(config.merge_m, config.merge_rel * f)
                ]
                for j in near:  # a corner wall the rim bounds as well stands alone
                    placed_by.pop((k, side, j), None)
                if near:
                    continue
                tried.append(x)
            out[k, side, : len(tried)] = tried
    return out


def _argmax_box(q: dict, sup: np.ndarray) -> tuple[int, int, int, int, int]:
    """(k, +a, -a, +b, -b) indices of the best box: the maximum over every combination of
    ``q[ia, ib][k, i, j]`` (the quadrant tables, :func:`_best_box_at`) summed over the four
    quadrants plus ``sup[k, side, i]``. The two a-sides meet only through the b-sides, so for
    each (k, +b, -b) each a-side is maximised alone: K N^3, not K N^4 (exact; ties may resolve
    to another of the equal boxes)."""
    pos = q[0, 2][:, :, :, None] + q[0, 3][:, :, None, :] + sup[:, 0, :, None, None]
    neg = q[1, 2][:, :, :, None] + q[1, 3][:, :, None, :] + sup[:, 1, :, None, None]
    i0, i1 = pos.argmax(axis=1), neg.argmax(axis=1)  # (K, NB, NB)
    rest = (
        np.take_along_axis(pos, i0[:, None], axis=1)[:, 0]
        + np.take_along_axis(neg, i1[:, None], axis=1)[:, 0]
        + sup[:, 2, :, None]
        + sup[:, 3, None, :]
    )
    k, j0, j1 = np.unravel_index(int(np.argmax(rest)), rest.shape)
    return int(k), int(i0[k, j0, j1]), int(i1[k, j0, j1]), int(j0), int(j1)


def _orientation_tables(orient, dist: np.ndarray, ceilings, h: float, n_edges: int, config):
    """Per quadrant ``(ia, ib)``, (K, N, N): the orientation term of every box of ``dist``
    (K, 4, N) (Lee, Hebert, Kanade 2009: the share of the orientation map's labelled directions
    whose orientation the box's surface there has), scaled to ``orientation_weight`` times the
    ``n_edges`` edge pixels of the edge term; None without labelled directions or weight."""
    if orient is None or config.orientation_weight <= 0:
        return None
    samples, labels = orient
    n = int(np.count_nonzero(labels))
    if n == 0:
        return None
    K, _, N = dist.shape
    scale = config.orientation_weight * n_edges / n
    out = {}
    for sa, ia in ((1.0, 0), (-1.0, 1)):
        for sb, ib in ((1.0, 2), (-1.0, 3)):
            t = np.zeros((K, N, N))
            _orientation_quadrant_scores(
                samples, labels, sa, sb, dist[:, ia].copy(), dist[:, ib].copy(), ceilings, h, t
            )
            out[ia, ib] = t * scale
    return out


def _boundary_support(
    cands, side: int, distances, ceilings, observed: bool, config, rim: float | None = None
):
    """(K, N): edge pixels of the candidates on the wall of ``side`` at each of the distances
    ``distances`` (K, N) tried at ceiling ``ceilings[k]``.

    ``rim`` (m; None: off) pairs the boundaries: an upper candidate counts in full on a wall
    only where a floor candidate is on it too (a wall seen at both its boundaries, the floor
    line metric from the camera height and the upper one at the same distance through the
    ceiling's height: Flint et al.'s pairing of a wall's floor and ceiling boundaries,
    PanoContext's walls of both); on a wall with no floor line, only for the part of its
    extent under which the floor boundary is out of view (nearer than ``rim``, the floor's
    nearest distance in view: there no floor line can pair it). :func:`_best_box_at` pairs
    them when the ceiling is estimated: an upper line then measures a wall only through the
    estimate, and alone, a cable trunking's lip, a ceiling tray's rails or a door's lintel
    read at it put walls where there are none (``docs/layout.md``, "Corridors, frame by
    frame").
    """
    axis = 1 if side < 2 else 0
    sign = 1.0 if side % 2 == 0 else -1.0
    mine = [
        x for x in cands if x.axis == axis and x.offset * sign > 0 and (observed or not x.ceiling)
    ]
    distances = np.asarray(distances, np.float64)
    if not mine:
        return np.zeros(distances.shape)
    offset = np.array([abs(x.offset) for x in mine])
    upper = np.array([x.ceiling for x in mine])
    w = np.array([x.weight for x in mine], np.float64)
    c = np.asarray(ceilings, np.float64)[:, None]
    d = np.where(upper, offset * c, offset)  # (K, M)
    tol = np.maximum(config.merge_m, config.merge_rel * distances)  # (K, N)
    hit = np.abs(distances[:, :, None] - d[:, None, :]) < tol[:, :, None]
    if rim is None or not upper.any():
        return hit @ w
    floor = hit[:, :, ~upper] @ w[~upper]
    # the share of each upper line's extent (K, U) over which the floor boundary of the wall
    # at each distance (K, N) is out of view: |t| < sqrt(rim^2 - d^2) along the wall
    on, wu = hit[:, :, upper], w[upper]
    lo = np.array([x.lo for x in mine if x.ceiling]) * c  # (K, U), m
    hi = np.array([x.hi for x in mine if x.ceiling]) * c
    half = np.sqrt(np.maximum(rim**2 - distances**2, 0.0))[:, :, None]  # (K, N, 1)
    hidden = np.clip(np.minimum(hi[:, None], half) - np.maximum(lo[:, None], -half), 0.0, None)
    share = np.minimum(hidden / np.maximum(hi - lo, 1e-9)[:, None], 1.0)  # (K, N, U)
    return floor + np.where(floor > 0, on @ wu, (on * share) @ wu)


def _support(cands, box, ceiling: float, config: LayoutConfig) -> list[list[_Candidate]]:
    """Per side, the candidates on its wall (distance within the tolerance)."""
    out = []
    for side, d in enumerate(box):
        axis = 1 if side < 2 else 0
        sign = 1.0 if side % 2 == 0 else -1.0
        tol = max(config.merge_m, config.merge_rel * d) if math.isfinite(d) else 0.0
        out.append(
            [
                x
                for x in cands
                if x.axis == axis
                and x.offset * sign > 0
                and abs(abs(x.offset) * (ceiling if x.ceiling else 1.0) - d) < tol
            ]
        )
    return out


def _box_extent(box, support, ceiling: float, config: LayoutConfig) -> list[tuple[float, float]]:
    """[(a_lo, a_hi), (b_lo, b_hi)] of the floor: the walls, or on an open side the farthest
    evidence of the walls along it (within ``max_range_m``; a ceiling line's extent, per unit
    of the ceiling's height, scaled by it)."""
    out = []
    for pos, neg, along_sides in ((0, 1, (2, 3)), (2, 3, (0, 1))):
        spans = [
            (x.lo * (ceiling if x.ceiling else 1.0), x.hi * (ceiling if x.ceiling else 1.0))
            for i in along_sides
            for x in support[i]
        ]
        hi, lo = box[pos], -box[neg]
        if not math.isfinite(hi):
            hi = min(max([b for _, b in spans] + [config.min_wall_m]), config.max_range_m)
        if not math.isfinite(lo):
            lo = max(min([a for a, _ in spans] + [-config.min_wall_m]), -config.max_range_m)
        out.append((lo, hi))
    return out


def _walls(shape, cands, ceiling: float, to_xy: np.ndarray, config: LayoutConfig):
    """The walls (:class:`Wall`, output frame) of a floor shape's closed edges, their openings
    (pairs of output-frame points) and the candidate lines on them (line indices)."""
    walls, openings, used = [], [], set()
    support = edge_support(shape, cands, ceiling, config)
    for (axis, offset, lo, hi, closed), mine in zip(shape.edges(), support, strict=True):
        if not closed:
            continue
        pts = [to_xy @ _point(axis, offset, t) for t in (lo, hi)]
        walls.append(Wall(*(tuple(p) for p in pts), axis, sum(x.weight for x in mine)))
        for t0, t1 in wall_openings(axis, offset, lo, hi, cands, ceiling, config):
            openings.append(tuple(tuple(to_xy @ _point(axis, offset, t)) for t in (t0, t1)))
        used.update(x.line for x in mine)
    return walls, openings, sorted(used)


def warm_up() -> None:
    """Compile (or load from the numba cache) the layout kernel, so that the first place change
    does not wait for it (the daemon calls it before it reports ready)."""
    B = np.array([[0.6, 0.6, -0.5]])
    out = np.zeros((1, 1, 1))
    ones = np.ones((1, 1))
    _quadrant_scores(
        B, np.array([1], np.int8), np.ones(1), 1.0, 1.0, ones, ones, np.ones(1), 1.7, out
    )
    one = np.ones(1)
    _floor_before_lines(np.ones((1, 2)), np.zeros(1, np.int64), one, -one, one, one, np.zeros(1))
    flags, n0 = np.zeros(1, np.bool_), np.zeros(1, np.int64)
    _boundary_lines(
        B, n0, n0 + 1, n0, 1.7, 0.05, flags, flags.copy(), one.copy(), one.copy(), one.copy()
    )
    # the polygon's steps (pipeline.layout_shapes), tried on a room's first change too
    V = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    closed = np.ones(4, np.bool_)
    k2, now = np.array([1, 1], np.int8), np.zeros(2)
    reach = np.zeros(2)
    polygon_consistency(np.r_[B, B], k2, np.ones(2), V, closed, 1.7, 1.0, now, reach)
    M = np.array([[0.0, 2.0, -1.0, 0.0, 20.0]])
    params = np.array([0.3, 0.15, 0.05, 0.1])
    steps, gains = np.array([[0.0, -2.0, -1.0, 0.0]]), np.zeros(1)
    az = np.array([0.8, 0.8 + 2 * math.pi])
    rays = np.r_[B, B]
    step_gains(V, closed, steps, rays, k2, np.ones(2), now, reach, az, M, 1.7, 1.0, params, gains)
    stepped_polygon(V, closed, 0, -2.0, -1.0, 0.0, 0.3, np.empty((8, 2)), np.empty(8, np.bool_))
    edges = np.c_[np.zeros(1), 2.0 * one, -one, one, one]
    wall_coverage(edges, edges, M, 1.7, 1.0, -0.7, 0.4, 0.15, 0.05, 0.05)
    # the orientation map and its term (:func:`_orientation_evidence`)
    cls = np.array([1], np.int8)
    labels = np.zeros(1, np.int8)
    _orientation_map(B, np.array([0, 1], np.int64), cls, B, cls, B, 0.05, 0.02, labels)
    _orientation_quadrant_scores(B, labels, 1.0, 1.0, ones, ones, np.ones(1), 1.7, out)
    # the ceiling step's floor lines, the lowest of their walls (:func:`_lowest_on_wall`)
    _lowest_weights(one, one, np.ones(1, np.int64), 2 * one, 0.1 * one, -one, one, one, 2 * one, 3)


def polygon_iou(p: np.ndarray, q: np.ndarray, resolution_m: float = 0.02) -> float:
    """IoU of two simple polygons (K, 2) m, rasterised on a ``resolution_m`` grid."""
    import cv2

    p, q = np.asarray(p, np.float64), np.asarray(q, np.float64)
    lo = np.minimum(p.min(0), q.min(0)) - 2 * resolution_m
    hi = np.maximum(p.max(0), q.max(0)) + 2 * resolution_m
    size = np.ceil((hi - lo) / resolution_m).astype(int) + 1
    if size.prod() > 4e7:
        raise ValueError(f"polygons too large to compare at {resolution_m} m")
    masks = []
    for poly in (p, q):
        m = np.zeros((size[1], size[0]), np.uint8)
        pts = np.round((poly - lo) / resolution_m * 16).astype(np.int32)
        cv2.fillPoly(m, [pts], 1, lineType=cv2.LINE_8, shift=4)
        masks.append(m.astype(bool))
    union = np.logical_or(*masks).sum()
    return float(np.logical_and(*masks).sum() / union) if union else 0.0


__all__ = [
    "CEILING_GRID",
    "SIDES",
    "Layout",
    "LayoutConfig",
    "LayoutEvidence",
    "Wall",
    "floor_frame",
    "layout_evidence",
    "layout_from_evidence",
    "polygon_iou",
    "recover_layout",
    "warm_up",
]

"""The layout from the evidence of several frames of one place (issue 17 item 2: "stable").

Why one frame is not stable. The box search (:mod:`pipeline.layout`) takes the argmax of a
score that counts edge pixels. On a real room seen by a camera that does not move, 2 grey levels
of sensor noise change which edge pixels pass the thresholds, so a boundary line breaks into
other pieces, a short piece falls under ``min_line_pixels`` or another line's piece takes its
place among the ``per_side`` strongest candidates. Both the hypotheses tried and their scores
move: on pano_24 (helmet-640) the box with the ceiling line's wall at 1.1 m beats the one with a
floor line's wall at 0.7 m by 25 +- 8 edge pixels (of about 1900) over ten frames, and by -6 on
one: the two are the two ends of a near tie whose margin is about three times the score's own
frame-to-frame noise, and one frame in ten falls on the other side (a side 11 % short). With
the ceiling estimated, its height (a weighted median over a few upper lines) also jumps between
their ratios and scales every wall an upper line places (pano_24's b side: 2.48 m at 0.80 m
above the camera, 2.93 m at 0.90 m). A constant margin would hide it on these rooms only; the
noise itself has to go, and what is given must not follow each draw (:class:`RoomLayout`).

Method (the multi-view layout of Flint, Murray and Reid, "Manhattan scene understanding using
monocular, stereo, and 3D features", 2011, and the sequential propagation of Lopez-Nicolas,
Omedes and Guerrero, "Spatial layout recovery from a single omnidirectional image and its
matching-free sequential propagation", 2014): the hypotheses are scored on the evidence of
the frames since the place changed (a bounded window), each frame's evidence moved into the
current frame by the odometry's pose, and the unchanged box search runs on the sum:

- **Pixels.** The box score is a sum over edge pixels, so the score of a box on several frames
  is the sum of its per-frame scores (Flint et al.'s sum of per-view log-likelihoods) when the
  frames' pixels are scored together: their bearings are turned into the current frame's
  layout axes by the relative rotation (and their line classes swapped where the two frames'
  vanishing points name the horizontal directions the other way round). A ray is intersected
  with the box from the current camera's centre, so a past frame is fused only while its camera
  is within ``max_shift_m`` of the current one. Static: exact; the pixels are thinned to one
  frame's ``max_evidence``, so the search costs what one frame's does.
- **Candidates.** Each frame's wall candidates (its boundary lines) are moved exactly: their
  axis and sign by the rotation, their offset and extent by the translation (an upper line's
  offset, per unit of the ceiling's height, by the translation over the known ceiling, else
  the prior's median; within ``max_shift_m`` the difference is centimetres). The same boundary
  line seen in several frames is one candidate (matched within the merge tolerance, at most one
  piece per frame: distinct lines of one frame stay distinct), at its weighted mean offset, its
  extent the hull of its pieces, its weight the mean per frame (a line seen in one frame of
  five counts a fifth). So a line that fragments differently each frame keeps its weight, and
  the hypotheses tried are those of the window's lines, not of one frame's draw. The box search
  takes the hull (a wall hidden between two pieces is the same wall); the coverage counts the
  stretches the pieces saw and the gaps between them that no other wall stands in front of
  (:attr:`pipeline.layout._Candidate.seen`, :func:`pipeline.layout._hidden_stretches`).

The search (ceiling step, box, L-shape, confidence) is :func:`pipeline.layout.layout_from_evidence`
unchanged; the fused layout is in the current frame (origin below the current camera). The
front end (:meth:`pipeline.frontend.FrontEnd.layout`) runs it a window after the place change
and gives it when it differs from the layout given by more than the layout's own resolution.

Not done: past frames beyond ``max_shift_m`` (their rays would need scoring from their own
centres, a kernel change), and the vertical motion (the camera height is the configured one).
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass, replace

import numpy as np

from pipeline.geometry import floor_size
from pipeline.kernels.layout_fusion import merge_pieces
from pipeline.layout import (
    Layout,
    LayoutConfig,
    LayoutEvidence,
    _Candidate,
    layout_from_evidence,
    stretches,
)
from pipeline.tunables import check_ranges, tunable


@dataclass(frozen=True)
class FusionConfig:
    """Tunables of the layout's fusion over frames (``[layout_fusion]``).

    Attributes
    ----------
    window
        Frames fused at most: the last ones of the place (5; at the daemon's frame rate a
        fraction of a second). 1: no fusion (the layout of the place change only).
    max_shift_m
        A past frame is fused while its camera is within this of the current one, m (0.5: on
        the simulator's moving stretch, building 1 frames 0-32 at 10 fps with the odometry's
        poses, mean IoU 0.64 per frame, 0.72 fused within 0.15 m, 0.76 within 0.5 m; an upper
        line moved over the prior's ceiling is off by the shift times the ceiling's error,
        about 15 %: under ``[layout] merge_m`` up to about 1 m).
    max_turn_deg
        A past frame is fused only when its layout axes, turned by the odometry, lie within this
        of the current frame's (up to the Manhattan directions' swaps), degrees (10): else the
        two frames' vanishing points disagree about the walls.
    max_blur_deg, exposure_s
        A place change is laid out on a frame whose image moved at most ``max_blur_deg``
        during its exposure: the gyro's fastest angular speed near the frame's time times the
        exposure the camera reports (``hal.types.Frame.exposure_s``), else ``exposure_s``,
        assumed (:meth:`pipeline.frontend.FrontEnd.blur_deg`). A change whose frame is blurred
        is laid out on the first sharp frame of the place (its one-frame layout is what the
        wearer hears with the word). The window's frames are fused whatever their blur
        (several frames outweigh one smeared). 1.26 deg: a box blur of that length has the
        spread of the Gaussian the line detector blurs with anyway (``[lines] canny_sigma``
        1 px at the working pixel angle 0.365 deg, times sqrt 12). 0.033 s: the frame period
        at 30 frames/s, the longest exposure auto-exposure reaches indoors, for a camera that
        does not report its own (V4L2); 0: such a camera's frames are never blurred.
        Measured on the real rooms blurred by a yaw (``omnihelm eval real --yaw-blur``) and on
        the simulator's walks (``docs/layout.md``).
    """

    window: int = tunable(5, ge=1)
    max_shift_m: float = tunable(0.5, ge=0)
    max_turn_deg: float = tunable(10.0, gt=0, lt=45)
    max_blur_deg: float = tunable(1.26, gt=0)
    exposure_s: float = tunable(0.033, ge=0)

    def __post_init__(self) -> None:
        check_ranges(self)


@dataclass(frozen=True)
class _Frame:
    evidence: LayoutEvidence
    R_wc: np.ndarray  # (3, 3) camera -> world
    t_wc: np.ndarray  # (3,) camera centre, world, m


def _pose(pose) -> tuple[np.ndarray, np.ndarray]:
    if pose is None:  # a camera that does not move
        return np.eye(3), np.zeros(3)
    T = np.asarray(pose, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ValueError(f"pose: expected a finite (4, 4) T_world_cam, got shape {T.shape}")
    return T[:3, :3], T[:3, 3]


def move(
    frame: _Frame,
    current: _Frame,
    config: FusionConfig,
    layout: LayoutConfig,
) -> tuple[list[_Candidate], tuple[np.ndarray, np.ndarray]] | None:
    """``frame``'s candidates in ``current``'s layout frame (see the module docstring), or None
    when it cannot be fused (no axes, too far, axes that disagree).
    Candidates of another frame than ``current`` get ``line`` -1."""
    ev, cur = frame.evidence, current.evidence
    if ev.axes is None or cur.axes is None:
        return None
    R_ck = current.R_wc.T @ frame.R_wc  # camera k -> current camera
    M = cur.axes @ R_ck @ ev.axes.T  # layout k -> current layout (rows: a, b, up)
    cos_max = math.cos(math.radians(config.max_turn_deg))
    if M[2, 2] < cos_max:
        return None
    to, sign = [], []
    for i in (0, 1):
        j = int(np.argmax(np.abs(M[:2, i])))
        if abs(M[j, i]) < cos_max:
            return None
        to.append(j)
        sign.append(1.0 if M[j, i] > 0 else -1.0)
    if to[0] == to[1]:
        return None
    q = cur.axes @ (current.R_wc.T @ (frame.t_wc - current.t_wc))  # camera k, current layout
    if math.hypot(q[0], q[1]) > config.max_shift_m:
        return None
    c_ref = ceiling_reference(layout, ev.camera_height)
    same = frame is current
    out = []
    for x in ev.candidates:
        scale = c_ref if x.ceiling else 1.0
        along, across = x.axis, 1 - x.axis  # past axes: along the wall, across it
        lo = sign[along] * x.lo + q[to[along]] / scale
        hi = sign[along] * x.hi + q[to[along]] / scale
        out.append(  # a new candidate, not dataclasses.replace: 8x faster, the same fields
            _Candidate(
                0 if to[along] == 0 else 1,
                sign[across] * x.offset + q[to[across]] / scale,
                min(lo, hi),
                max(lo, hi),
                x.weight,
                x.ceiling,
                x.line if same else -1,
                tuple(
                    sorted(
                        (
                            min(sign[along] * a, sign[along] * b) + q[to[along]] / scale,
                            max(sign[along] * a, sign[along] * b) + q[to[along]] / scale,
                        )
                        for a, b in x.seen
                    )
                ),
            )
        )
    classes = ev.classes
    if to[0] == 1:  # a and b swapped: a line along a_k runs along the current b
        classes = np.where(classes == 2, 3, np.where(classes == 3, 2, classes)).astype(np.int8)
    return out, (np.ascontiguousarray(ev.bearings @ M.T), classes)


def ceiling_reference(layout: LayoutConfig, camera_height: float) -> float:
    """The ceiling's height above the camera an upper line's offset (per unit of it) is moved
    and merged with, m: the known ceiling, else the prior's median."""
    known = layout.ceiling_height_m
    return max((known if known is not None else layout.ceiling_prior_m) - camera_height, 0.05)


def merge(
    per_frame: list[list[_Candidate]], layout: LayoutConfig, current: int, c_ref: float
) -> list[_Candidate]:
    """One candidate per boundary line of the frames ``per_frame`` (each a list in one layout
    frame; ``current`` the index of the frame whose line indices are kept; ``c_ref`` the
    ceiling's height above the camera that turns the merge tolerance, m, into an upper line's
    offset per unit of it): the heaviest piece
    first, each later one joining the candidate of its axis, side and kind within the merge
    tolerance that has no piece of its frame yet (else a new one). Offset: the weighted mean of
    its pieces; extent: their hull, and ``seen`` the stretches they cover when there are gaps
    between them; weight: their sum over the number of frames (rounded, at least 1); line: the
    current frame's piece's, else -1. The loop over the pieces is the
    kernel :func:`pipeline.kernels.layout_fusion.merge_pieces`."""
    n = max(len(per_frame), 1)
    pieces = sorted(
        ((x, k) for k, cands in enumerate(per_frame) for x in cands), key=lambda p: -p[0].weight
    )
    if not pieces:
        return []
    axis = np.array([x.axis for x, _ in pieces], np.int64)
    ceiling = np.array([x.ceiling for x, _ in pieces], np.bool_)
    offset = np.array([x.offset for x, _ in pieces], np.float64)
    frame = np.array([k for _, k in pieces], np.int64)
    # an upper line's offset is per unit of the ceiling's height, and so its tolerance
    tol = np.maximum(
        np.where(ceiling, layout.merge_m / c_ref, layout.merge_m), layout.merge_rel * np.abs(offset)
    )
    group = np.empty(len(pieces), np.int64)
    out = np.empty((len(pieces), 5))
    count = merge_pieces(
        axis,
        ceiling,
        offset,
        np.array([x.lo for x, _ in pieces], np.float64),
        np.array([x.hi for x, _ in pieces], np.float64),
        np.array([x.weight for x, _ in pieces], np.float64),
        frame,
        tol,
        n,
        group,
        out,
    )
    _, first = np.unique(group, return_index=True)  # each group's first piece: axis, kind
    lines = np.full(count, -1, np.int64)
    for p in np.flatnonzero(frame == current):
        lines[group[p]] = pieces[p][0].line
    spans: list[list] = [[] for _ in range(count)]
    for (x, _), g in zip(pieces, group, strict=True):
        spans[g] += x.spans()
    return [
        _Candidate(
            int(axis[first[g]]),
            float(out[g, 2]),
            float(out[g, 3]),
            float(out[g, 4]),
            max(1, round(float(out[g, 0]) / n)),
            pieces[first[g]][0].ceiling,
            int(lines[g]),
            stretches(spans[g]),
        )
        for g in range(count)
    ]


class LayoutFusion:
    """The evidence of the last frames of one place (:class:`FusionConfig` ``window``) and its
    fusion into the current frame (module docstring).

    ``add(evidence, pose)`` after each frame of the place (``pose``: the odometry's (4, 4)
    ``T_world_cam`` of that frame, None for a camera that does not move); ``evidence()`` the
    fused :class:`pipeline.layout.LayoutEvidence` in the last frame added; ``clear()`` on a
    place change.
    """

    def __init__(self, config: FusionConfig = FusionConfig()) -> None:
        self.config = config
        self._frames: collections.deque[_Frame] = collections.deque(maxlen=config.window)
        #: frames in the last :meth:`evidence` (the others could not be moved into the last)
        self.frames_fused = 0
        #: the farthest of those frames' cameras from the last one's, m
        self.baseline_m = 0.0

    def __len__(self) -> int:
        return len(self._frames)

    def clear(self) -> None:
        self._frames.clear()

    def add(self, evidence: LayoutEvidence, pose=None) -> None:
        R, t = _pose(pose)
        self._frames.append(_Frame(evidence, R, t))

    def evidence(self, layout: LayoutConfig) -> LayoutEvidence:
        """The fused evidence in the last frame's layout frame (that frame's own when no other
        can be moved into it; :attr:`frames_fused` counts those that were), for the layout's
        settings ``layout``."""
        if not self._frames:
            raise ValueError("no frame added since the place changed")
        current = self._frames[-1]
        moved = [(f, move(f, current, self.config, layout)) for f in self._frames]
        moved = [(f, m) for f, m in moved if m is not None]
        self.frames_fused = max(len(moved), 1)
        self.baseline_m = max(
            (float(np.linalg.norm(f.t_wc - current.t_wc)) for f, _ in moved), default=0.0
        )
        if len(moved) <= 1:
            return current.evidence
        c_ref = ceiling_reference(layout, current.evidence.camera_height)
        cands = merge([m[0] for _, m in moved], layout, len(moved) - 1, c_ref)
        rays = [m[1] for _, m in moved]
        B = np.concatenate([b for b, _ in rays])
        cls = np.concatenate([c for _, c in rays])
        # thinned as one frame's are (every k-th to ``max_evidence``): the search costs what
        # one frame's does
        k = max(1, math.ceil(len(B) / layout.max_evidence))
        return replace(
            current.evidence,
            candidates=cands,
            bearings=np.ascontiguousarray(B[::k]),
            classes=np.ascontiguousarray(cls[::k]),
        )


class RoomLayout:
    """The layout of the place the wearer is in, over its frames: what the front end gives.

    ``change(...)`` on the frame whose announced place changed: the window is cleared and that
    frame's layout is given (at once, as before fusion). ``frame(...)`` on each later frame of
    the same place: its evidence joins the window; every ``window`` frames the fused layout of
    the window is computed and given (returned) when it differs from the one given
    (:func:`same_layout`: more than the layout's own resolution) and it rests on more frames
    than the one given, or the previous fused one agrees with it (two independent windows: a
    near tie of the box score that one window puts on the other side is not given, nor is the
    wearer told of every flip); and, when the window's cameras stood within the layout's
    resolution of the last one's (``merge_m``: a wearer standing still), it is at least as
    confident as the one given. Such a window saw one view again, with other noise: the
    confidence is the chance that a layout is right (issue 17), and a less confident one is
    likelier wrong than the one held. A window that moved saw the room from other places, and
    its frames outweigh the confidence (the simulator's walks: a change's confident layout
    that its window mends). Else None.

    Attributes
    ----------
    given
        The layout last given (None before the first change).
    frames_given
        The frames it was fused from.
    fused
        The last fused layout computed (given or not), None before one.
    runs
        Box searches run since the last :meth:`reset`.
    """

    def __init__(self, config: FusionConfig = FusionConfig()) -> None:
        self.config = config
        self.fusion = LayoutFusion(config)
        self.reset()

    def reset(self) -> None:
        """Forget the place (a new session or another room)."""
        self.fusion.clear()
        self.given: Layout | None = None
        self.frames_given = 0
        self.fused: Layout | None = None
        self.runs = 0
        self._since = 0
        self._pending: Layout | None = None

    def change(self, evidence: LayoutEvidence, lines, pose, layout: LayoutConfig, clock) -> Layout:
        """The layout of the place change's frame (``lines``: the frame's, for the boundary
        pixels; ``pose``: its (4, 4) ``T_world_cam`` or None)."""
        self.fusion.clear()
        self.fusion.add(evidence, pose)
        self._since, self._pending = 1, None
        self.given = layout_from_evidence(evidence, lines, config=layout, clock=clock)
        self.frames_given = 1
        self.runs += 1
        return self.given

    def frame(self, evidence: LayoutEvidence, lines, pose, layout: LayoutConfig, clock):
        """A later frame of the same place: its evidence added; the refined layout when one is
        given on this frame (class docstring), else None."""
        if self.given is None:  # no place change yet
            return None
        self.fusion.add(evidence, pose)
        self._since += 1
        if self.config.window < 2 or self._since % self.config.window:
            return None
        evidence = self.fusion.evidence(layout)
        fused = layout_from_evidence(evidence, lines, config=layout, clock=clock)
        self.fused = fused
        self.runs += 1
        n = self.fusion.frames_fused
        pending, self._pending = self._pending, fused
        if same_layout(fused, self.given, layout):
            return None
        if self.fusion.baseline_m < layout.merge_m and fused.confidence < self.given.confidence:
            return None
        if n <= self.frames_given and not same_layout(fused, pending, layout):
            return None
        self.given, self.frames_given = fused, n
        return fused


def warm_up() -> None:
    """Compile (or load from the numba cache) the fusion's kernel, so that the first fused
    search of a place does not wait for it (the front end's layout warm-up calls it)."""
    one = np.ones(1)
    merge_pieces(
        np.zeros(1, np.int64),
        np.zeros(1, np.bool_),
        one,
        -one,
        one,
        one,
        np.zeros(1, np.int64),
        one,
        1,
        np.empty(1, np.int64),
        np.empty((1, 5)),
    )


def same_layout(a: Layout | None, b: Layout | None, layout: LayoutConfig) -> bool:
    """Whether two layouts of one place are the same for the wearer within the layout's own
    resolution: both without a floor, or the same open sides, corners and each floor extent
    (along its walls, :func:`pipeline.geometry.floor_size`) within ``max(merge_m, merge_rel *
    extent)``."""
    pa = None if a is None else a.floor_polygon
    pb = None if b is None else b.floor_polygon
    if pa is None or pb is None:
        return pa is None and pb is None
    if sorted(a.open_sides) != sorted(b.open_sides) or len(pa) != len(pb):
        return False
    ea, eb = np.array(floor_size(pa)), np.array(floor_size(pb))
    tol = np.maximum(layout.merge_m, layout.merge_rel * np.maximum(ea, eb))
    return bool(np.all(np.abs(ea - eb) <= tol))


__all__ = [
    "FusionConfig",
    "LayoutFusion",
    "RoomLayout",
    "ceiling_reference",
    "merge",
    "move",
    "same_layout",
    "warm_up",
]

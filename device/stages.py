"""The pipeline's stages as the daemon drives them (:class:`device.daemon.Stage`).

One :class:`pipeline.frontend.FrontEnd` per camera does the work (its tables, the IMU's
extrinsics and gravity, the stages' objects); the three adapters here turn its per-frame steps
into events:

- ``odometry`` (every frame): :meth:`FrontEnd.odometry` -> ``pose`` events;
- ``place`` (every frame): :meth:`FrontEnd.place` -> a ``place`` event when the announced place
  changes, and the lines for the recording's image annotations;
- ``layout`` (on place changes only): :meth:`FrontEnd.layout` -> ``layout`` events.

The frame's :class:`pipeline.frontend.FrameInput` (its gravity and gyro rows) is prepared once
per frame, by the first adapter that takes the frame, and kept in ``work.input``.

A stage whose module is not in this build, or that lacks what it needs (a calibration, a place
model), leaves its slot empty with the reason: no events of its kind, and health says why.
"""

from __future__ import annotations

import importlib
import logging
import threading
from typing import TYPE_CHECKING, Any

import numpy as np

from device.config import PipelineConfig
from device.daemon import FRAME, StageSlot
from device.work import FrameWork
from pipeline.geometry import floor_size, quat_from_matrix

if TYPE_CHECKING:
    from pipeline.settings import StageSettings

log = logging.getLogger(__name__)


def _missing(module: str) -> str | None:
    """None when ``module`` imports, else why not (an empty slot's reason)."""
    try:
        importlib.import_module(module)
    except ImportError as exc:
        if getattr(exc, "name", None) == module:
            return f"{module} is not in this build"
        return f"{module} cannot be imported: {exc}"
    return None


class _Shared:
    """The front end the three adapters share, and the once-per-frame preparation."""

    def __init__(self, front_end) -> None:
        self.fe = front_end
        self._lock = threading.Lock()

    def input(self, work: FrameWork):
        """``work.input``, prepared on the first call for this frame (frames come in order)."""
        with self._lock:
            if work.input is None:
                f = work.frame
                work.input = self.fe.prepare(f.image, work.t_ns, work.imu, int(f.seq), f.exposure_s)
            return work.input


#: an empty slot's reason when the configuration leaves its stage out (the installer's choice)
LEFT_OUT = "left out by [pipeline] stages"


def stages_off(slots: list[StageSlot]) -> list[str]:
    """The stages the wearer hears (``place``, ``layout``) whose slots are empty for a reason
    the configuration did not choose (no place model, no calibration, a missing package): what
    the announcer says at start. The layout fires on place changes, so with no place stage its
    sizes go too, and only the place is named."""
    empty = {s.name for s in slots if s.stage is None and s.reason != LEFT_OUT}
    if "place" in empty:
        return ["place"]
    return ["layout"] if "layout" in empty else []


def build_front_end(config: PipelineConfig, calibration: Any, settings: StageSettings):
    """The :class:`pipeline.frontend.FrontEnd` of ``calibration`` with the stages' ``settings``
    and the place model of ``config`` (or the simulator's default), and why there is no place
    model ("" if there is).

    Raises
    ------
    pipeline.place.ModelError
        The place model was made with other settings or another calibration (one line naming
        the setting).
    """
    from pipeline.frontend import FrontEnd

    model, reason = None, ""
    if "place" in config.stages and _missing("pipeline.place") is None:
        from pipeline.place import PlaceModel

        path = config.place_model
        if path is None:
            from device.place_model import default_model

            path, reason = default_model(calibration, settings.place)
        if path is not None:
            model = PlaceModel.load(path)
            model.check_settings(settings.place, what=f"[pipeline] place_model {path}")
    fe = FrontEnd(calibration, settings, model)
    return fe, reason


def build_slots(
    config: PipelineConfig, calibration: Any, settings: StageSettings
) -> list[StageSlot]:
    """The three stage slots, each filled when its stage can run here.

    Parameters
    ----------
    config
        The pipeline section of the configuration.
    calibration
        The camera's calibration (``hal.calibration.Calibration``), or None.
    settings
        The stages' settings (``Config.stage_settings()``).
    """
    reasons = {}
    for name, module in (
        ("odometry", "pipeline.odometry"),
        ("place", "pipeline.place"),
        ("layout", "pipeline.layout"),
    ):
        reason = _missing("pipeline.frontend") or _missing(module)
        if name not in config.stages:
            reason = LEFT_OUT
        elif reason is None and calibration is None:
            reason = "no calibration (give [pipeline] calibration or a camera that has one)"
        reasons[name] = reason
    if "place" not in config.stages and reasons["layout"] is None:
        reasons["layout"] = "needs the place stage (its lines and place changes)"
    shared = None
    if any(r is None for r in reasons.values()):
        fe, no_model = build_front_end(config, calibration, settings)
        shared = _Shared(fe)
        if fe.recognizer is None:
            for name in ("place", "layout"):
                reasons[name] = reasons[name] or no_model
    slots = []
    for name, trigger, make in (
        ("odometry", FRAME, OdometryStage),
        ("place", FRAME, PlaceStage),
        ("layout", FRAME, LayoutStage),
    ):
        reason = reasons[name]
        stage = make(shared) if reason is None else None
        if stage is None:
            log.warning("stage %s: slot empty: %s", name, reason)
        slots.append(StageSlot(name, stage, trigger, reason or ""))
    return slots


def reset_slots(slots: list[StageSlot]) -> None:
    """Make the stages of ``slots`` start afresh, as newly built ones do (the front end's
    :meth:`~pipeline.frontend.FrontEnd.reset`): a batch worker replays its sessions through one
    set of slots, and each session's events are those of a fresh build."""
    fronts = {}
    for slot in slots:
        shared = getattr(slot.stage, "_shared", None)
        if shared is not None:
            fronts[id(shared)] = shared.fe
    for fe in fronts.values():
        fe.reset()


class OdometryStage:
    """:meth:`FrontEnd.odometry` per frame; a ``pose`` event per frame."""

    name = "odometry"

    def __init__(self, shared: _Shared) -> None:
        self._shared = shared

    def warm_up(self) -> None:
        self._shared.fe.warm_up("odometry")

    def process(self, work: FrameWork) -> None:
        result = self._shared.fe.odometry(self._shared.input(work))
        work.results["odometry"] = result
        T = np.asarray(result.pose)
        work.events.append(
            {
                "type": "pose",
                "seq": int(work.frame.seq),
                "position": [round(float(v), 6) for v in T[:3, 3]],
                "orientation": [round(float(v), 8) for v in quat_from_matrix(T[:3, :3])],
                "ok": bool(result.ok),
                # world up, for stairs up or down (the odometry's vertical motion)
                "up": [round(-float(v), 6) for v in self._shared.fe.world_down],
            }
        )


class PlaceStage:
    """:meth:`FrontEnd.place` per frame; a ``place`` event when the filtered place changes.
    ``confidence`` is the temporal filter's posterior of the new place (0..1); every change of
    the filter is an event (the one confidence floor is the announcer's, ``[speech]
    min_confidence``). A change below :data:`pipeline.frontend.CONFIRMED_POSTERIOR` gets one
    more event, ``"confirmed": true`` with the posterior then, on the frame the filter's
    posterior of the place reaches it (:class:`pipeline.frontend.Confirmation`)."""

    name = "place"

    def __init__(self, shared: _Shared) -> None:
        self._shared = shared

    def warm_up(self) -> None:
        self._shared.fe.warm_up("place")

    def process(self, work: FrameWork) -> None:
        update = self._shared.fe.place(self._shared.input(work))
        work.results["place"] = update.result
        work.results["place_update"] = update
        if not (update.changed or update.confirmed):
            return
        work.place_changed = update.changed
        result = update.result
        event = {
            "type": "place",
            "category": update.category,
            "confidence": round(update.confidence, 4),
            "previous": update.previous,
            "label": result.label,
            "distance": round(float(result.distance), 4),
        }
        if update.confirmed:
            event["confirmed"] = True
        work.events.append(event)


class LayoutStage:
    """:meth:`FrontEnd.layout` on every frame (with its odometry pose): a ``layout`` event with
    the floor polygon (m, floor frame) or "no layout" and why on a frame whose announced place
    changed, and on a later frame of that place when the layout of its frames' window differs
    from the one given (``"refined": true``); the other frames only gather their evidence.
    A layout with a floor carries its resolution (``resolution_m``, ``resolution_rel``: extents
    closer than ``max(resolution_m, resolution_rel x extent)`` are the same room's), for the voice.
    Needs the place stage (without it the slot never runs)."""

    name = "layout"

    def __init__(self, shared: _Shared) -> None:
        self._shared = shared

    def warm_up(self) -> None:
        self._shared.fe.warm_up("layout")

    def process(self, work: FrameWork) -> None:
        update = work.results.get("place_update")
        odometry = work.results.get("odometry")
        pose = None if odometry is None else odometry.pose
        layout = self._shared.fe.layout(self._shared.input(work), update, pose)
        if layout is None:
            return
        work.results["layout"] = layout
        doc = layout.to_dict() | {"refined": self._shared.fe.layout_refined}
        doc.pop("boundary_px", None)  # pixels for drawing, not for listeners
        if layout.axes is not None:  # voice: the spoken clock directions need the floor's up
            doc["up_cam"] = [round(float(v), 6) for v in layout.axes[2]]
        polygon = doc.get("floor_polygon")
        if polygon:
            # voice: two sizes of a room closer than max(resolution_m, resolution_rel x extent)
            # are the same one (pipeline.layout_fusion.same_layout's tolerance)
            config = self._shared.fe.settings.layout
            doc["resolution_m"], doc["resolution_rel"] = config.merge_m, config.merge_rel
        work.events.append({"type": "layout", "summary": layout_line(doc), **doc})


def layout_line(doc: dict) -> str:
    """A layout event's line for the console and the recording: the floor's size along its
    walls, shorter first (:func:`pipeline.geometry.floor_size`, the size the voice says, not
    the bounding box in the camera's floor frame, up to 1.4x a room seen at 45 degrees), and
    its openings; or "no layout" and why. ``doc``: :meth:`pipeline.layout.Layout.to_dict`."""
    polygon = doc.get("floor_polygon")
    if not polygon:
        return f"no layout: {doc.get('reason')}"
    w, d = floor_size(polygon)
    n = len(doc.get("openings", []))
    return f"{w:.1f} x {d:.1f} m, {n} opening{'' if n == 1 else 's'}"


__all__ = ["build_front_end", "build_slots", "layout_line", "reset_slots"]

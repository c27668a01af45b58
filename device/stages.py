"""The pipeline's stages as the daemon drives them (:class:`device.daemon.Stage`).

Each adapter owns one object of ``pipeline/`` and turns its result into events:

- ``odometry`` (every frame): ``pipeline.odometry.Odometry``; the gyro samples since the previous
  frame, rotated into the camera frame by the calibration's IMU extrinsics; -> ``pose`` events;
- ``place`` (every frame): ``pipeline.place.PlaceRecognizer``; the gravity direction in the camera
  frame from the accelerometer (the vanishing points' prior); -> ``place`` events on a change of
  the filtered place, and the lines for the recording's image annotations;
- ``layout`` (on place changes only): the layout stage of issue 10.

A stage whose module is not in this build, or that lacks what it needs (a calibration, a place
model), leaves its slot empty with the reason: no events of its kind, and health says why.
"""

from __future__ import annotations

import importlib
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from device.config import PipelineConfig
from device.daemon import FRAME, PLACE_CHANGE, FrameWork, StageSlot
from hal.types import ImuSample
from pipeline.geometry import quat_from_matrix

log = logging.getLogger(__name__)

#: standard gravity, m/s^2
G0 = 9.80665
#: the accelerometer's mean counts as gravity within this fraction of g
REST_TOLERANCE = 0.1


def _missing(module: str) -> str | None:
    """None when ``module`` imports, else why not (an empty slot's reason)."""
    try:
        importlib.import_module(module)
    except ImportError as exc:
        if getattr(exc, "name", None) == module:
            return f"{module} is not in this build"
        return f"{module} cannot be imported: {exc}"
    return None


def imu_rotation(calibration: Any) -> np.ndarray | None:
    """The IMU-to-camera rotation (3, 3) of the calibration (``v_cam = R @ v_imu``), or None."""
    extr = getattr(calibration, "imu", None)
    if extr is None:
        return None
    return np.asarray(extr.rotation, dtype=float)


def gravity_in_camera(
    samples: Sequence[ImuSample], R_cam_imu: np.ndarray | None
) -> np.ndarray | None:
    """Unit direction of gravity (down) in the camera frame from the accelerometer, or None.

    The mean specific force of the interval points up (it is minus gravity when the head is not
    accelerating); None without samples or extrinsics, or when its norm is more than
    :data:`REST_TOLERANCE` away from g (the wearer is accelerating: it is not gravity).
    """
    if not samples or R_cam_imu is None:
        return None
    f = np.mean([s.accel for s in samples], axis=0)
    n = float(np.linalg.norm(f))
    if not np.isfinite(n) or abs(n - G0) > REST_TOLERANCE * G0:
        return None
    return -(R_cam_imu @ (f / n))


def build_slots(config: PipelineConfig, calibration: Any) -> list[StageSlot]:
    """The three stage slots, each filled when its stage can run here.

    Parameters
    ----------
    config
        The pipeline section of the configuration.
    calibration
        The camera's calibration (``hal.calibration.Calibration``), or None.
    """
    slots = []
    for name, module, trigger, factory in (
        ("odometry", "pipeline.odometry", FRAME, _odometry_stage),
        ("place", "pipeline.place", FRAME, _place_stage),
        ("layout", "pipeline.layout_trigger", PLACE_CHANGE, _layout_stage),
    ):
        reason = _missing(module)
        stage = None
        if name not in config.stages:
            reason = "left out by [pipeline] stages"
        elif reason is None:
            if calibration is None:
                reason = "no calibration (give [pipeline] calibration or a camera that has one)"
            else:
                stage, reason = factory(config, calibration)
        if stage is None:
            log.warning("stage %s: slot empty: %s", name, reason)
        slots.append(StageSlot(name, stage, trigger, reason or ""))
    return slots


def gyro_rows(samples: Sequence[ImuSample]) -> np.ndarray | None:
    """(K, 4) float64 ``[t_ns, wx, wy, wz]`` (rad/s, IMU frame) of the samples, or None."""
    if not samples:
        return None
    return np.array([(s.t_host_ns, *s.gyro) for s in samples], dtype=np.float64)


class OdometryStage:
    """``pipeline.odometry.Odometry`` per frame, fed the gyro samples since the last frame (when
    the calibration has IMU extrinsics); a ``pose`` event per frame. The trajectory starts at the
    first frame, its down direction from the accelerometer of that frame's interval when there is
    an IMU."""

    name = "odometry"

    def __init__(self, calibration: Any, config: PipelineConfig) -> None:
        from pipeline.features import calibration_mask
        from pipeline.odometry import Odometry

        model = calibration.camera_model()
        self._R_cam_imu = imu_rotation(calibration)
        self._size = calibration.size
        mask = calibration_mask(calibration, (self._size[1], self._size[0]))

        def make(gravity):
            return Odometry(
                model,
                R_cam_imu=self._R_cam_imu,
                camera_height=config.camera_height,
                mask=mask,
                gravity_cam=gravity,
            )

        self._make = make
        self.odometry = None

    def warm_up(self) -> None:
        # two textured frames through a throwaway tracker: every kernel of a frame compiles
        w, h = self._size
        rng = np.random.default_rng(0)
        image = (rng.random((h, w)) * 255).astype(np.uint8)
        odo = self._make(None)
        odo.update(image, 1_000_000_000)
        odo.update(np.roll(image, 2, axis=1), 1_033_000_000)

    def process(self, work: FrameWork) -> None:
        if self.odometry is None:
            self.odometry = self._make(gravity_in_camera(work.imu, self._R_cam_imu))
        gyro = gyro_rows(work.imu) if self._R_cam_imu is not None else None
        result = self.odometry.update(work.frame.image, work.t_ns, gyro)
        work.results["odometry"] = result
        T = np.asarray(result.pose)
        work.events.append(
            {
                "type": "pose",
                "seq": int(work.frame.seq),
                "position": [round(float(v), 6) for v in T[:3, 3]],
                "orientation": [round(float(v), 8) for v in quat_from_matrix(T[:3, :3])],
                "ok": bool(result.ok),
                # voice: world up, for stairs up or down (the odometry's vertical motion)
                "up": [round(-float(v), 6) for v in self.odometry.down_world],
            }
        )


def _odometry_stage(config: PipelineConfig, calibration: Any):
    return OdometryStage(calibration, config), ""


class PlaceStage:
    """``pipeline.place.PlaceRecognizer`` per frame; a ``place`` event when the filtered place
    changes. ``confidence`` is the temporal filter's posterior of the new place (0..1); every
    change of the filter is an event (the one confidence floor is the announcer's,
    ``[speech] min_confidence``).
    """

    name = "place"

    def __init__(self, model_path: Path, calibration: Any, config: PipelineConfig) -> None:
        from pipeline.lines import BearingTable
        from pipeline.place import PlaceModel, PlaceRecognizer

        self._model = PlaceModel.load(model_path)
        self._table = BearingTable.from_calibration(calibration)
        self._make = lambda: PlaceRecognizer(self._model, self._table)
        self.recognizer = self._make()
        self._R_cam_imu = imu_rotation(calibration)
        self.announced: str | None = None

    def warm_up(self) -> None:
        import pipeline.place

        pipeline.place.warm_up()
        # every kernel of a frame (lines, vanishing points, LIS), on a textured frame, through a
        # throwaway recognizer so that the real one's filter starts fresh
        w, h = self._table.size
        rng = np.random.default_rng(0)
        image = (rng.random((h, w)) * 255).astype(np.uint8)
        image[:, :: max(1, w // 16)] = 255
        self._make().update(image)

    def process(self, work: FrameWork) -> None:
        gravity = gravity_in_camera(work.imu, self._R_cam_imu)
        # the filter runs on the frames' own times (its dwell times are seconds, not frames)
        result = self.recognizer.update(work.frame.image, gravity_cam=gravity, t_ns=work.t_ns)
        work.results["place"] = result
        if not result.changed:
            return
        confidence = float(np.max(self.recognizer.filter.posterior))
        if result.filtered_label == self.announced:
            return
        work.place_changed = True
        work.events.append(
            {
                "type": "place",
                "category": result.filtered_label,
                "confidence": round(confidence, 4),
                "previous": self.announced,
                "label": result.label,
                "distance": round(float(result.distance), 4),
            }
        )
        self.announced = result.filtered_label


def _place_stage(config: PipelineConfig, calibration: Any):
    from device.place_model import ensure_default_model

    path = config.place_model
    if path is None:
        path, reason = ensure_default_model(calibration)
        if path is None:
            return None, reason
    return PlaceStage(path, calibration, config), ""


class LayoutStage:
    """``pipeline.layout_trigger.LayoutTrigger`` on the frames whose place changed (the daemon
    runs this slot only then), on the place stage's lines, labels and vanishing points of that
    frame; a ``layout`` event with the floor polygon (m, floor frame) or "no layout" and why.
    Needs the place stage (without it the slot never runs)."""

    name = "layout"

    def __init__(self, calibration: Any, config: PipelineConfig) -> None:
        from pipeline.layout_trigger import LayoutTrigger

        self.trigger = LayoutTrigger(calibration.model)
        self._height = config.camera_height
        self._R_cam_imu = imu_rotation(calibration)

    def warm_up(self) -> None:
        import pipeline.layout as layout

        if hasattr(layout, "warm_up"):
            layout.warm_up()

    def process(self, work: FrameWork) -> None:
        place = work.results.get("place")
        if place is None:
            return
        down = gravity_in_camera(work.imu, self._R_cam_imu)
        layout = self.trigger.update(place, self._height, down_cam=down)
        if layout is None:
            return
        work.results["layout"] = layout
        doc = layout.to_dict()
        doc.pop("boundary_px", None)  # pixels for drawing, not for listeners
        if layout.axes is not None:  # voice: the spoken clock directions need the floor's up
            doc["up_cam"] = [round(float(v), 6) for v in layout.axes[2]]
        polygon = doc.get("floor_polygon")
        if polygon:
            xy = np.asarray(polygon)
            w, d = np.ptp(xy[:, 0]), np.ptp(xy[:, 1])
            n = len(doc.get("openings", []))
            summary = f"{w:.1f} x {d:.1f} m, {n} opening{'' if n == 1 else 's'}"
        else:
            summary = f"no layout: {doc.get('reason')}"
        work.events.append({"type": "layout", "summary": summary, **doc})


def _layout_stage(config: PipelineConfig, calibration: Any):
    if "place" not in config.stages:
        return None, "needs the place stage (its lines and place changes)"
    return LayoutStage(calibration, config), ""


__all__ = ["FrameWork", "Path", "build_slots", "gravity_in_camera", "imu_rotation"]

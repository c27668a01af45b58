"""Real rooms seen through helmet calibrations (``omnihelm eval real``).

The shared real panoramas (``../shared/data/panoramas/zind``: 17 equirectangular photographs of
13 rooms of one home, Zillow's ZInD sample, with human floor polygons, camera and ceiling heights
and room labels; ``panoramas/lgtnet``: a bathroom and a hotel room with LGT-Net's corners,
:func:`load_lgtnet_rooms`) are seen through a set of catadioptric calibrations: every pixel of the
catadioptric image is lifted to its bearing with the calibration, turned into the panorama's
frame by the head's pose, and looked up in the panorama (:func:`equirect_lookup`, bilinear). The
result is a real catadioptric frame of a room whose floor plan is known.

Calibrations (:func:`calibrations`): the simulated helmet's (``sim.session.default_calibration``
"omni", 640x480), the same mirror at 1280x1024, the helmet's with the head pitched by 10 degrees,
and the real mirror of ``catadioptric/outdoor_mei.yaml`` (Mei's model, xi 1.52, 1230x1000; its
mirror ring measured on its own real image, :func:`hal.mirror_ring.estimate_mirror_ring`).

Figures, per calibration:

- **Rotation ratio** of LIS, Gist and OmniGist (:mod:`pipeline.baselines`): every room's frame
  turned about the mirror's axis by 10, 20, ..., 350 degrees (the bearings turned, so the frames
  are exact renders, not image rotations); the median of each turned frame's distance to the
  unturned one over the median distance between the unturned frames of different rooms (the
  annotated rooms). As ``omnihelm eval place``'s rotation target, with medians.
- **Layout**: ``pipeline.layout.recover_layout`` run by the helmet's front end
  (:class:`pipeline.frontend.FrontEnd`: the place stage's lines and vanishing points, gravity
  from an accelerometer at rest where the calibration has IMU extrinsics, the camera height set
  to the room's), with the ceiling estimated and given (``[layout] ceiling_height_m``); the mean
  2D IoU of the floor polygon against the human polygon (ZInD's ``layout_raw``, LGT-Net's
  corners), "no layout" counted as 0 (the issue's figure), and beside it against the visible
  layout (ZInD's ``layout_visible``: what the panorama sees of the home, derived by ZInD from the
  annotation for the panoramas that have one, 12 of 17 here; LGT-Net's corners are the room the
  panorama sees): ``layout_raw`` is the annotated *partial* room, so in an open plan (the
  living / dining room, a 44 m2 complete room annotated as 9 m2 parts) it is not the space
  walls bound, which a layout of one frame gives, and a panorama taken outside its room (a
  closet from the hall) has the closet's, not the room around the camera.
  Each room's row also has the shares of its outline whose wall-floor and wall-ceiling
  boundaries the calibration sees at all (:func:`boundaries_in_view`: its band of elevations
  against the annotated walls' distances), what any layout of its lines is bounded by.
- **Place agreement**: for each ordered pair of calibrations (A, B), a place model of the rooms'
  frames through A (labels: the rooms' labels, "bedroom", "closet", ...), each room's frame
  through B classified by it (1-NN in the descriptor's own metric; the model is used directly:
  the place stage accepts a LIS model of another calibration whose band of elevations the camera
  sees, and refuses the baselines'): the share labelled with the room's label, and the share
  whose nearest frame is the same room. For the LIS also ``same_room_max`` (the largest
  distance of a room through A to itself through B), ``different_min`` (the smallest between two
  different rooms, through A and B) and ``closer``: the share of rooms whose own frame through B
  is closer than every other room's through B. With several calibrations the LIS bins the band
  of elevations all of them see (``[place.lis] elevation_deg``, the intersection of their
  :func:`pipeline.lis.field_of_view`), as one model for several helmets is made.

Every LIS (the rotation, the place agreement, the two sizes) is described about the vertical a
still IMU measures at the frame's pose (:meth:`View.down`: the tilted head's known tilt), as the
helmet's front end gives the place stage its IMU's gravity.

- **Static camera** (:func:`static_stability`): ten frames of each room, each with its own
  sensor noise, through one front end as the daemon runs it (``reset`` between rooms): the
  width and length within 5 % of their median, "K of N rooms"; in sequence (the layout the
  wearer holds on each frame, the last the front end gave: a fusion of frames shows there) and
  each frame alone.
- **The same scene at two sizes** (:func:`scale_figures`, the measures of
  :mod:`pipeline.eval.scale`): helmet-640 against helmet-1280, each matched line's angular
  length, the layouts' width and length, the leave-one-room-out place labels; within 5 %.
- **Mirror ring** (:mod:`pipeline.eval.ring`): the real mirror images and their cut and
  brightened variants (centre error in % of the image width, target 2 %), the photographs
  refused, the worst mirror's score over the best photograph's (target 1.5).

A camera noisier than the panoramas (``--noise SIGMA``, :attr:`RealEvalConfig.noise`) adds its
Gaussian sensor noise to every frame rendered, each frame its own draw; a head turning during the
exposure (``--yaw-blur DEG``, :attr:`RealEvalConfig.yaw_blur_deg`) blurs each of them
(:func:`yaw_blurred`); the static camera's frames stay sharp (it does not move).

Beside them, the simulator's figure of the same measure from an existing eval, with its command
(:func:`simulator_figures`: the rotation sweep, the rooms' layout, one place model across
cameras, the two sizes; ``--quick`` leaves them out).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import NamedTuple

import numpy as np

from pipeline.baselines import gist, omnigist
from pipeline.eval.layout import floor_frame_polygon
from pipeline.eval.real_data import mei_calibration
from pipeline.geometry import floor_size
from pipeline.layout import LayoutConfig, polygon_iou
from pipeline.lis import azimuth_bands
from pipeline.lis import distances as lis_distances
from pipeline.settings import StageSettings

#: turns of the rotation experiment, degrees (the LIS paper's Fig. 12: 10 degrees apart)
TURNS_DEG = tuple(range(10, 360, 10))
#: the quick run's turns
QUICK_TURNS_DEG = (40, 130, 200, 290, 340)
#: the head pitch of the tilted calibration, degrees
TILT_DEG = 10.0
#: accelerometer rate and span fed before a frame, Hz and s (covers the gravity window)
IMU_RATE_HZ = 100.0
IMU_SPAN_S = 0.3


# ---------------------------------------------------------------- the panoramas
@dataclass(frozen=True)
class RealRoom:
    """One annotated real panorama.

    Attributes
    ----------
    name
        ``pano_N`` (ZInD's panorama id), or the LGT-Net file's stem.
    room
        The room it is in (ZInD's partial room: an annotated room; two panoramas of one room
        share it).
    label
        The room's label ("bedroom", "closet", ...).
    path
        The equirectangular JPEG.
    polygon
        (K, 2) float64 floor polygon, m, panorama frame (x, y horizontal, z up; the camera at
        the origin): ZInD's ``layout_raw`` times the metres per unit, its x negated (see
        :func:`load_zind_rooms`), or LGT-Net's corners (:func:`load_lgtnet_rooms`).
    camera_height_m, ceiling_height_m
        Heights above the floor, m.
    inside
        ZInD's ``is_inside``: the camera stands in the annotated room. False: the room was
        annotated from outside it (a closet seen through its door from the hall), and the room
        around the camera, which a layout gives, is not annotated.
    visible
        (K, 2) float64, as ``polygon``: ZInD's ``layout_visible`` (the floor the panorama sees,
        across the open sides of its partial room), None where ZInD gives none.
    """

    name: str
    room: str
    label: str
    path: Path
    polygon: np.ndarray
    camera_height_m: float
    ceiling_height_m: float
    inside: bool = True
    visible: np.ndarray | None = None

    def image(self) -> np.ndarray:
        """(H, W) uint8 gray panorama."""
        import cv2

        im = cv2.imread(str(self.path), cv2.IMREAD_GRAYSCALE)
        if im is None:
            raise ValueError(f"{self.path}: not a readable image")
        return im


def load_rooms(data_dir: Path) -> list[RealRoom]:
    """Every annotated panorama of ``data_dir/panoramas``: the ZInD tour's
    (:func:`load_zind_rooms`), then LGT-Net's (:func:`load_lgtnet_rooms`), each folder read when
    it is there.

    Raises
    ------
    ValueError
        Neither folder is there, or an annotation is malformed (one line naming it).
    """
    root = Path(data_dir) / "panoramas"
    if not (root / "zind").is_dir() and not (root / "lgtnet").is_dir():
        raise ValueError(
            f"{root / 'zind' / 'zind_data.json'}: not found (the shared real panoramas; "
            f"nor {root / 'lgtnet'})"
        )
    zind = load_zind_rooms(data_dir) if (root / "zind").is_dir() else []
    return zind + (load_lgtnet_rooms(data_dir) if (root / "lgtnet").is_dir() else [])


def load_zind_rooms(data_dir: Path) -> list[RealRoom]:
    """The ZInD panoramas of ``data_dir/panoramas/zind`` (``zind_data.json``; units: one unit is
    the camera height, ``scale_meters_per_coordinate`` of the floor times the panorama's
    ``floor_plan_transformation.scale`` metres).

    ZInD's local x axis is the mirror image of the panorama convention's (``lon = atan2(x, y)``,
    :func:`equirect_lookup`): with the vertices as stored, the polygon's corners fall between
    the panorama's vertical edges; with x negated they fall on them (the horizontal gradient at
    the corners' columns between floor and ceiling is 1.03-4.3x higher in all 17 panoramas), so
    x is negated here, the only place that reads the annotation.

    Raises
    ------
    ValueError
        The folder or its annotation is missing or malformed (one line naming it).
    """
    root = Path(data_dir) / "panoramas" / "zind"
    path = root / "zind_data.json"
    try:
        doc = json.loads(path.read_text())
        rooms = []
        for floor, complete in doc["merger"].items():
            metres = float(doc["scale_meters_per_coordinate"][floor])
            for partials in complete.values():
                for room_id, partial in partials.items():
                    for pano_id, p in partial.items():
                        unit = metres * float(p["floor_plan_transformation"]["scale"])
                        cam = float(p["camera_height"])
                        flip = np.array([-unit, unit])
                        seen = p.get("layout_visible")
                        rooms.append(
                            RealRoom(
                                name=pano_id,
                                room=room_id,
                                label=str(p["label"]),
                                path=root / p["image_path"],
                                polygon=np.asarray(p["layout_raw"]["vertices"], float) * flip,
                                camera_height_m=cam * unit,
                                ceiling_height_m=float(p["ceiling_height"]) * unit,
                                inside=bool(p.get("is_inside", True)),
                                visible=None
                                if not seen
                                else np.asarray(seen["vertices"], float) * flip,
                            )
                        )
    except FileNotFoundError:
        raise ValueError(f"{path}: not found (the shared real panoramas)") from None
    except (AttributeError, KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{path}: not a ZInD annotation ({exc})") from None
    return sorted(rooms, key=lambda r: int(r.name.split("_")[-1]))


#: the camera height (m) an LGT-Net room is scaled to: the ``cameraHeight`` of LGT-Net's demo
#: output (``demo_bathroom.json``: 1.6, its room 2.98 m high); the files are in their annotator's
#: units (the hotel room's camera at "2.8", its ceiling at "4.88"), the layout's priors and ranges
#: in metres
LGTNET_CAMERA_HEIGHT_M = 1.6
#: a corner's longitude from its ``xyz`` against its image column (``coords``), degrees
LGTNET_CORNER_TOL_DEG = 1.0


def load_lgtnet_rooms(data_dir: Path) -> list[RealRoom]:
    """The panoramas of ``data_dir/panoramas/lgtnet``: each ``NAME.json`` (LGT-Net's and
    PanoAnnotator's layout format) beside its equirectangular ``NAME.png`` or ``NAME.jpg``.

    The format: ``layoutPoints.points[i].xyz`` the floor polygon's corners on the camera's
    horizontal plane (x right, y up, z; ``lon = atan2(x, -z)``, checked against each corner's
    image column ``coords[0]``, ``u = lon / 2 pi + 0.5``), ``cameraHeight`` and
    ``layoutHeight`` (floor to ceiling) in the file's units, scaled here so that the camera stands
    at :data:`LGTNET_CAMERA_HEIGHT_M`. So in the panorama convention of :func:`equirect_lookup`
    the polygon is ``(x, -z)``. The annotation is the whole room the panorama sees: ``inside``,
    and ``visible`` is the polygon. LGT-Net's files carry no room label: ``label`` (and ``room``)
    is the file's stem, a room of its own kind.

    Raises
    ------
    ValueError
        A file that is not such an annotation, or a corner whose ``xyz`` is not where its image
        column says (another convention), or no image beside it (one line naming it).
    """
    root = Path(data_dir) / "panoramas" / "lgtnet"
    rooms = []
    for path in sorted(root.glob("*.json")):
        images = [path.with_suffix(s) for s in (".png", ".jpg", ".jpeg")]
        image = next((p for p in images if p.is_file()), None)
        if image is None:
            raise ValueError(f"{path}: no panorama beside it (expected {path.stem}.png or .jpg)")
        try:
            doc = json.loads(path.read_text())
            points = doc["layoutPoints"]["points"]
            xyz = np.array([p["xyz"] for p in points], float)
            u = np.array([p["coords"][0] for p in points], float)
            cam = float(doc["cameraHeight"])
            top = float(doc["layoutHeight"])
            if xyz.ndim != 2 or xyz.shape[1] != 3 or len(xyz) < 3 or not 0 < cam < top:
                raise ValueError(
                    f"expected >= 3 corners with xyz and 0 < cameraHeight < layoutHeight, got "
                    f"{xyz.shape} corners, heights {cam}, {top}"
                )
        except (AttributeError, KeyError, IndexError, TypeError, ValueError) as exc:
            raise ValueError(f"{path}: not an LGT-Net layout annotation ({exc})") from None
        lon = np.degrees(np.arctan2(xyz[:, 0], -xyz[:, 2]))
        off = (lon - (u - 0.5) * 360.0 + 180.0) % 360.0 - 180.0
        if np.abs(off).max() > LGTNET_CORNER_TOL_DEG:
            raise ValueError(
                f"{path}: a corner's xyz is {np.abs(off).max():.1f} deg from its image column "
                f"(expected lon = atan2(x, -z) within {LGTNET_CORNER_TOL_DEG} deg)"
            )
        scale = LGTNET_CAMERA_HEIGHT_M / cam
        polygon = np.column_stack([xyz[:, 0], -xyz[:, 2]]) * scale
        rooms.append(
            RealRoom(
                name=path.stem,
                room=path.stem,
                label=path.stem,
                path=image,
                polygon=polygon,
                camera_height_m=LGTNET_CAMERA_HEIGHT_M,
                ceiling_height_m=top * scale,
                inside=True,
                visible=polygon,
            )
        )
    return rooms


def equirect_lookup(panorama: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """The panorama's value in each direction (bilinear).

    Parameters
    ----------
    panorama : (H, W) uint8
        Equirectangular image: ``u = (lon / 2 pi + 0.5) W``, ``v = (0.5 - lat / pi) H`` (pixel
        edges; pixel ``j`` is centred at ``j + 0.5``), ``lon = atan2(x, y)``,
        ``lat = atan2(z, hypot(x, y))`` (the shared data's convention, z up).
    directions : (..., 3) float
        Directions in the panorama's frame (any length); NaN rows have no value.

    Returns
    -------
    (...) uint8
        0 where the direction is NaN. Longitude wraps around; latitude is clamped at the poles'
        rows.

    Raises
    ------
    ValueError
        Not a 2-D uint8 panorama, or directions not (..., 3).
    """
    import cv2

    pano = np.asarray(panorama)
    if pano.ndim != 2 or pano.dtype != np.uint8 or min(pano.shape) < 2:
        raise ValueError(f"panorama: expected a (H, W) uint8 image, got {pano.shape} {pano.dtype}")
    d = np.asarray(directions, dtype=np.float64)
    if d.ndim < 1 or d.shape[-1] != 3:
        raise ValueError(f"directions: expected (..., 3), got {d.shape}")
    H, W = pano.shape
    flat = d.reshape(-1, 3)
    ok = np.all(np.isfinite(flat), axis=1) & (np.abs(flat).sum(axis=1) > 0)
    x, y, z = (np.where(ok, flat[:, k], 1.0) for k in range(3))
    lon = np.arctan2(x, y)
    lat = np.arctan2(z, np.hypot(x, y))
    u = ((lon / (2.0 * math.pi) + 0.5) * W - 0.5) % W
    v = np.clip((0.5 - lat / math.pi) * H - 0.5, 0.0, H - 1.0)
    # remap wants a 2-D map (SHRT_MAX columns at most): one row per 4096 samples
    n = flat.shape[0]
    cols = min(n, 4096) if n else 1
    rows = -(-n // cols) if n else 1
    pad = rows * cols - n
    mu = np.pad(u, (0, pad)).astype(np.float32).reshape(rows, cols)
    mv = np.pad(v, (0, pad)).astype(np.float32).reshape(rows, cols)
    out = cv2.remap(pano, mu, mv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP).reshape(-1)[:n]
    out = np.where(ok, out, 0).astype(np.uint8)
    return out.reshape(d.shape[:-1])


#: azimuth bins of :func:`boundaries_in_view`, degrees
VIEW_AZIMUTH_STEP_DEG = 2.0


def boundaries_in_view(
    room: RealRoom, bearings: np.ndarray, R_wc: np.ndarray
) -> tuple[float | None, float | None]:
    """The shares of the annotated outline (by azimuth about the camera, in
    :data:`VIEW_AZIMUTH_STEP_DEG` bins) whose wall-floor and whose wall-ceiling boundary a
    calibration sees: ``bearings`` (..., 3) its valid pixels' (camera frame, on the mirror ring:
    :attr:`pipeline.lines.BearingTable.valid`; NaN rows are left out) turned by ``R_wc`` into
    the panorama's frame; at each azimuth the wall's distance ``d`` along the
    ray to the polygon (its first crossing), its floor boundary at elevation
    ``-atan(h / d)`` and its ceiling boundary at ``atan((H - h) / d)`` (``h``, ``H`` the
    camera's and ceiling's heights), seen when within the lowest and highest elevations the
    calibration's pixels show at that azimuth. What the layout can measure at best, whatever
    its lines (a wall nearer than ``h / tan`` of the lowest elevation shows no floor boundary).
    (None, None) when no azimuth meets the polygon."""
    b = np.asarray(bearings, dtype=np.float64).reshape(-1, 3)
    b = b[np.all(np.isfinite(b), axis=1)] @ np.asarray(R_wc, dtype=np.float64).T
    el = np.arctan2(b[:, 2], np.hypot(b[:, 0], b[:, 1]))
    lo, hi = azimuth_bands(el, np.arctan2(b[:, 1], b[:, 0]), VIEW_AZIMUTH_STEP_DEG)
    k = len(lo)
    az = -math.pi + (np.arange(k) + 0.5) * (2.0 * math.pi / k)
    ray = np.stack([np.cos(az), np.sin(az)], axis=1)  # (k, 2)
    a = np.asarray(room.polygon, dtype=np.float64)
    e = np.roll(a, -1, axis=0) - a  # (K, 2) edges a -> a + e

    def cross(u, v):
        return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]

    den = cross(ray[:, None, :], e[None, :, :])  # (k, K)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = cross(a, e)[None, :] / den
        s = cross(a[None, :, :], ray[:, None, :]) / den
    hit = (np.abs(den) > 1e-12) & (t > 0) & (s >= 0) & (s <= 1)
    d = np.where(hit, t, np.inf).min(axis=1)
    ok = np.isfinite(d) & np.isfinite(lo)
    if not ok.any():
        return None, None
    h, above = room.camera_height_m, room.ceiling_height_m - room.camera_height_m
    floor = -np.arctan(h / d[ok])
    ceiling = np.arctan(above / d[ok])
    floor_seen = (floor >= lo[ok]) & (floor <= hi[ok])
    ceiling_seen = (ceiling >= lo[ok]) & (ceiling <= hi[ok])
    return float(floor_seen.mean()), float(ceiling_seen.mean())


# ---------------------------------------------------------------- the cameras
@dataclass(frozen=True)
class View:
    """A calibration and the head pose it is worn with.

    Attributes
    ----------
    name
        Its name in the tables.
    calibration
        :class:`hal.calibration.Calibration` (with a mirror ring).
    R_bc
        (3, 3) camera -> helmet rotation (``sim.walk.R_BC_OMNI``: camera z down, image up
        forward).
    pitch_deg
        The head's pitch (a turn about the helmet's left axis), degrees.
    """

    name: str
    calibration: object
    R_bc: np.ndarray
    pitch_deg: float = 0.0

    def rotation(self, yaw_deg: float = 0.0, turn_deg: float = 0.0) -> np.ndarray:
        """(3, 3) camera -> panorama frame: the head's yaw about the vertical, its pitch, and a
        turn about the mirror's axis (the camera's z)."""
        R_wb = _rot_z(math.radians(yaw_deg)) @ _rot_y(math.radians(self.pitch_deg))
        return R_wb @ self.R_bc @ _rot_z(math.radians(turn_deg))

    def down(self, yaw_deg: float = 0.0, turn_deg: float = 0.0) -> np.ndarray:
        """(3,) the world's down in the camera frame at that pose: the vertical a still IMU
        measures (the tilted head's known tilt), what the helmet's front end gives the place
        stage."""
        return self.rotation(yaw_deg, turn_deg).T @ np.array([0.0, 0.0, -1.0])


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


#: the calibrations, in the tables' order
VIEW_NAMES = ("helmet-640", "helmet-1280", "helmet-tilt10", "mei-1230")


def calibrations(data_dir: Path, names: tuple[str, ...] = VIEW_NAMES) -> list[View]:
    """The :class:`View` s named (see :data:`VIEW_NAMES` and the module docstring)."""
    from sim.session import default_calibration
    from sim.walk import R_BC_OMNI

    make = {
        "helmet-640": lambda: View("helmet-640", default_calibration("omni"), R_BC_OMNI),
        "helmet-1280": lambda: View(
            "helmet-1280", default_calibration("omni", (1280, 1024)), R_BC_OMNI
        ),
        "helmet-tilt10": lambda: View(
            "helmet-tilt10", default_calibration("omni"), R_BC_OMNI, TILT_DEG
        ),
        "mei-1230": lambda: View("mei-1230", mei_calibration(data_dir), R_BC_OMNI),
    }
    unknown = [n for n in names if n not in make]
    if unknown:
        raise ValueError(f"calibrations {unknown}: expected some of {', '.join(VIEW_NAMES)}")
    return [make[n]() for n in names]


def render(panorama: np.ndarray, bearings: np.ndarray, R_wc: np.ndarray) -> np.ndarray:
    """(H, W) uint8 catadioptric frame: each pixel's bearing (``bearings`` (H, W, 3), camera
    frame, NaN without a ray) turned by ``R_wc`` and looked up in the panorama."""
    return equirect_lookup(panorama, bearings @ np.asarray(R_wc, dtype=np.float64).T)


def yaw_blurred(panorama: np.ndarray, blur_deg: float) -> np.ndarray:
    """(H, W) uint8: the panorama seen by a head yawing by ``blur_deg`` about the vertical
    during the exposure: its mean over that turn, a box along the longitude (the columns,
    wrapping), sampled at most a column apart and interpolated between columns. Exact for a
    yaw about the viewpoint whatever the head's pitch; taken on the panorama's encoded grey
    levels (not linear light). ``panorama`` itself when ``blur_deg`` is 0."""
    if blur_deg == 0:
        return panorama
    img = np.asarray(panorama, dtype=np.float64)
    width = blur_deg / 360.0 * img.shape[1]  # columns
    acc = np.zeros_like(img)
    shifts = np.linspace(-width / 2, width / 2, math.ceil(width) + 1)
    for s in shifts:
        lo = math.floor(s)
        f = s - lo
        acc += (1 - f) * np.roll(img, lo, axis=1) + f * np.roll(img, lo + 1, axis=1)
    return np.rint(acc / len(shifts)).astype(np.uint8)


def imu_at_rest(calibration, R_wc: np.ndarray, t_ns: int) -> list:
    """The accelerometer samples of a head at rest before ``t_ns`` (``IMU_SPAN_S`` at
    ``IMU_RATE_HZ``): the specific force of gravity in the IMU frame, no gyro; [] without IMU
    extrinsics. (The rendered frames have no IMU: this is what a still one measures.)"""
    from hal.types import ImuSample
    from pipeline.frontend import G0

    if getattr(calibration, "imu", None) is None:
        return []
    up_cam = np.asarray(R_wc).T @ np.array([0.0, 0.0, 1.0])
    f_imu = np.asarray(calibration.imu.rotation).T @ (G0 * up_cam)
    k = int(IMU_SPAN_S * IMU_RATE_HZ)
    step = int(1e9 / IMU_RATE_HZ)
    return [
        ImuSample((0.0, 0.0, 0.0), tuple(float(a) for a in f_imu), int(t_ns - i * step))
        for i in range(k, -1, -1)
    ]


# ---------------------------------------------------------------- the experiment
@dataclass(frozen=True)
class RealEvalConfig:
    """What a run covers.

    Attributes
    ----------
    data_dir
        The shared data folder (``panoramas/``, ``catadioptric/``).
    views
        Calibration names (:data:`VIEW_NAMES`).
    rooms
        At most this many panoramas (None: all), taken spread over the list.
    turns_deg
        Turns about the mirror's axis of the rotation experiment.
    simulator
        Also run the simulator's evals for the figures beside (minutes).
    stability_views
        The calibrations (of ``views``) whose static camera is measured
        (:func:`static_stability`).
    ring, ring_quick
        Measure the mirror ring on the real mirror images (:mod:`pipeline.eval.ring`), its
        quick form.
    yaw_blur_deg
        The head's yaw during each exposure, degrees: every frame rendered (the rooms, their
        turns) blurred by it (:func:`yaw_blurred`); the static camera does not move, its
        frames stay sharp.
    noise
        Gaussian sensor noise added to every frame rendered (the rooms, their turns; sigma, grey
        levels; 0: the panoramas' own), each frame its own draw (:func:`sensor_noise`), and the
        static camera's per-frame noise when above :data:`STATIC_NOISE`: a camera noisier than
        the panoramas' (a small sensor indoors).
    """

    data_dir: Path
    views: tuple[str, ...] = VIEW_NAMES
    rooms: int | None = None
    turns_deg: tuple[float, ...] = TURNS_DEG
    simulator: bool = True
    stability_views: tuple[str, ...] = VIEW_NAMES
    ring: bool = True
    ring_quick: bool = False
    yaw_blur_deg: float = 0.0
    noise: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.noise) and self.noise >= 0):
            raise ValueError(f"sensor noise: expected >= 0 grey levels, got {self.noise}")
        if not (math.isfinite(self.yaw_blur_deg) and 0 <= self.yaw_blur_deg <= 90):
            raise ValueError(
                f"yaw blur: expected 0..90 degrees turned during the exposure, "
                f"got {self.yaw_blur_deg}"
            )

    @classmethod
    def quick(cls, data_dir: Path) -> RealEvalConfig:
        """3 panoramas of 3 rooms, the helmet at both sizes and the real mirror, 5 turns, the
        static camera through the helmet only, the ring's quick form, no simulator."""
        return cls(
            data_dir,
            views=("helmet-640", "helmet-1280", "mei-1230"),
            rooms=3,
            turns_deg=QUICK_TURNS_DEG,
            simulator=False,
            stability_views=("helmet-640",),
            ring_quick=True,
        )


def _pick(rooms: list[RealRoom], k: int | None) -> list[RealRoom]:
    if k is None or k >= len(rooms):
        return rooms
    # one panorama per room first, spread over the list
    firsts = [r for i, r in enumerate(rooms) if all(q.room != r.room for q in rooms[:i])]
    idx = np.linspace(0, len(firsts) - 1, k).round().astype(int)
    return [firsts[i] for i in idx]


class _Describer(NamedTuple):
    """One descriptor of :func:`_describers`: ``describe(frame, down)`` its values, its
    ``distances`` and the ``describer`` a model of its values is made with
    (:func:`_place_model`: the name, n, metric and settings the model records)."""

    describe: Callable
    distances: Callable
    describer: object


def _describers(view: View, place, names=("lis", "gist", "omnigist")):
    from pipeline.lines import BearingTable

    table = BearingTable.from_calibration(view.calibration)
    ring = view.calibration.mirror
    lis_d = place.describer(table)
    gcfg, ocfg = gist.GistConfig(), omnigist.OmniGistConfig()
    # each takes the frame and the vertical in the camera frame (View.down: the IMU's); the
    # LIS bins about it, as the place stage does on the helmet; the baselines have no use for it
    every = {
        "lis": lambda: _Describer(
            lambda im, down: lis_d.describe(im, down).values, lis_distances, lis_d
        ),
        "gist": lambda: _Describer(
            lambda im, down: gist.describe(im, gcfg, ring),
            gist.distances,
            gist.GistDescriber(table, place.lis.n, gcfg),
        ),
        "omnigist": lambda: _Describer(
            lambda im, down: omnigist.describe(im, ring, ocfg),
            omnigist.distances,
            omnigist.OmniGistDescriber(table, place.lis.n, ocfg),
        ),
    }
    return table, {n: every[n]() for n in names}


def _rotation(descs: dict, turned: dict, rooms: list[RealRoom], dist) -> dict:
    """The rotation figures of one descriptor (module docstring), plus the share of turned
    frames farther from their unturned frame than its nearest other room is (``lost``: the
    turn would make the room another), and the ratio of the means (``eval place``'s form)."""
    per_room = np.array(
        [[float(dist(descs[i], t[None])[0]) for t in ts] for i, ts in turned.items()]
    )
    rot = per_room.ravel()
    D = np.array(
        [
            [float(dist(descs[i], descs[j][None])[0]) for j in range(len(rooms))]
            for i in range(len(rooms))
        ]
    )
    other = np.array([[a.room != b.room for b in rooms] for a in rooms])
    between = D[np.triu(other, 1)]
    if between.size == 0:
        return {"turned_median": float(np.median(rot)), "ratio": None, "curve": None}
    nearest_other = np.where(other, D, np.inf).min(axis=1)
    med_r, med_b = float(np.median(rot)), float(np.median(between))
    return {
        "turned_median": med_r,
        "turned_max": float(np.max(rot)),
        "between_median": med_b,
        "between_min": float(np.min(between)),
        "ratio": med_r / med_b,
        "ratio_of_means": float(np.mean(rot) / np.mean(between)),
        "lost": float(np.mean(per_room > nearest_other[list(turned)][:, None])),
        # per turn: the median over the rooms, in units of the between-room median
        "curve": (np.median(per_room, axis=0) / med_b).tolist(),
    }


def _layouts(
    view: View, frames: list[np.ndarray], rooms: list[RealRoom], model, place
) -> tuple[dict, dict]:
    """Per ceiling mode (estimated, given): the mean IoU (no layout = 0) over every panorama and
    over those whose camera stands in the annotated room (:attr:`RealRoom.inside`), and the
    confidence's calibration (:func:`confidence_calibration`), through the front end. Also, per
    mode, each room's (layout or None, the place stage's lines) for :func:`scale_figures`."""
    from pipeline.frontend import FrontEnd
    from pipeline.lines import BearingTable

    out, kept = {}, {}
    R_wc = view.rotation()
    table = BearingTable.from_calibration(view.calibration)
    bearings = table.bearings[table.valid]
    in_view = [boundaries_in_view(room, bearings, R_wc) for room in rooms]
    for mode in ("estimated", "given"):
        rows = []
        kept[mode] = []
        fe = None
        for k, (im, room) in enumerate(zip(frames, rooms, strict=True)):
            ceiling = room.ceiling_height_m if mode == "given" else None
            settings = StageSettings(
                place=place,
                layout=replace(LayoutConfig(), ceiling_height_m=ceiling),
                camera_height=room.camera_height_m,
            )
            if fe is None:
                fe = FrontEnd(view.calibration, settings, model)
            else:  # the same camera's tables, the room's heights
                fe.settings = settings
                fe.reset_place()
            t_ns = (k + 1) * 10_000_000_000
            fi = fe.prepare(im, t_ns, imu_at_rest(view.calibration, R_wc, t_ns), seq=k)
            update = fe.place(fi)
            layout = fe.layout(fi, update)
            kept[mode].append((layout, update.result.lines))
            iou, size = 0.0, None
            iou_visible = None if room.visible is None else 0.0
            if layout is not None and layout.floor_polygon is not None:
                iou = _iou(layout, room.polygon, room, R_wc)
                if room.visible is not None:
                    iou_visible = _iou(layout, room.visible, room, R_wc)
                size = _round2(floor_size(layout.floor_polygon))  # along the walls
            # whether the upper lines' height was measured on a wall of the layout (1.0 / 0.0)
            measured = None if layout is None else layout.evidence.get("height_measured")
            rows.append(
                {
                    "pano": room.name,
                    "inside": room.inside,
                    "iou": round(iou, 3),
                    "iou_visible": None if iou_visible is None else round(iou_visible, 3),
                    "reason": "no place change" if layout is None else layout.reason,
                    "consistency": None if layout is None else round(layout.consistency, 3),
                    "confidence": None if layout is None else round(layout.confidence, 3),
                    "height_measured": measured,
                    "size_m": size,
                    "floor_in_view": _round(in_view[k][0]),
                    "ceiling_in_view": _round(in_view[k][1]),
                    **_line_figures(update.result, view.down()),
                }
            )
        ious = [r["iou"] for r in rows]
        inside = [r["iou"] for r in rows if r["inside"]]
        seen = [r["iou_visible"] for r in rows if r["iou_visible"] is not None]
        out[mode] = {
            "mean_iou": float(np.mean(ious)),
            "median_iou": float(np.median(ious)),
            "mean_iou_inside": float(np.mean(inside)) if inside else None,
            "floor_in_view_inside": _mean_of(rows, "floor_in_view"),
            "ceiling_in_view_inside": _mean_of(rows, "ceiling_in_view"),
            "inside": len(inside),
            "mean_iou_visible": float(np.mean(seen)) if seen else None,
            "visible": len(seen),
            "with_layout": float(np.mean([r["reason"] == "" for r in rows])),
            "confidence": confidence_calibration(rows),
            "rooms": rows,
        }
    return out, kept


def _iou(layout, polygon: np.ndarray, room: RealRoom, R_wc: np.ndarray) -> float:
    """The 2D IoU of ``layout``'s floor polygon and an annotated one (``polygon``, (K, 2) m,
    the panorama's frame) on the floor plane, in the layout's axes."""
    truth = floor_frame_polygon(polygon, -room.camera_height_m, R_wc, np.zeros(3), layout.axes)
    return polygon_iou(layout.floor_polygon, truth)


def _line_figures(result, down: np.ndarray) -> dict:
    """The place stage's lines of a frame by class (:data:`pipeline.vanishing.LABEL_NAMES`:
    none, vertical, the two horizontal directions) and their angular length, degrees, and the
    angle of its vertical vanishing point to the true vertical (``down``, the pose's), degrees."""
    labels = np.asarray(result.labels)
    arcs = np.degrees(np.asarray(result.lines.arcs, dtype=np.float64))
    v = np.asarray(result.vps.vertical, dtype=np.float64)
    cos = abs(float(v @ down)) / max(float(np.linalg.norm(v) * np.linalg.norm(down)), 1e-12)
    return {
        "lines": [int((labels == c).sum()) for c in range(4)],
        "lines_arc_deg": [round(float(arcs[labels == c].sum()), 1) for c in range(4)],
        "vertical_error_deg": round(math.degrees(math.acos(min(1.0, cos))), 2),
    }


def _mean_of(rows: list[dict], key: str) -> float | None:
    """The mean of ``key`` over the rows inside their room where it is known (None: none)."""
    vals = [r[key] for r in rows if r["inside"] and r[key] is not None]
    return round(float(np.mean(vals)), 3) if vals else None


def _round(x: float | None) -> float | None:
    return None if x is None else round(float(x), 2)


def _round2(a) -> list:
    return [round(float(x), 2) for x in a]


#: the confidence target's figures: of the layouts given with at least this confidence ...
CONFIDENT = 0.7
#: ... this share has at least this IoU (issue 17)
CONFIDENT_SHARE, CONFIDENT_IOU = 0.8, 0.6


def confidence_calibration(rows: list[dict], inside_only: bool = True) -> dict:
    """Of the layouts (rows with ``iou``, ``confidence``, ``reason`` "" and ``inside``) given
    with confidence >= :data:`CONFIDENT`: how many, and the share with IoU >=
    :data:`CONFIDENT_IOU` (target >= :data:`CONFIDENT_SHARE`); over the panoramas taken inside
    their room (``inside_only``: outside it the annotated room is not the one a layout gives)."""
    laid = [r for r in rows if r["reason"] == "" and (r.get("inside", True) or not inside_only)]
    sure = [r for r in laid if r["confidence"] is not None and r["confidence"] >= CONFIDENT]
    share = float(np.mean([r["iou"] >= CONFIDENT_IOU for r in sure])) if sure else None
    return {
        "layouts": len(laid),
        "confident": len(sure),
        "confident_iou_share": share,
        "reached": share is not None and share >= CONFIDENT_SHARE,
    }


def _place_model(descs: np.ndarray, rooms: list[RealRoom], view: View, describer):
    """The model of the rooms' descriptors ``descs`` made by ``describer`` through ``view``,
    each labelled with its room's label."""
    from pipeline.place import PlaceModel

    return PlaceModel.from_describer(describer, descs, [r.label for r in rooms], view.calibration)


def _agreement(
    values: dict, rooms: list[RealRoom], views: list[View], describers: dict
) -> list[dict]:
    """``describers``: view name -> descriptor name -> :class:`_Describer` (those of
    ``values``)."""
    from pipeline.place import nearest_index

    other = np.array([[a.room != b.room for b in rooms] for a in rooms])

    out = []
    for a in views:
        for b in views:
            if a.name == b.name:
                continue
            row = {"train": a.name, "test": b.name}
            for name, d in describers[a.name].items():
                model = _place_model(values[a.name][name], rooms, a, d.describer)
                same_label = same_room = 0
                for i, room in enumerate(rooms):
                    j, _ = nearest_index(model, values[b.name][name][i])
                    same_label += rooms[j].label == room.label
                    same_room += rooms[j].room == room.room
                row[name] = {
                    "label_agreement": same_label / len(rooms),
                    "same_room": same_room / len(rooms),
                }
                if name == "lis" and other.any():
                    va, vb = values[a.name][name], values[b.name][name]
                    D = np.stack([lis_distances(va[i], vb) for i in range(len(rooms))])
                    own = np.diag(D)
                    nearest_other = np.where(other, D, np.inf).min(axis=1)
                    row[name] |= {
                        "same_room_max": float(own.max()),
                        "different_min": float(D[other].min()),
                        "closer": float(np.mean(own < nearest_other)),
                    }
            out.append(row)
    return out


def shared_place(views: list[View]):
    """The place settings of a run: :class:`pipeline.place.PlaceConfig`, with several
    calibrations the LIS on the band of elevations every one sees (the intersection of their
    :func:`pipeline.lis.field_of_view`), as one model for several helmets is made."""
    from pipeline.lines import BearingTable
    from pipeline.lis import LisConfig, field_of_view
    from pipeline.place import PlaceConfig

    place = PlaceConfig()
    if len(views) > 1:
        fovs = [field_of_view(BearingTable.from_calibration(v.calibration)) for v in views]
        band = (max(f[0] for f in fovs), min(f[1] for f in fovs))
        place = replace(place, lis=LisConfig(elevation_deg=band))
    return place


# ---------------------------------------------------------------- a static camera
#: the static camera: frames, the sensor noise of each (Gaussian sigma, grey levels), its seed
#: (each room's frames from the same seed), the frame period (ns: 10 fps)
STATIC_FRAMES = 10
STATIC_NOISE = 2.0
STATIC_SEED = 7
#: the seed of the sensor noise of every other frame (:attr:`RealEvalConfig.noise`)
NOISE_SEED = 11
STATIC_PERIOD_NS = 100_000_000
#: the stability target (issue 17 item 2): width and length within this of their median
STABLE_REL = 0.05


def sensor_noise(image: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """(H, W) uint8: ``image`` plus Gaussian sensor noise of ``sigma`` grey levels (a draw of
    ``rng``), rounded and clipped; ``image`` itself when ``sigma`` is 0."""
    if sigma == 0:
        return image
    b = np.asarray(image, dtype=np.float64)
    return np.clip(np.rint(b + rng.normal(0.0, sigma, b.shape)), 0, 255).astype(np.uint8)


def static_frames(base: np.ndarray, n: int = STATIC_FRAMES, noise: float = STATIC_NOISE,
                  seed: int = STATIC_SEED) -> list[np.ndarray]:  # fmt: skip
    """``n`` (H, W) uint8 frames of a camera that does not move: ``base`` plus each frame's own
    Gaussian sensor noise (``noise`` grey levels, :func:`sensor_noise`)."""
    rng = np.random.default_rng(seed)
    return [sensor_noise(base, noise, rng) for _ in range(n)]


def _holds(sizes: list) -> tuple[bool, float | None]:
    """Whether every (width, length) of ``sizes`` is within :data:`STABLE_REL` of their
    median (False when one is None: no layout on that frame), and the largest deviation."""
    if not sizes or any(e is None for e in sizes):
        return False, None
    a = np.array(sizes, dtype=np.float64)
    rel = float(np.max(np.abs(a / np.median(a, axis=0) - 1.0)))
    return rel <= STABLE_REL, rel


def _held_holds(held: list, first: int | None) -> tuple[bool, float | None]:
    """:func:`_holds` of the sizes the wearer holds (``held``: one per frame, the last layout
    given, None before one or for a "no layout"), each frame from ``first``, the frame of the
    first layout given (None: none given), counted once (:func:`static_stability`)."""
    return _holds([] if first is None else held[first:])


def _feed(fe, view: View, R_wc: np.ndarray, k: int, image: np.ndarray, since: int | None):
    """Frame ``k`` of a static camera (at :data:`STATIC_PERIOD_NS`) through the front end ``fe``
    with the accelerometer at rest since ``since`` (ns; None: its whole span), as the daemon
    runs it (:meth:`pipeline.frontend.FrontEnd.step`: the odometry's pose goes to the layout,
    which fuses the place's frames with it); returns the layout the front end gives (None: none
    on this frame), the place stage's update and the frame's time."""
    t_ns = (k + 1) * STATIC_PERIOD_NS + 10_000_000_000
    imu = imu_at_rest(view.calibration, R_wc, t_ns)
    if since is not None:
        imu = [s for s in imu if s.t_host_ns > since]
    out = fe.step(image, t_ns, imu, seq=k)
    return out.layout, out.place, t_ns


def static_stability(
    view: View,
    rooms: list[RealRoom],
    panos: dict,
    model,
    place,
    n: int = STATIC_FRAMES,
    noise: float = STATIC_NOISE,
    seed: int = STATIC_SEED,
) -> dict:
    """Ten frames of a camera that does not move, per room (issue 17 item 2: width and length
    within :data:`STABLE_REL` of their median), through one
    :class:`pipeline.frontend.FrontEnd` as the daemon runs it (``reset`` between rooms; the
    accelerometer at rest; the ceiling estimated):

    - ``sequence``: the frames in order at 10 fps, the layouts the front end gives (on a place
      change, and any refinement it makes); the layout the wearer holds at each frame is the last
      one given. A room holds when the layouts held agree, each frame from the first layout
      given on counted once (the frames before it wait for the place stage): the median of the
      layouts given alone would pass two given 9 % apart (each 4.5 % off their median), and a
      layout given again would move it. One layout holds trivially: ``layouts_per_room`` says
      how many were given;
    - ``per_frame``: each frame as the first after a start (``reset`` before it): the layout one
      frame gives, on every frame; a room holds when all ``n`` have a layout and agree.

    The target is judged on ``sequence`` when the front end gives a layout on a frame whose place
    did not change (it refines over frames: ``sequence_refined``), else on ``per_frame`` (one
    layout per place change: which frame comes first decides it; a second layout after the place
    filter flipped is no refinement). Sizes: :func:`pipeline.eval.scale.extent`."""
    from pipeline.eval.scale import extent
    from pipeline.frontend import FrontEnd

    R_wc = view.rotation()
    fe = None
    rows = []
    for room in rooms:
        settings = StageSettings(place=place, camera_height=room.camera_height_m)
        if fe is None:
            fe = FrontEnd(view.calibration, settings, model)
        else:
            fe.settings = settings
        base = render(panos[room.name], fe.camera.table.bearings, R_wc)
        frames = static_frames(base, n, noise, seed)

        fe.reset()
        given, held, last, since, refined, first = [], [], None, None, 0, None
        for k, im in enumerate(frames):
            layout, update, since = _feed(fe, view, R_wc, k, im, since)
            if layout is not None:
                first = k if first is None else first
                last = extent(layout)
                given.append(last)
                refined += not update.changed
            held.append(last)
        fresh = []
        for k, im in enumerate(frames):
            fe.reset()
            layout, _, _ = _feed(fe, view, R_wc, k, im, None)
            fresh.append(None if layout is None else extent(layout))
        ok, rel = _holds(fresh)
        seq_ok, seq_rel = _held_holds(held, first)
        rows.append(
            {
                "pano": room.name,
                "inside": room.inside,
                "per_frame_m": [None if e is None else _round2(e) for e in fresh],
                "per_frame_layouts": sum(e is not None for e in fresh),
                "per_frame_rel_max": rel,
                "per_frame_holds": ok,
                "sequence_given": len(given),
                "sequence_refined": refined,
                "sequence_m": [None if e is None else _round2(e) for e in held],
                "sequence_rel_max": seq_rel,
                "sequence_holds": seq_ok,
            }
        )
    per = [r for r in rows if r["per_frame_layouts"] > 0]
    seq = [r for r in rows if any(e is not None for e in r["sequence_m"])]
    refines = any(r["sequence_refined"] > 0 for r in rows)
    judged = "sequence" if refines else "per_frame"
    k_per, k_seq = sum(r["per_frame_holds"] for r in per), sum(r["sequence_holds"] for r in seq)
    k, of = (k_seq, len(seq)) if refines else (k_per, len(per))
    return {
        "frames": n,
        "noise_grey": noise,
        "per_frame": {"rooms": len(per), "holding": k_per},
        "sequence": {
            "rooms": len(seq),
            "holding": k_seq,
            "layouts_per_room": float(np.mean([r["sequence_given"] for r in rows])) if rows else 0,
        },
        "judged_on": judged,
        "target": {
            "what": f"rooms with layouts whose width and length hold within {STABLE_REL:.0%} of "
            f"their median over {n} frames ({judged})",
            "holding": k,
            "rooms": of,
            "reached": bool(of > 0 and k == of),
        },
        "rooms": rows,
    }


# ---------------------------------------------------------------- the same scene at two sizes
#: the two sizes of one calibration compared (the first the reference)
SCALE_PAIR = ("helmet-640", "helmet-1280")


def room_labels(descs: np.ndarray, rooms: list[RealRoom], view: View, describer) -> list[str]:
    """Each panorama's label by a LIS model of the other rooms' panoramas (1-NN, leave one room
    out: a room's other panorama is left out too), through one calibration (``descs`` made by
    the LIS ``describer``)."""
    from pipeline.place import nearest

    out = []
    for i, room in enumerate(rooms):
        keep = [j for j, r in enumerate(rooms) if r.room != room.room]
        model = _place_model(descs[keep], [rooms[j] for j in keep], view, describer)
        out.append(nearest(model, descs[i])[0])
    return out


def scale_figures(
    kept: dict, labels: dict, rooms: list[RealRoom], pair: tuple[str, str] = SCALE_PAIR
) -> dict:
    """The same rooms through the two sizes of ``pair`` (default :data:`SCALE_PAIR`; issue 17
    item 5, the definitions of :mod:`pipeline.eval.scale`): the place stage's lines (the front
    end's, ceiling estimated run) matched, each matched line's angular length; the layouts' width
    and length per ceiling mode; the leave-one-room-out labels (:func:`room_labels`, the LIS on
    the band the two sizes see, whatever other calibrations the run has). ``kept``: name ->
    :func:`_layouts`' second value; ``labels``: name -> labels. Targets: within 5 %."""
    from pipeline.eval.scale import TARGET_REL, arc_figures, extent, extent_rel

    a, b = pair
    lines = arc_figures(
        (la, lb)
        for (_, la), (_, lb) in zip(kept[a]["estimated"], kept[b]["estimated"], strict=True)
    )
    long = lines["arc_rel_median_long"]
    lines["target"] = {
        "what": "median |angular length ratio - 1| of the matched lines >= 20 deg",
        "bound": f"<= {TARGET_REL:.0%}",
        "reached": bool(long is not None and long <= TARGET_REL),
    }
    layout = {}
    for mode in ("estimated", "given"):
        per_room = []
        for room, (la, _), (lb, _) in zip(rooms, kept[a][mode], kept[b][mode], strict=True):
            ea, eb = extent(la), extent(lb)
            per_room.append(
                {
                    "pano": room.name,
                    "reference_m": None if ea is None else _round2(ea),
                    "other_m": None if eb is None else _round2(eb),
                    "rel": extent_rel(ea, eb),
                }
            )
        laid = [r for r in per_room if r["reference_m"] is not None or r["other_m"] is not None]
        within = [r for r in laid if r["rel"] is not None and r["rel"] <= TARGET_REL]
        rels = [r["rel"] for r in laid if r["rel"] is not None]
        layout[mode] = {
            "rooms": len(laid),
            "within": len(within),
            "both_laid": len(rels),
            "rel_median": float(np.median(rels)) if rels else None,
            "reached": bool(laid and len(within) == len(laid)),
            "per_room": per_room,
        }
    same = [x == y for x, y in zip(labels[a], labels[b], strict=True)]
    return {
        "pair": [a, b],
        "lines": lines,
        "layout": layout,
        "place": {
            "same_label": float(np.mean(same)) if same else None,
            "labels": {a: labels[a], b: labels[b]},
            "reached": bool(same and all(same)),
        },
    }


def two_sizes(
    data_dir: Path,
    rooms: list[RealRoom],
    names: tuple[str, str] = SCALE_PAIR,
    seeds: tuple[int, int] | None = None,
) -> dict:
    """:func:`scale_figures` of ``rooms`` alone (the two views ``names``, default those of
    :data:`SCALE_PAIR`; the LIS on the band they and :data:`SCALE_PAIR` all see; the layouts
    through the front end): for :data:`SCALE_PAIR`, what ``run`` reports, without the rest.
    ``seeds``: the lines' RANSAC seed (``[lines] seed``) of each view (None: the configured one
    at both). One view twice with two seeds gives the figures' own noise: how far one size's
    layouts and labels move when only the lines' random draws differ (``python -m
    tools.two_sizes_noise``); the pair's keys are then ``"name seed s"``.

    Raises
    ------
    ValueError
        One view twice with one seed.
    """
    views = calibrations(data_dir, tuple(dict.fromkeys(names + SCALE_PAIR)))
    by_name = {v.name: v for v in views}
    place = shared_place(views)
    seeds = seeds or (place.lines.seed, place.lines.seed)
    keys = names
    if names[0] == names[1]:
        if seeds[0] == seeds[1]:
            raise ValueError(f"two_sizes: {names[0]} twice needs two seeds, got {seeds}")
        keys = tuple(f"{n} seed {s}" for n, s in zip(names, seeds, strict=True))
    panos = {r.name: r.image() for r in rooms}
    kept, labels = {}, {}
    for key, name, seed in zip(keys, names, seeds, strict=True):
        view = by_name[name]
        arm = replace(place, lines=replace(place.lines, seed=int(seed)))
        table, describers = _describers(view, arm, ("lis",))
        frames = [render(panos[r.name], table.bearings, view.rotation()) for r in rooms]
        lis_d = describers["lis"]
        descs = np.stack([lis_d.describe(im, view.down()) for im in frames])
        model = _place_model(descs, rooms, view, lis_d.describer)
        _, kept[key] = _layouts(view, frames, rooms, model, arm)
        labels[key] = room_labels(descs, rooms, view, lis_d.describer)
    return scale_figures(kept, labels, rooms, keys)


# ---------------------------------------------------------------- the run
def run(cfg: RealEvalConfig, progress: Callable[[str], None] | None = None) -> dict:
    """Every figure of the module docstring; a JSON-ready dict."""
    from pipeline.eval import ring as ring_eval

    say = progress or (lambda msg: None)
    t0 = time.perf_counter()
    rooms = _pick(load_rooms(cfg.data_dir), cfg.rooms)
    views = calibrations(cfg.data_dir, tuple(cfg.views))
    place = shared_place(views)
    panos = {r.name: r.image() for r in rooms}
    seen = {name: yaw_blurred(p, cfg.yaw_blur_deg) for name, p in panos.items()}
    per_view, values, kept, labels, made = {}, {}, {}, {}, {}
    for view in views:
        say(f"{view.name}: rendering and describing {len(rooms)} rooms")
        table, describers = _describers(view, place)
        # each calibration's own draws of the noise, the same whatever else the run has
        rng = np.random.default_rng([NOISE_SEED, VIEW_NAMES.index(view.name)])
        frames = [
            sensor_noise(render(seen[r.name], table.bearings, view.rotation()), cfg.noise, rng)
            for r in rooms
        ]
        down = view.down()
        made[view.name] = describers
        descs = {
            n: np.stack([d.describe(im, down) for im in frames]) for n, d in describers.items()
        }
        turned = {n: {} for n in describers}
        for i, r in enumerate(rooms):
            for turn in cfg.turns_deg:
                im = render(seen[r.name], table.bearings, view.rotation(turn_deg=turn))
                im = sensor_noise(im, cfg.noise, rng)
                for n, d in describers.items():
                    turned[n].setdefault(i, []).append(d.describe(im, view.down(turn_deg=turn)))
        rotation = {
            n: _rotation(descs[n], turned[n], rooms, d.distances) for n, d in describers.items()
        }
        say(f"{view.name}: layout through the front end")
        lis_model = _place_model(descs["lis"], rooms, view, describers["lis"].describer)
        layout, kept[view.name] = _layouts(view, frames, rooms, lis_model, place)
        if view.name in SCALE_PAIR and set(SCALE_PAIR) <= set(cfg.views):
            # the two sizes' own band (the same at both), not the one of every calibration run
            pair = shared_place(calibrations(cfg.data_dir, SCALE_PAIR))
            _, lis_pair = _describers(view, pair, ("lis",))
            pair_descs = np.stack([lis_pair["lis"].describe(im, down) for im in frames])
            labels[view.name] = room_labels(pair_descs, rooms, view, lis_pair["lis"].describer)
        stability = None
        if view.name in cfg.stability_views:
            say(f"{view.name}: {STATIC_FRAMES} frames of a static camera per room")
            noise = max(STATIC_NOISE, cfg.noise)
            stability = static_stability(view, rooms, panos, lis_model, place, noise=noise)
        values[view.name] = descs
        best = min(rotation["gist"]["ratio"], rotation["omnigist"]["ratio"])
        per_view[view.name] = {
            "calibration": {
                "model": view.calibration.model,
                "size": list(view.calibration.size),
                "xi": view.calibration.xi,
                "pitch_deg": view.pitch_deg,
            },
            "rotation": rotation,
            "rotation_target": {
                "lis_over_best_baseline": rotation["lis"]["ratio"] / best,
                "bound": "<= 0.5",
                "reached": bool(rotation["lis"]["ratio"] <= 0.5 * best),
            },
            "layout": layout,
            "stability": stability,
        }
    agreement = _agreement(values, rooms, views, made) if len(views) > 1 else []
    scale = scale_figures(kept, labels, rooms) if set(SCALE_PAIR) <= set(labels) else None
    say("mirror ring: the real mirror images, cut and brightened, and the photographs")
    ring = ring_eval.run(cfg.data_dir, quick=cfg.ring_quick) if cfg.ring else None
    report = {
        "rooms": [{"pano": r.name, "room": r.room, "label": r.label} for r in rooms],
        "turns_deg": list(cfg.turns_deg),
        "noise_grey": cfg.noise,
        "yaw_blur_deg": cfg.yaw_blur_deg,
        "views": per_view,
        "lis_band_deg": list(place.lis.elevation_deg) if place.lis.elevation_deg else None,
        "place_agreement": agreement,
        "two_sizes": scale,
        "mirror_ring": ring,
        "simulator": simulator_figures(progress=say) if cfg.simulator else None,
        "seconds": time.perf_counter() - t0,
    }
    return report


#: the simulator's figures' commands (:func:`simulator_figures`)
SIM_PLACE = "omnihelm eval place --quick"
SIM_LAYOUT = "omnihelm eval layout --buildings 1 --frames 20 --groups room"
SIM_CAMERAS = "omnihelm eval place --cameras --quick"
SIM_SCALE = "python -m tools.scale_invariance --train 30"


def simulator_figures(progress: Callable[[str], None] | None = None) -> dict:
    """The simulator's figures of the same measures, from the existing evals' quick forms
    (:data:`SIM_PLACE`: its rotation sweep; :data:`SIM_LAYOUT`: the rooms of 20 frames of
    building 1; :data:`SIM_CAMERAS`: one place model across four cameras, the worst pair's
    precision over its own camera's; :data:`SIM_SCALE`: building 1's route at 640x480 and
    1280x1024, :func:`pipeline.eval.scale.compare`). A static camera and the mirror ring have no
    simulator eval."""
    from pipeline.eval import layout as layout_eval
    from pipeline.eval import place as place_eval
    from pipeline.eval import place_cameras
    from pipeline.eval import scale as scale_eval
    from sim.session import SimOptions, SimSession

    say = progress or (lambda msg: None)
    say(f"simulator: {SIM_PLACE} (its rotation sweep)")
    p = place_eval.run(place_eval.PlaceEvalConfig.quick(), progress=None)
    curves = p["rotation"]["methods"]
    rotation = {
        "command": SIM_PLACE,
        "lis": curves["lis-n8"]["mean_normalised"],
        "gist": curves["gist"]["mean_normalised"],
        "omnigist": curves["omnigist"]["mean_normalised"],
        "note": "mean (not median) distance of the rotation walk over the mean between places",
    }
    say(f"simulator: {SIM_LAYOUT}")
    lrep = layout_eval.run(
        layout_eval.LayoutEvalConfig(buildings=(1,), frames=20, groups=("room",))
    )
    layout = {"command": SIM_LAYOUT}
    for mode, name in (("estimated", "estimated"), ("known", "given")):
        room = next((g for g in lrep["summary"][mode] if g["group"] == "room"), {})
        layout[name] = room.get("mean_iou")
    say(f"simulator: {SIM_CAMERAS}")
    c = place_cameras.run(place_cameras.CamerasEvalConfig.quick())
    cameras = {
        "command": SIM_CAMERAS,
        "worst_of_own": c["target"]["value"],
        "reached": c["target"]["reached"],
        "pairs": [
            {k: r.get(k) for k in ("train", "test", "precision", "of_own")}
            for r in c["bands"]["shared"]
        ],
    }
    say(f"simulator: {SIM_SCALE}")
    session = SimSession(SimOptions(building=1, walk="route", frames=300))
    n = session.walk.n_frames
    train = [int(k) for k in np.linspace(0, n - 1, 30).astype(int) if k not in scale_eval.FRAMES]
    srep = scale_eval.compare(session, scale_eval.FRAMES, train=train)
    row = next(iter(srep["versus"].values()))
    rels = [x["rel"] for x in row["layouts"] if x["rel"] is not None]
    two = {
        "command": SIM_SCALE,
        "arc_rel_median": row["arc_rel_median"],
        "arc_rel_median_long": row["arc_rel_median_long"],
        "layout_within": sum(r <= scale_eval.TARGET_REL for r in rels),
        "layout_frames": len(row["layouts"]),
        "same_label": float(np.mean([a == b for a, b in zip(*row["place"].values(), strict=True)])),
    }
    return {
        "rotation": rotation,
        "layout": layout,
        "place_cameras": cameras,
        "two_sizes": two,
    }


# ---------------------------------------------------------------- output
def _f(x, fmt="{:.2f}") -> str:
    return "-" if x is None else fmt.format(x)


def format_tables(report: dict) -> str:
    """The report as text tables (what ``omnihelm eval real`` prints)."""
    sim = report.get("simulator") or {}
    srot, slay = sim.get("rotation") or {}, sim.get("layout") or {}
    lines = [
        f"Real rooms: {len(report['rooms'])} panoramas (ZInD, LGT-Net), turns "
        f"{report['turns_deg'][0]}..{report['turns_deg'][-1]} deg "
        f"({len(report['turns_deg'])}), sensor noise {report['noise_grey']:g} grey levels, "
        f"yaw blur {report['yaw_blur_deg']:g} deg, {report['seconds']:.0f} s",
        "",
        "Rotation ratio (median distance to itself turned / median between rooms; lower is "
        "better; target LIS <= 0.5 x the better baseline; lost: turned frames farther than the "
        "room's nearest other room; means: the ratio of the means)",
        f"{'calibration':<15}{'LIS':>7}{'Gist':>7}{'OmniG':>7}{'LIS/best':>10}  reached"
        "  lost LIS/Gist/OmniG  means LIS/Gist/OmniG",
    ]
    for name, v in report["views"].items():
        r, t = v["rotation"], v["rotation_target"]
        lines.append(
            f"{name:<15}{_f(r['lis']['ratio']):>7}{_f(r['gist']['ratio']):>7}"
            f"{_f(r['omnigist']['ratio']):>7}{_f(t['lis_over_best_baseline']):>10}  "
            f"{'yes' if t['reached'] else 'NO ':<7}  "
            + "/".join(f"{100 * r[n]['lost']:.0f}%" for n in ("lis", "gist", "omnigist")).ljust(19)
            + "  "
            + "/".join(_f(r[n]["ratio_of_means"]) for n in ("lis", "gist", "omnigist"))
        )
    if srot:
        lines.append(
            f"{'simulator':<15}{_f(srot['lis']):>7}{_f(srot['gist']):>7}"
            f"{_f(srot['omnigist']):>7}{_f(srot['lis'] / min(srot['gist'], srot['omnigist'])):>10}"
            f"  ({srot['command']}; {srot['note']})"
        )
    else:
        lines.append("simulator: not run (--quick); omnihelm eval place gives its rotation sweep")
    lines += [
        "",
        "Layout: mean 2D IoU against the human floor polygon (ZInD's layout_raw, LGT-Net's "
        "corners; no layout = 0; median; share with a layout), and against the visible layout "
        "(the floor the panorama sees, where the annotation gives one), estimated / given",
        f"{'calibration':<15}{'estimated':>22}{'ceiling given':>24}{'visible layout':>24}",
    ]
    for name, v in report["views"].items():
        cells = []
        for mode in ("estimated", "given"):
            m = v["layout"][mode]
            cells.append(
                f"{m['mean_iou']:.2f} ({m['median_iou']:.2f}; {100 * m['with_layout']:.0f}%)"
            )
        seen = [v["layout"][mode].get("mean_iou_visible") for mode in ("estimated", "given")]
        n_seen = v["layout"]["estimated"].get("visible", 0)
        seen_text = f"{_f(seen[0])} / {_f(seen[1])} of {n_seen}" if n_seen else "-"
        lines.append(f"{name:<15}{cells[0]:>22}{cells[1]:>24}{seen_text:>24}")
    if slay:
        lines.append(
            f"{'simulator':<15}{_f(slay.get('estimated')):>22}{_f(slay.get('given')):>24}"
            f"  ({slay['command']})"
        )
    else:
        lines.append("simulator: not run (--quick); omnihelm eval layout gives its rooms' IoU")
    lines += [
        "",
        "Layout on the panoramas taken inside their room (mean IoU, no layout = 0; of the "
        f"layouts with confidence >= {CONFIDENT}: how many, and the share with IoU >= "
        f"{CONFIDENT_IOU}, target >= {CONFIDENT_SHARE:.0%})",
        f"{'calibration':<15}{'estimated':>26}{'ceiling given':>26}"
        "  outline in view: floor / ceiling boundary",
    ]
    for name, v in report["views"].items():
        cells = []
        for mode in ("estimated", "given"):
            m = v["layout"][mode]
            c = m["confidence"]
            share = "-" if c["confident_iou_share"] is None else f"{c['confident_iou_share']:.0%}"
            cells.append(f"{_f(m['mean_iou_inside'])} of {m['inside']} ({c['confident']}: {share})")
        seen = [m.get(f"{b}_in_view_inside") for b in ("floor", "ceiling")]
        seen_text = " / ".join("-" if x is None else f"{x:.0%}" for x in seen)
        lines.append(f"{name:<15}{cells[0]:>26}{cells[1]:>26}  {seen_text}")
    lines += [
        "",
        "Place: a model of the rooms through one calibration, the rooms through another "
        "classified by it (label agreement / same room)",
        f"{'model':<15}{'frames':<15}{'LIS':>11}{'Gist':>11}{'OmniGist':>11}"
        f"{'LIS: own room max / others min, closer':>42}",
    ]
    for row in report["place_agreement"]:
        cells = [
            f"{row[n]['label_agreement']:.2f}/{row[n]['same_room']:.2f}"
            for n in ("lis", "gist", "omnigist")
        ]
        d = row["lis"]
        extra = (
            f"{d['same_room_max']:>20.1f} / {d['different_min']:.1f}, {d['closer']:.2f}"
            if "closer" in d
            else ""
        )
        lines.append(
            f"{row['train']:<15}{row['test']:<15}" + "".join(f"{c:>11}" for c in cells) + extra
        )
    band = report.get("lis_band_deg")
    if band:
        lines.append(
            f"LIS band of elevations (seen by every calibration): {band[0]:.1f}..{band[1]:.1f} deg"
        )
    cams = sim.get("place_cameras")
    if cams:
        worst = cams["worst_of_own"]
        lines.append(
            f"simulator: a model through one camera, the walks through the others: worst pair "
            f"{_f(None if worst is None else 100 * worst, '{:.0f}')} % of its own camera's "
            f"precision (target >= 90 %: {_reached(cams['reached'])}; {cams['command']})"
        )
    else:
        lines.append(
            "simulator: not run (--quick); omnihelm eval place --cameras gives one model "
            "across four cameras"
        )
    lines += _stability_table(report) + _two_sizes_table(report) + _ring_table(report)
    return "\n".join(lines) + "\n"


def _reached(ok: bool) -> str:
    return "reached" if ok else "not reached"


def _stability_table(report: dict) -> list[str]:
    rows = [(n, v["stability"]) for n, v in report["views"].items() if v.get("stability")]
    if not rows:
        return []
    first = rows[0][1]
    out = [
        "",
        f"Static camera: {first['frames']} frames of each room, each with its own sensor noise "
        f"({first['noise_grey']:g} grey levels), through one front end (target: width and length "
        f"within {STABLE_REL:.0%} of their median in every room with layouts)",
        f"{'calibration':<15}{'each frame alone':>18}{'in sequence':>14}{'layouts given':>15}"
        "  judged on   target",
    ]
    for name, st in rows:
        per, seq, t = st["per_frame"], st["sequence"], st["target"]
        out.append(
            f"{name:<15}{per['holding']:>10} of {per['rooms']:<5}{seq['holding']:>6} of "
            f"{seq['rooms']:<5}{seq['layouts_per_room']:>12.1f}    {st['judged_on']:<11}"
            f"{t['holding']} of {t['rooms']}: {_reached(t['reached'])}"
        )
    out.append(
        "(each frame alone: the layout one frame gives after a start; in sequence: the layout "
        "the wearer holds on each of the ten frames in order, per room; simulator: no such eval)"
    )
    return out


def _two_sizes_table(report: dict) -> list[str]:
    two = report.get("two_sizes")
    sim = (report.get("simulator") or {}).get("two_sizes")
    out = ["", "The same scene at two sizes (target: each within 5 %)"]
    if not two:
        out.append(f"real: not run (needs {' and '.join(SCALE_PAIR)})")
    else:
        ln, lay, pl = two["lines"], two["layout"], two["place"]
        out += [
            f"real rooms, {two['pair'][0]} against {two['pair'][1]}:",
            f"  lines: matched {ln['matched']} of {ln['lines'][0]} / {ln['lines'][1]}, angular "
            f"length median |ratio - 1| {_f(ln['arc_rel_median'], '{:.1%}')} (all), "
            f"{_f(ln['arc_rel_median_long'], '{:.1%}')} ({ln['matched_long']} of >= 20 deg): "
            f"{_reached(ln['target']['reached'])}",
        ]
        for mode in ("estimated", "given"):
            m = lay[mode]
            out.append(
                f"  layout, ceiling {mode}: {m['within']} of {m['rooms']} rooms within 5 % "
                f"(laid out at both sizes: {m['both_laid']}, median "
                f"{_f(m['rel_median'], '{:.1%}')}): {_reached(m['reached'])}"
            )
        out.append(
            f"  place label (a model of the other rooms at each size): the same for "
            f"{_f(pl['same_label'], '{:.0%}')} of the panoramas: {_reached(pl['reached'])}"
        )
    if sim:
        out.append(
            f"simulator ({sim['command']}): lines {_f(sim['arc_rel_median'], '{:.1%}')} (all), "
            f"{_f(sim['arc_rel_median_long'], '{:.1%}')} (>= 20 deg); layout within 5 % on "
            f"{sim['layout_within']} of {sim['layout_frames']} frames; the same label "
            f"{_f(sim['same_label'], '{:.0%}')}"
        )
    else:
        out.append("simulator: not run (--quick); python -m tools.scale_invariance gives it")
    return out


def _ring_table(report: dict) -> list[str]:
    ring = report.get("mirror_ring")
    if not ring:
        return []
    out = [
        "",
        "Mirror ring on the real mirror images, cut and brightened (centre error, % of the "
        "calibrated image's width; score)",
        f"{'mirror':<9}{'variant':<15}{'scale':>6}{'centre':>9}{'score':>8}",
    ]
    for m in ring["mirrors"]:
        err = f"{m['centre_error_pct']:.2f}" if m["found"] else "refused"
        out.append(f"{m['mirror']:<9}{m['variant']:<15}{m['scale']:>6g}{err:>9}{m['score']:>8.2f}")
    photos = ring["photographs"]
    out += [
        f"centre within 2 % on every image: worst {_f(ring['centre_error_max_pct'])} %: "
        f"{_reached(ring['centre_target']['reached'])}",
        f"photographs: {sum(p['refused'] for p in photos)} of {len(photos)} refused; the worst "
        f"mirror's score {ring['worst_mirror_score']:.2f} / the best photograph's "
        f"{ring['best_photograph_score']:.2f} = {_f(ring['margin'])} (target >= 1.5): "
        f"{_reached(ring['margin_target']['reached'])}",
        "(simulator: no such eval)",
    ]
    return out


def write_plots(report: dict, out_dir: Path) -> list[Path]:
    """``real_rotation.png``: per calibration, each descriptor's median distance to the turned
    frames (in between-room medians) against the turn. Returns the paths written."""
    from pipeline.eval.place_report import check_plotting

    check_plotting()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    views = report["views"]
    fig, axes = plt.subplots(1, len(views), figsize=(3.6 * len(views), 3.0), squeeze=False)
    for ax, (name, v) in zip(axes[0], views.items(), strict=True):
        for desc, r in v["rotation"].items():
            if r["curve"] is not None:
                ax.plot(report["turns_deg"], r["curve"], marker=".", label=desc)
        ax.axhline(1.0, color="grey", lw=0.8, ls=":")
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("turn about the mirror axis, deg")
        ax.set_xticks(range(0, 361, 90))
    axes[0][0].set_ylabel("distance / between rooms")
    axes[0][-1].legend(fontsize=8)
    fig.tight_layout()
    path = out_dir / "real_rotation.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [path]


__all__ = [
    "QUICK_TURNS_DEG",
    "SCALE_PAIR",
    "STABLE_REL",
    "STATIC_FRAMES",
    "STATIC_NOISE",
    "TURNS_DEG",
    "VIEW_NAMES",
    "RealEvalConfig",
    "RealRoom",
    "View",
    "calibrations",
    "confidence_calibration",
    "equirect_lookup",
    "format_tables",
    "imu_at_rest",
    "load_lgtnet_rooms",
    "load_rooms",
    "load_zind_rooms",
    "render",
    "room_labels",
    "run",
    "scale_figures",
    "shared_place",
    "simulator_figures",
    "static_frames",
    "static_stability",
    "two_sizes",
    "write_plots",
]

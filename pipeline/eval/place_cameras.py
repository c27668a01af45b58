"""Place models across cameras (``omnihelm eval place --cameras``): one model, many helmets.

The simulator's labelled walks (building 3, every place class: corridor, room, door, stairs,
elevator) are rendered through several calibrations (:data:`CAMERAS`): the simulated helmet's
(``sim.session.default_calibration("omni")``, 640x480), the same mirror at another size
(1280x1024), another mirror (the real ``catadioptric/outdoor_mei.yaml``, Mei's model, xi 1.52,
its crop scaled to 615x500, with its mirror ring measured on its real image) and the helmet's
with the head pitched by :attr:`CamerasEvalConfig.tilt_deg` (15 degrees) over the whole walk.
Every frame is described with the IMU's vertical (the true down of the frame, as a head at rest
measures it) as the vanishing points' prior.

For each ordered pair (A, B): a LIS place model made of the training walk through A (the
building's route, seed 1, visit 0) classifies the test walk through B (another route, seed 2,
another visit: other textures and lighting) by 1-NN (:func:`pipeline.place.nearest`), precision
= share of test frames labelled right. The target (issue 17 item 4): precision of A -> B
>= 90 % of A -> A's.

Three bands of elevations (:attr:`pipeline.lis.LisConfig.elevation_deg`):

- ``default``: the default band, :data:`pipeline.lis.HORIZON_BAND_DEG` (-20..20 degrees), what
  a model made with the default settings uses (the simulated helmet's default model too); the
  target is measured on it;
- ``shared``: the band every camera sees (the intersection of their
  :func:`pipeline.lis.field_of_view`);
- ``own``: each model its training camera's field of view (``elevation_deg = ""``);

a pair whose test camera does not see enough of the band is refused, with the reason
(:meth:`pipeline.place.PlaceModel.check_compatible`), as ``classify`` and the daemon would;
a camera that sees part of the band is classified on the rings both see
(:meth:`pipeline.place.PlaceModel.for_camera`).

**Cut cameras** (:func:`cut_camera`, ``cuts`` of the report): what classifying on the overlap
costs. The first camera (the helmet, 640x480) with its mirror ring narrowed so that it sees the
default band only up to (``top`` cut) or from (``bottom`` cut) an elevation, leaving
:attr:`CamerasEvalConfig.cut_overlaps_deg` of the band seen; the test walk's frames are the
uncut camera's (the ring only says which pixels carry the mirror: a narrower ring is a camera
whose mirror shows less), their lines found again inside the narrower ring. Every ``default``
model classifies them on the rings both see, refused or not by
:data:`pipeline.lis.MIN_OVERLAP_DEG` (``refused`` says which): precision, and of the model's
own camera's.

Everything a run depends on is in :class:`CamerasEvalConfig`; :func:`run` returns a JSON-ready
dict, :func:`format_tables` prints it.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from pipeline.eval.frames import CACHE_VERSION, default_cache_dir, simulator_digest

#: the cameras, in the tables' order
CAMERAS = ("helmet-640", "helmet-1280", "mei-615", "helmet-tilt15")


@dataclass(frozen=True)
class CamerasEvalConfig:
    """Every tunable of the experiment.

    Attributes
    ----------
    building
        Building seed (3: every place class on the route, as ``omnihelm eval place``).
    train_frames, test_frames
        Frames of the training and test walks, spread evenly over each route.
    train_seed, test_seed, train_visit, test_visit
        Walk seeds and visits (the test walk: another route, other textures and lighting).
    n
        LIS rings (the place stage's default, 8).
    tilt_deg
        Head pitch of the tilted camera, degrees.
    cameras
        Names of :data:`CAMERAS`.
    cut_overlaps_deg
        The cut cameras' overlaps with the default band, degrees (module docstring; () none).
    cache_dir
        Rendered frames are kept there (None: not kept).
    """

    building: int = 3
    train_frames: int = 240
    test_frames: int = 240
    train_seed: int = 1
    test_seed: int = 2
    train_visit: int = 0
    test_visit: int = 1
    n: int = 8
    tilt_deg: float = 15.0
    cameras: tuple[str, ...] = CAMERAS
    cut_overlaps_deg: tuple[float, ...] = (35.0, 30.0, 25.0, 20.0, 15.0, 10.0, 5.0)
    cache_dir: Path | None = field(default_factory=default_cache_dir)

    def __post_init__(self) -> None:
        for name in ("train_frames", "test_frames"):
            if getattr(self, name) < 10:
                raise ValueError(f"{name} must be >= 10, got {getattr(self, name)}")
        unknown = [c for c in self.cameras if c not in CAMERAS]
        if unknown or len(self.cameras) < 2:
            raise ValueError(f"cameras {list(self.cameras)}: expected >= 2 of {list(CAMERAS)}")

    @classmethod
    def quick(cls, **kw) -> CamerasEvalConfig:
        """A small run for tests and smoke checks: 40 frames a walk, two cuts."""
        return cls(
            **({"train_frames": 40, "test_frames": 40, "cut_overlaps_deg": (20.0, 10.0)} | kw)
        )


@dataclass(frozen=True)
class Camera:
    """A calibration and the head's pitch it is worn with."""

    name: str
    calibration: object
    pitch_deg: float = 0.0


def cameras(cfg: CamerasEvalConfig) -> list[Camera]:
    """The :class:`Camera` s of ``cfg.cameras`` (module docstring)."""
    from pipeline.eval.real_data import default_data_dir, mei_calibration
    from sim.session import default_calibration

    make = {
        "helmet-640": lambda: Camera("helmet-640", default_calibration("omni")),
        "helmet-1280": lambda: Camera("helmet-1280", default_calibration("omni", (1280, 1024))),
        "mei-615": lambda: Camera("mei-615", mei_calibration(default_data_dir()).scaled(0.5)),
        "helmet-tilt15": lambda: Camera(
            "helmet-tilt15", default_calibration("omni"), float(cfg.tilt_deg)
        ),
    }
    return [make[name]() for name in cfg.cameras]


def _rot_y(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


#: a cut camera's edge lies this far past the ring boundary of the overlap, degrees: the ring
#: beyond is then missed by far more than :data:`pipeline.lis.FOV_RING_SLACK` of it
CUT_MARGIN_DEG = 1.0


def cut_camera(camera: Camera, side: str, edge_deg: float) -> Camera:
    """``camera`` (a catadioptric one, elevation growing with the image radius, as the
    helmet's) with its mirror ring narrowed so that its :func:`pipeline.lis.field_of_view`
    ends at ``edge_deg`` (``side`` "top": it sees up to there; "bottom": from there), within
    0.1 degree: the ring's outer (inner) radius found by bisection.

    Raises
    ------
    ValueError
        ``side`` is not "top" or "bottom", or ``edge_deg`` is outside the camera's view.
    """
    from hal.calibration.types import MirrorRing
    from pipeline.lines import BearingTable
    from pipeline.lis import field_of_view

    if side not in ("top", "bottom"):
        raise ValueError(f"cut side {side!r}: expected 'top' or 'bottom'")
    ring = camera.calibration.mirror
    (cx, cy), (r0, r1) = ring.center, ring.radius
    f0, f1 = field_of_view(BearingTable.from_calibration(camera.calibration))
    if not f0 < edge_deg < f1:
        raise ValueError(f"cut at {edge_deg} deg: outside {camera.name}'s view {f0:.1f}..{f1:.1f}")

    def with_radius(r: float):
        radii = (r0, r) if side == "top" else (r, r1)
        return camera.calibration.with_mirror(MirrorRing((cx, cy), radii))

    a, b = r0, r1  # the edge grows with the radius on this mirror
    for _ in range(40):
        mid = 0.5 * (a + b)
        try:
            fov = field_of_view(BearingTable.from_calibration(with_radius(mid)))
            e = fov[1] if side == "top" else fov[0]
        except ValueError:  # no band left: too narrow
            e = -90.0 if side == "top" else 90.0
        if abs(e - edge_deg) < 0.05:
            break
        a, b = (mid, b) if e < edge_deg else (a, mid)
    name = f"{camera.name}-{side}{edge_deg:+.0f}"
    return Camera(name, with_radius(mid), camera.pitch_deg)


def render_walk(
    cfg: CamerasEvalConfig, camera: Camera, seed: int, visit: int, frames: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(images (N, H, W) uint8, down_cam (N, 3), places (N,) str)`` of the route walk
    ``seed`` through ``camera`` (the head pitched by its ``pitch_deg`` about the helmet's
    left axis), rendered or read back from ``cfg.cache_dir``."""
    from sim.render import Renderer
    from sim.session import SimOptions, SimSession

    session = SimSession(
        SimOptions(building=cfg.building, walk="route", frames=frames, seed=seed, visit=visit)
    )
    view = session.view()
    tilt = view.R_bc.T @ _rot_y(camera.pitch_deg) @ view.R_bc
    poses = [view.camera_pose(k) for k in range(frames)]
    R_wc = np.stack([R @ tilt for R, _ in poses])
    down = R_wc[:, 2, :] * -1.0  # world down (-z) in the camera frame: row 2 of R_wc, negated
    places = np.array([str(view.truth(k)["place"]) for k in range(frames)])
    path = None
    if cfg.cache_dir is not None:
        key = {
            "v": CACHE_VERSION,
            "sim": simulator_digest(),
            "building": cfg.building,
            "seed": seed,
            "visit": visit,
            "frames": frames,
            "calibration": camera.calibration.fingerprint(),
            "pitch": camera.pitch_deg,
        }
        digest = hashlib.sha1(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]
        path = Path(cfg.cache_dir) / f"cameras-{digest}.npy"
        if path.is_file():
            images = np.load(path)
            w, h = camera.calibration.size
            if images.shape == (frames, h, w):
                return images, down, places
    renderer = Renderer(session.building, camera.calibration, visit=visit)
    images = np.stack(
        [
            renderer.render(
                R_wc[k],
                poses[k][1],
                noise_sigma=0.0,
                rng=np.random.default_rng([seed, visit, k]),
                lines=False,
                time_s=float(session.walk.frame_t[k]),
            ).image
            for k in range(frames)
        ]
    )
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.npy")
        np.save(tmp, images)
        tmp.replace(path)
    return images, down, places


def _lines(camera: Camera, images: np.ndarray, down: np.ndarray):
    """Each frame's lines, line classes and vanishing points (the IMU's vertical as prior)."""
    from pipeline.lines import BearingTable, LineConfig, extract_lines
    from pipeline.vanishing import classify_lines

    table = BearingTable.from_calibration(camera.calibration)
    out = []
    for im, g in zip(images, down, strict=True):
        lines = extract_lines(im, table, LineConfig())
        vps, labels = classify_lines(lines, gravity_cam=g)
        out.append((lines, labels, vps, g))
    return table, out


def _model(values: np.ndarray, places: np.ndarray, camera: Camera, table, n: int, band):
    """The LIS model of ``values``, binned over ``band`` from the lines and vanishing points of
    :func:`_lines` (the default settings) through ``camera`` (its bearing ``table``)."""
    from pipeline.descriptors import LisDescriber
    from pipeline.lis import LisConfig
    from pipeline.place import PlaceModel

    describer = LisDescriber(table, n, lis=LisConfig(n=n, elevation_deg=band))
    return PlaceModel.from_describer(describer, values, places.tolist(), camera.calibration)


def run(
    cfg: CamerasEvalConfig | None = None, progress: Callable[[str], None] | None = None
) -> dict:
    """Every figure of the module docstring; a JSON-ready dict."""
    from pipeline import lis
    from pipeline.place import ModelError, nearest

    cfg = cfg or CamerasEvalConfig()
    say = progress or (lambda msg: None)
    t0 = time.perf_counter()
    cams = cameras(cfg)
    walks = {}
    for cam in cams:
        say(f"{cam.name}: rendering and describing the walks")
        for role, seed, visit, frames in (
            ("train", cfg.train_seed, cfg.train_visit, cfg.train_frames),
            ("test", cfg.test_seed, cfg.test_visit, cfg.test_frames),
        ):
            images, down, places = render_walk(cfg, cam, seed, visit, frames)
            table, described = _lines(cam, images, down)
            walks[cam.name, role] = (table, described, places)
    fov = {c.name: lis.field_of_view(walks[c.name, "train"][0]) for c in cams}
    shared = (max(f[0] for f in fov.values()), min(f[1] for f in fov.values()))

    def values(name: str, role: str, band) -> np.ndarray:
        cfg_lis = lis.LisConfig(n=cfg.n, elevation_deg=band)
        return np.stack(
            [
                lis.describe(ls, lab, cfg_lis, vps, g).values
                for ls, lab, vps, g in walks[name, role][1]
            ]
        )

    bands = {}
    default = lis.LisConfig().elevation_deg
    models, own_precision = {}, {}  # the default band's, for the cut cameras
    for mode in ("default", "shared", "own"):
        rows = []
        for a in cams:
            band = {"default": default, "shared": shared}.get(mode, fov[a.name])
            model = _model(
                values(a.name, "train", band),
                walks[a.name, "train"][2],
                a,
                walks[a.name, "train"][0],
                cfg.n,
                band,
            )
            own = None
            for b in cams:
                row = {"train": a.name, "test": b.name, "band_deg": list(band)}
                try:
                    model.check_compatible(
                        descriptor="lis",
                        n=cfg.n,
                        fingerprint=b.calibration.fingerprint(),
                        field_of_view=fov[b.name],
                        what="model",
                    )
                except ModelError as exc:
                    rows.append(row | {"precision": None, "refused": str(exc)})
                    continue
                truth = walks[b.name, "test"][2]
                pred = [nearest(model, q)[0] for q in values(b.name, "test", band)]
                row["precision"] = float(np.mean(np.array(pred) == truth))
                if b.name == a.name:
                    own = row["precision"]
                rows.append(row)
            if mode == "default":
                models[a.name], own_precision[a.name] = model, own
            for row in rows[-len(cams) :]:
                if row["precision"] is not None and own:
                    row["of_own"] = row["precision"] / own
        bands[mode] = rows
    cuts = _cuts(cfg, cams[0], models, own_precision, say) if cfg.cut_overlaps_deg else []
    cross = [r for r in bands["default"] if r["train"] != r["test"]]
    worst = min((r.get("of_own", 0.0) for r in cross), default=None)
    return {
        "config": {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(cfg).items()},
        "cameras": {
            c.name: {
                "model": c.calibration.model,
                "size": list(c.calibration.size),
                "xi": c.calibration.xi,
                "pitch_deg": c.pitch_deg,
                "field_of_view_deg": list(fov[c.name]),
            }
            for c in cams
        },
        "default_band_deg": list(default),
        "shared_band_deg": list(shared),
        "classes": {
            role: {
                str(k): int(v)
                for k, v in zip(
                    *np.unique(walks[cams[0].name, role][2], return_counts=True), strict=True
                )
            }
            for role in ("train", "test")
        },
        "bands": bands,
        "cuts": cuts,
        "target": {
            "what": "precision A -> B / A -> A, default band, worst pair",
            "value": worst,
            "bound": ">= 0.9",
            "reached": bool(worst is not None and worst >= 0.9),
        },
        "seconds": time.perf_counter() - t0,
    }


def _cuts(cfg: CamerasEvalConfig, base: Camera, models: dict, own: dict, say) -> list[dict]:
    """The cut cameras' rows (module docstring): per side, overlap and default model, the
    precision on the rings both see, of the model's own camera's, and the refusal if any."""
    from pipeline import lis
    from pipeline.place import nearest

    lo, hi = lis.LisConfig().elevation_deg
    w = (hi - lo) / cfg.n
    images, down, truth = render_walk(cfg, base, cfg.test_seed, cfg.test_visit, cfg.test_frames)
    grid = lis.LisConfig(n=cfg.n, elevation_deg=(lo, hi))
    rows = []
    for side in ("top", "bottom"):
        for overlap in cfg.cut_overlaps_deg:
            edge = lo + overlap + CUT_MARGIN_DEG if side == "top" else hi - overlap - CUT_MARGIN_DEG
            cam = cut_camera(base, side, edge)
            say(f"{cam.name}: the test walk through the cut ring")
            table, described = _lines(cam, images, down)
            f = lis.field_of_view(table)
            values = np.stack(
                [lis.describe(d[0], d[1], grid, d[2], d[3]).values for d in described]
            )
            for name, model in models.items():
                row = {
                    "side": side,
                    "camera": cam.name,
                    "field_of_view_deg": list(f),
                    "train": name,
                    "refused": lis.check_field_of_view((lo, hi), cfg.n, f, model.field_of_view),
                }
                m, rings = model.for_camera(f)
                row["rings"] = list(rings)
                row["overlap_deg"] = (rings[1] - rings[0]) * w
                if rings[0] == rings[1]:
                    rows.append(row | {"precision": None})
                    continue
                q = lis.restrict_rings(values, cfg.n, rings)
                pred = np.array([nearest(m, v)[0] for v in q])
                row["precision"] = float(np.mean(pred == truth))
                row["of_own"] = row["precision"] / own[name] if own[name] else None
                rows.append(row)
    return rows


def _cuts_table(rows: list[dict]) -> list[str]:
    if not rows:
        return []
    names = list(dict.fromkeys(r["train"] for r in rows))
    out = [
        "\ncut cameras (the first camera's ring narrowed), default band: precision (of own)",
        f"  {'side':6s} {'fov':>13s} {'overlap':>7s}  " + "  ".join(f"{n:>16s}" for n in names),
    ]
    for key in dict.fromkeys((r["side"], r["camera"]) for r in rows):
        group = [r for r in rows if (r["side"], r["camera"]) == key]
        lo, hi = group[0]["field_of_view_deg"]
        cells = []
        for r in group:
            if r["precision"] is None:
                cells.append(f"{'-':>16s}")
            else:
                mark = "*" if r["refused"] else " "
                cells.append(f"{100 * r['precision']:5.1f} % ({100 * r['of_own']:3.0f} %){mark}")
        out.append(
            f"  {key[0]:6s} {lo:5.1f}..{hi:5.1f} {group[0]['overlap_deg']:5.1f}  "
            + "  ".join(cells)
        )
    out.append("  (* refused by the place stage: the overlap is below the least it classifies on)")
    return out


def format_tables(report: dict) -> str:
    """The report as text tables: the cameras, then per band the precision of each pair."""
    out = ["cameras (field of view: elevations seen at every azimuth, deg)"]
    for name, c in report["cameras"].items():
        lo, hi = c["field_of_view_deg"]
        out.append(
            f"  {name:14s} {c['model']} {c['size'][0]}x{c['size'][1]} xi {c['xi']:.2f} "
            f"pitch {c['pitch_deg']:.0f}  fov {lo:.1f}..{hi:.1f}"
        )
    lo, hi = report["default_band_deg"]
    out.append(f"default band: {lo:.1f}..{hi:.1f} deg")
    lo, hi = report["shared_band_deg"]
    out.append(f"shared band: {lo:.1f}..{hi:.1f} deg")
    for mode, rows in report["bands"].items():
        out.append(f"\nprecision, train -> test ({mode} band), in brackets of the own camera's")
        for r in rows:
            if r["precision"] is None:
                out.append(f"  {r['train']:14s} -> {r['test']:14s} refused: {r['refused']}")
            else:
                of = f" ({100 * r['of_own']:.0f} %)" if "of_own" in r else ""
                out.append(
                    f"  {r['train']:14s} -> {r['test']:14s} {100 * r['precision']:5.1f} %{of}"
                )
    out += _cuts_table(report.get("cuts", []))
    t = report["target"]
    value = "n/a" if t["value"] is None else f"{100 * t['value']:.0f} %"
    state = "reached" if t["reached"] else "not reached"
    out.append(f"\ntarget: {t['what']}: {value} ({t['bound']}): {state}")
    return "\n".join(out) + "\n"


__all__ = [
    "CAMERAS",
    "CUT_MARGIN_DEG",
    "Camera",
    "CamerasEvalConfig",
    "cameras",
    "cut_camera",
    "format_tables",
    "run",
]

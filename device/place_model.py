"""The default place model of the simulated helmet: made at set-up, loaded by the daemon.

A place model is made through one calibration (``omnihelm train``); a LIS model classifies the
frames of any camera that sees enough of its band of elevations (on the rings both see). This one
bins the default band, :data:`pipeline.lis.HORIZON_BAND_DEG` (-20..20 degrees about the horizon),
not the simulated mirror's whole field of view (-41.4..23.9 deg): the horizon band is what the
helmets' mirrors share (the simulated one at every size, the real Mei mirror of
``outdoor_mei.yaml``, -20.0..23.7; the reasons in :mod:`pipeline.lis`), so this model serves any
helmet that sees it as a start until the helmet has its own, and a camera that does not (the lab's
downward OCam crop, -87.7..-32.4) is refused, saying which elevations are missing. A real helmet is
configured with its own (``[pipeline] place_model``). The simulated helmet's (``omnihelm run`` with
no arguments) is made by ``omnihelm train --sim``, which the set-up step (``make``'s venv target)
runs: the daemon only loads it, and without it starts with the place slot empty and the reason
naming that command (nothing is trained on the start path). It is trained on OTHER buildings than
the built-in route walks (buildings :data:`TRAIN_BUILDINGS`, the survey route of each,
:data:`TRAIN_FRAMES` frames spread along it), so the route's place events are a test of
generalisation, not a replay of the training set. Deterministic: the same seeds give the same
model, byte for byte.

Why four buildings of 480 frames (was building 2 alone, 240 frames): a 1-NN model generalises to
an unseen building as far as its frames cover the ways a place can look. At 240 frames the route
is sampled about every 1.1 s of walking, so a doorway, crossed in about a second, has 15 frames;
on the held-out walks of buildings 1 and 3 (route and reverse, 5 fps, 4533 frames) the filtered
place was right 90.3 % of the frames, doors found 39 %, rooms 67 %. Denser (480 frames, about 2
a second) and more buildings (each its own furniture, textures and lighting) both add: 94.5 %
(one building), 95.6 % (four), doors 83 %, rooms 81 % (docs/place.md, "The simulated helmet's
default model"). The cost is the set-up's training (about 1.5 min here, the buildings on the
two cores' threads; 3 min on one) and the 1-NN search,
linear in the frames (0.25 -> 0.83 ms a frame here, the 1-NN's uint8 bound).

It is cached as ``place-model-<key>.npz`` (5.9 MB at 640x480) in the cache folder
(``$CACHE_DIRECTORY`` under systemd, else ``$XDG_CACHE_HOME/omnihelm`` or ``~/.cache/omnihelm``).
The key (:func:`model_key`) is a digest of all it is made from: the calibration's fingerprint,
the recipe (building, frames, descriptor), the place settings it is made with (``[lines]``,
``[place.vanishing]``, ``[place.lis]``: :meth:`pipeline.place.PlaceConfig.model_settings`) and the
source files of ``sim/``, ``hal/`` and
``pipeline/`` (not ``pipeline/eval/``): a change to the simulator, the camera model or the
descriptor makes a new key, so a stale model is never loaded (``make`` trains the new one; old
files may be deleted).

Chosen over shipping a binary in the repository: it follows the simulator's calibration and
code when they change, and what it is made of is this module's few lines.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import logging
import os
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from pipeline.place import PlaceConfig

log = logging.getLogger(__name__)

#: the buildings whose survey routes the default model is made of (none of the built-in walks')
TRAIN_BUILDINGS = (2, 4, 5, 6)
#: frames per building, spread along its route (about 2 a second of walking)
TRAIN_FRAMES = 480
DESCRIPTOR = "lis"


def cache_dir(env: dict[str, str] | None = None) -> Path:
    """Where the default model is cached (see the module docstring)."""
    env = dict(os.environ) if env is None else env
    if env.get("CACHE_DIRECTORY"):  # systemd's CacheDirectory=omnihelm
        return Path(env["CACHE_DIRECTORY"].split(":")[0])
    base = env.get("XDG_CACHE_HOME") or str(Path(env.get("HOME", "/tmp")) / ".cache")
    return Path(base) / "omnihelm"


def sim_camera_of(calibration: Any) -> str | None:
    """``omni`` / ``pinhole`` when ``calibration`` is the simulator's for that camera, else None."""
    from sim.session import CAMERAS, default_calibration

    fp = calibration.fingerprint()
    for camera in CAMERAS:
        if default_calibration(camera, calibration.size).fingerprint() == fp:
            return camera
    return None


def source_files(evaluations: bool = False) -> list[Path]:
    """The ``.py`` files the simulated helmet's model is made by (``sim/``, ``hal/``, ``pipeline/``
    but not ``pipeline/eval/``; with ``evaluations`` that too), sorted; found without importing
    them."""
    files: list[Path] = []
    for package in ("sim", "hal", "pipeline"):
        spec = importlib.util.find_spec(package)
        for root in spec.submodule_search_locations or ():
            for path in Path(root).rglob("*.py"):
                if evaluations or "eval" not in path.relative_to(root).parts:
                    files.append(path)
    return sorted(files)


def model_key(calibration: Any, place: PlaceConfig) -> str:
    """16 hex digits naming the default model of ``calibration`` made with the place settings
    ``place`` (see the module docstring)."""
    h = hashlib.sha256()
    recipe = (calibration.fingerprint(), TRAIN_BUILDINGS, TRAIN_FRAMES, DESCRIPTOR)
    h.update(repr(recipe).encode())
    h.update(json.dumps(place.model_settings(), sort_keys=True).encode())
    hash_sources(h)
    return h.hexdigest()[:16]


def hash_sources(h: Any, evaluations: bool = False) -> None:
    """Feed the hash ``h`` (a :mod:`hashlib` object) each of :func:`source_files`'s
    (``evaluations``) names and contents: what a cache made by these sources is keyed by."""
    for path in source_files(evaluations):
        h.update(path.name.encode())
        h.update(path.read_bytes())


def default_model_path(calibration: Any, place: PlaceConfig, folder: Path | None = None) -> Path:
    """Where the default model of ``calibration`` and ``place`` is cached (whether or not it
    exists)."""
    return (folder or cache_dir()) / f"place-model-{model_key(calibration, place)}.npz"


def train_sim_model(
    calibration: Any,
    camera: str,
    place: PlaceConfig,
    frames: int = TRAIN_FRAMES,
    buildings: tuple[int, ...] = TRAIN_BUILDINGS,
    workers: int | None = None,
):
    """A :class:`pipeline.place.PlaceModel` from the simulated survey routes of ``buildings``
    (``frames`` each), made with the place settings ``place``. The buildings are rendered and
    described on ``workers`` threads (None: one per core this process may use, at most one per
    building; the renderer's and the LIS's kernels release the GIL), their frames kept in the
    buildings' order: the same model whatever the threads."""
    from pipeline.lines import BearingTable
    from pipeline.place import PlaceModel

    table = BearingTable.from_calibration(calibration)

    def survey(building: int) -> tuple[list[np.ndarray], list[str]]:
        from sim.session import SimOptions, SimSession

        describer = place.describer(table)  # per thread: a describer keeps its own timings
        options = SimOptions(
            building=building, walk="route", frames=frames, camera=camera, size=calibration.size
        )
        view = SimSession(options).view()
        values, names = [], []
        for k in range(frames):
            image = view.render(k, lines=False).image
            values.append(np.asarray(describer.describe(image).values, dtype=np.float32))
            names.append(str(view.truth(k)["place"]))
        return values, names

    if workers is None:
        workers = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1
    with ThreadPoolExecutor(max(1, min(workers, len(buildings)))) as pool:
        parts = list(pool.map(survey, buildings))
    values = [v for part, _ in parts for v in part]
    names = [n for _, part in parts for n in part]
    log.info("default place model: %s", dict(sorted(Counter(names).items())))
    return PlaceModel.from_describer(place.describer(table), np.stack(values), names, calibration)


#: what makes the simulated helmet's model (the reason of an empty place slot names it)
TRAIN_COMMAND = "omnihelm train --sim"


def default_model(
    calibration: Any, place: PlaceConfig, folder: Path | None = None
) -> tuple[Path | None, str]:
    """The cached default model for the simulator's ``calibration`` and the place settings
    ``place``, never trained here.

    Returns
    -------
    (path, "") or (None, why there is none): not the simulator's calibration, or not made yet
    (the reason names the command that makes it).
    """
    camera = sim_camera_of(calibration)
    if camera is None:
        return None, "no place model: set [pipeline] place_model (made by omnihelm train)"
    path = default_model_path(calibration, place, folder)
    if path.is_file():
        return path, ""
    return None, f"no place model at {path}: make it with '{train_command(calibration, camera)}'"


def train_command(calibration: Any, camera: str) -> str:
    """The command that makes the default model of the simulator's ``camera`` at the size of
    ``calibration`` (:data:`TRAIN_COMMAND` for the helmet's default, which make runs)."""
    from sim.session import DEFAULT_SIZE

    command = TRAIN_COMMAND
    if camera != "omni":
        command += f" --camera {camera}"
    if tuple(calibration.size) != DEFAULT_SIZE:
        command += f" --size {calibration.size[0]}x{calibration.size[1]}"
    return command


def make_default_model(
    calibration: Any, place: PlaceConfig, folder: Path | None = None, *, force: bool = False
) -> tuple[Path, bool]:
    """Train and cache the default model of the simulator's ``calibration`` made with the place
    settings ``place``, unless it is there.

    Returns
    -------
    (path, trained): ``trained`` False when the cached model was kept.

    Raises
    ------
    ValueError
        ``calibration`` is not one of the simulator's.
    """
    camera = sim_camera_of(calibration)
    if camera is None:
        raise ValueError("the calibration is not the simulator's: train a model with --labels")
    path = default_model_path(calibration, place, folder)
    if path.is_file() and not force:
        return path, False
    log.info(
        "training the simulated helmet's place model (buildings %s, %d frames each) into %s",
        ", ".join(map(str, TRAIN_BUILDINGS)),
        TRAIN_FRAMES,
        path,
    )
    t0 = time.perf_counter()
    model = train_sim_model(calibration, camera, place)
    path.parent.mkdir(parents=True, exist_ok=True)
    model.save(path)  # written to a temporary file and renamed: a killed run leaves no half model
    log.info("place model trained in %.0f s", time.perf_counter() - t0)
    return path, True

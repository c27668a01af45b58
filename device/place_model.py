"""The default place model of the simulated helmet, trained once and cached.

A place model is made for one calibration (``omnihelm train``). A real helmet is configured
with its own (``[pipeline] place_model``). For the simulated helmet (``omnihelm run`` with no
arguments) the daemon trains one itself, the first time, on a DIFFERENT building than the
built-in route walks (building :data:`TRAIN_BUILDING`, its survey route, every frame of
:data:`TRAIN_FRAMES`), so the route's place events are a test of generalisation, not a replay of
the training set. It is made with the configured place settings (``[lines]``, ``[place.vanishing]``,
``[place.lis]``) and records them. Deterministic: the same seeds and settings give the same model,
byte for byte. It is cached as ``place-model-<calibration fingerprint>-<settings
fingerprint>.npz`` in the cache folder (``$CACHE_DIRECTORY`` under systemd, else
``$XDG_CACHE_HOME/omnihelm`` or ``~/.cache/omnihelm``), a few hundred kB: changing a setting makes
(once) the model of the new settings.

Chosen over shipping a binary in the repository: it follows the simulator's calibration if that
ever changes, and what it is made of is this module's few lines.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import time
from collections import Counter
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from pipeline.place import PlaceConfig

log = logging.getLogger(__name__)

TRAIN_BUILDING = 2
TRAIN_FRAMES = 240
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


def default_model_path(calibration: Any, place: PlaceConfig, folder: Path | None = None) -> Path:
    """Where the default model of this calibration and these place settings is cached."""
    fp = calibration.fingerprint()
    text = json.dumps(place.model_settings(), sort_keys=True)
    settings = hashlib.sha256(text.encode()).hexdigest()[:8]
    return (folder or cache_dir()) / f"place-model-{fp[:16]}-{settings}.npz"


def train_sim_model(calibration: Any, camera: str, place: PlaceConfig, frames: int = TRAIN_FRAMES):
    """A :class:`pipeline.place.PlaceModel` from the simulated route of :data:`TRAIN_BUILDING`,
    made with the place settings ``place``."""
    from pipeline.lines import BearingTable
    from pipeline.place import PlaceModel
    from sim.session import SimOptions, SimSession

    session = SimSession(
        SimOptions(
            building=TRAIN_BUILDING,
            walk="route",
            frames=frames,
            camera=camera,
            size=calibration.size,
        )
    )
    view = session.view()
    table = BearingTable.from_calibration(calibration)
    describer = place.describer(table)
    values, names = [], []
    for k in range(frames):
        image = view.render(k, lines=False).image
        values.append(np.asarray(describer.describe(image).values, dtype=np.float32))
        names.append(str(view.truth(k)["place"]))
    classes = sorted(set(names))
    index = {c: i for i, c in enumerate(classes)}
    log.info("default place model: %s", dict(sorted(Counter(names).items())))
    return PlaceModel(
        descriptors=np.stack(values),
        labels=np.array([index[c] for c in names], np.int16),
        classes=tuple(classes),
        descriptor=DESCRIPTOR,
        n=int(describer.n),
        metric=describer.metric,
        calibration=calibration.to_dict(),
        fingerprint=calibration.fingerprint(),
        settings=place.model_settings(),
    )


def ensure_default_model(
    calibration: Any, place: PlaceConfig, folder: Path | None = None
) -> tuple[Path | None, str]:
    """The cached default model for the simulator's ``calibration`` and the place settings
    ``place`` (trained if missing).

    Returns
    -------
    (path, "") or (None, why there is none): not the simulator's calibration.
    """
    camera = sim_camera_of(calibration)
    if camera is None:
        return None, "no place model: set [pipeline] place_model (made by omnihelm train)"
    path = default_model_path(calibration, place, folder)
    if path.is_file():
        return path, ""
    log.warning(
        "training the simulated helmet's place model (once; building %d, %d frames) into %s",
        TRAIN_BUILDING,
        TRAIN_FRAMES,
        path,
    )
    t0 = time.perf_counter()
    model = train_sim_model(calibration, camera, place)
    path.parent.mkdir(parents=True, exist_ok=True)
    model.save(path)  # written to a temporary file and renamed: a killed run leaves no half model
    log.warning("place model trained in %.0f s", time.perf_counter() - t0)
    return path, ""

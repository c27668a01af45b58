"""Speed of the LIS pipeline on simulated frames: Canny to descriptor, and 1-NN.

- **LIS per frame**: :class:`pipeline.descriptors.LisDescriber` (Canny, boundaries, great-circle
  RANSAC, vanishing points, descriptor) on the frames of a simulated route walk, each frame
  ``repeats`` times, with OpenCV held to one thread (the numba kernels are single-threaded), after
  one warm-up frame; medians per stage.
- **1-NN**: :func:`pipeline.place.nearest` against ``train_size`` training descriptors. They are
  the walk's LIS descriptors, each repeated with its sectors rolled by a random whole number and
  every bin scaled by a random factor in [0.8, 1.2] (so that there are ``train_size`` distinct
  but realistic histograms; no two are equal), queried with the walk's own descriptors at
  another visit (other textures and lighting). Also the numpy brute force on the same data, as a
  reference the kernel must beat.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SpeedConfig:
    sizes: tuple[tuple[int, int], ...] = ((640, 480), (1024, 768))
    frames: int = 12  #: frames of the walk per size
    repeats: int = 3
    n: int = 8
    train_size: int = 20_000
    queries: int = 50
    building: int = 1
    seed: int = 0


def _frames(size, cfg: SpeedConfig, visit: int = 0):
    from hal.sim.session import SimOptions, SimSession

    session = SimSession(SimOptions(building=cfg.building, walk="route", frames=cfg.frames))
    view = session.view("omni", size, visit)
    return view.calibration, [view.render(k, 0.0, lines=False).image for k in range(cfg.frames)]


def lis_speed(cfg: SpeedConfig = SpeedConfig()) -> dict:
    """Run the benchmark (module docstring); returns a JSON-ready dict, times in ms."""
    import cv2

    from pipeline.descriptors import LisDescriber
    from pipeline.lines import BearingTable
    from pipeline.place import PlaceModel, nearest, warm_up

    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        out: dict = {"lis": {}, "nearest": {}}
        descs: list[np.ndarray] = []
        for size in cfg.sizes:
            calib, images = _frames(size, cfg)
            table = BearingTable.from_calibration(calib)
            d = LisDescriber(table, cfg.n)
            d.frame(images[0])  # warm-up (compiles on a fresh cache)
            stages: dict[str, list[float]] = {}
            for img in images:
                for _ in range(cfg.repeats):
                    t0 = time.perf_counter()
                    fr = d.frame(img)
                    total = 1e3 * (time.perf_counter() - t0)
                    for k, v in fr.timings.items():
                        stages.setdefault(k, []).append(v)
                    stages.setdefault("total_ms", []).append(total)
                    stages.setdefault("lines", []).append(len(fr.lines))
                if size == cfg.sizes[0]:
                    descs.append(fr.descriptor.values)
            out["lis"][f"{size[0]}x{size[1]}"] = {k: float(np.median(v)) for k, v in stages.items()}
        # 1-NN against train_size descriptors (module docstring)
        rng = np.random.default_rng(cfg.seed)
        base = np.stack(descs)
        S, n = 4 * cfg.n, cfg.n
        reps = -(-cfg.train_size // len(base))
        train = np.repeat(base, reps, axis=0)[: cfg.train_size].reshape(-1, 3, S, n)
        shifts = rng.integers(0, S, len(train))
        idx = (np.arange(S)[None, :] + shifts[:, None]) % S
        train = np.take_along_axis(train, idx[:, None, :, None], axis=2).reshape(len(train), -1)
        train = train * rng.uniform(0.8, 1.2, train.shape)
        calib0, _ = _frames(cfg.sizes[0], SpeedConfig(frames=1))
        model = PlaceModel(
            descriptors=train,
            labels=rng.integers(0, 5, len(train)),
            classes=("corridor", "door", "elevator", "room", "stairs"),
            descriptor="lis",
            n=cfg.n,
            metric="l1",
            calibration=calib0.to_dict(),
            fingerprint="",
        )
        calib, images = _frames(cfg.sizes[0], cfg, visit=1)
        d = LisDescriber(BearingTable.from_calibration(calib), cfg.n)
        queries = [d.describe(img).values for img in images]
        queries = [queries[k % len(queries)] for k in range(cfg.queries)]
        warm_up()
        t_nn, t_np = [], []
        for q in queries:
            t0 = time.perf_counter()
            nearest(model, q)
            t_nn.append(1e3 * (time.perf_counter() - t0))
            t0 = time.perf_counter()
            np.abs(model.descriptors - q.astype(np.float32)).sum(axis=1).argmin()
            t_np.append(1e3 * (time.perf_counter() - t0))
        out["nearest"] = {
            "train": len(train),
            "size": int(train.shape[1]),
            "kernel_ms": float(np.median(t_nn)),
            "numpy_brute_force_ms": float(np.median(t_np)),
        }
        return out
    finally:
        cv2.setNumThreads(threads)

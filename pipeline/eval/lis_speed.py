"""Speed of the LIS pipeline on simulated frames: Canny to descriptor, and 1-NN.

- **LIS per frame**: :class:`pipeline.descriptors.LisDescriber` (Canny, boundaries, great-circle
  RANSAC, vanishing points, descriptor) on the frames of a simulated route walk, each frame
  ``repeats`` times, with OpenCV held to one thread (the numba kernels are single-threaded), after
  one warm-up frame; medians per stage.
- **1-NN**: :func:`pipeline.place.nearest` against ``train_size`` training descriptors: the LIS
  of ``train_frames`` frames of a route walk, each repeated with every bin scaled by a random
  factor in [0.8, 1.2] (``train_size`` distinct histograms, as a long walk's near-duplicate
  frames), queried with the LIS of other frames of the walk at another visit (other textures and
  lighting). Also the numpy brute force on the same data, as a reference the kernel must beat.

Times are wall-clock medians (``*_ms``) and, for the LIS, CPU-time medians of the process
(``cpu_ms``: on a loaded machine, closer to what one free core would take).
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
    train_frames: int = 100
    queries: int = 50
    building: int = 1
    seed: int = 0


def _frames(size, cfg: SpeedConfig, visit: int = 0, frames=None, walk_frames=None):
    from sim.session import SimOptions, SimSession

    walk_frames = walk_frames or cfg.frames
    session = SimSession(SimOptions(building=cfg.building, walk="route", frames=walk_frames))
    view = session.view("omni", size, visit)
    ks = range(walk_frames) if frames is None else frames
    return view.calibration, [view.render(k, 0.0, lines=False).image for k in ks]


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
        for size in cfg.sizes:
            calib, images = _frames(size, cfg)
            table = BearingTable.from_calibration(calib)
            d = LisDescriber(table, cfg.n)
            d.frame(images[0])  # warm-up (compiles on a fresh cache)
            stages: dict[str, list[float]] = {}
            for img in images:
                for _ in range(cfg.repeats):
                    t0, c0 = time.perf_counter(), time.process_time()
                    fr = d.frame(img)
                    total = 1e3 * (time.perf_counter() - t0)
                    stages.setdefault("cpu_ms", []).append(1e3 * (time.process_time() - c0))
                    for k, v in fr.timings.items():
                        stages.setdefault(k, []).append(v)
                    stages.setdefault("total_ms", []).append(total)
                    stages.setdefault("lines", []).append(len(fr.lines))
            out["lis"][f"{size[0]}x{size[1]}"] = {k: float(np.median(v)) for k, v in stages.items()}
        # 1-NN against train_size descriptors (module docstring)
        rng = np.random.default_rng(cfg.seed)
        walk = 3 * cfg.train_frames
        calib0, images = _frames(cfg.sizes[0], cfg, 0, range(0, walk, 3), walk)
        d = LisDescriber(BearingTable.from_calibration(calib0), cfg.n)
        base = np.stack([d.describe(img).values for img in images])
        reps = -(-cfg.train_size // len(base))
        train = np.repeat(base, reps, axis=0)[: cfg.train_size]
        train = train * rng.uniform(0.8, 1.2, train.shape)
        classes = ("corridor", "door", "elevator", "room", "stairs")
        names = [classes[i] for i in rng.integers(0, 5, len(train))]
        model = PlaceModel.from_describer(d, train, names, calib0)
        q_frames = range(1, walk, max(1, walk // cfg.queries))
        _, images = _frames(cfg.sizes[0], cfg, 1, q_frames, walk)
        queries = [d.describe(img).values for img in images]
        warm_up()
        t_nn, c_nn, t_np = [], [], []
        for q in queries:  # the kernel alone (a numpy pass in between would flush the caches)
            t0, c0 = time.perf_counter(), time.process_time()
            nearest(model, q)
            t_nn.append(1e3 * (time.perf_counter() - t0))
            c_nn.append(1e3 * (time.process_time() - c0))
        for q in queries[:10]:
            t0 = time.perf_counter()
            np.abs(model.descriptors - q.astype(np.float32)).sum(axis=1).argmin()
            t_np.append(1e3 * (time.perf_counter() - t0))
        out["nearest"] = {
            "train": len(train),
            "size": int(train.shape[1]),
            "kernel_ms": float(np.median(t_nn)),
            "cpu_ms": float(np.median(c_nn)),
            "numpy_brute_force_ms": float(np.median(t_np)),
        }
        return out
    finally:
        cv2.setNumThreads(threads)

"""Whole-frame descriptors by name, for ``omnihelm describe`` / ``train`` / ``classify`` and the
experiments: ``make_describer(name, table, n)``.

:data:`DESCRIPTORS` maps a name to ``(module, factory)``, imported only when chosen. A factory is
called as ``factory(table: BearingTable, n: int)`` and returns a *describer*, an object with

- ``name`` (str), ``n`` (int, what the model file records; descriptors without an n ignore it),
  ``size`` (int, the descriptor's length), ``metric`` (a key of :data:`pipeline.place.METRICS`:
  ``"quadrant-l1"``, ``"l2"`` or ``"sector-l2"``);
- ``describe(image (H, W) uint8, gravity_cam=None)`` returning an object with ``values``
  ((size,) float64) and ``orientation_deg`` (float, or None if the descriptor has no reference).

Adding a descriptor is one line here. Registered: ``lis`` (L1 over its four quadrant shifts,
``quadrant-l1``: :func:`pipeline.lis.distance`), ``gist``
(:mod:`pipeline.baselines.gist`, L2) and ``omnigist`` (:mod:`pipeline.baselines.omnigist`, its
4-sector rotation distance ``sector-l2``); the two baselines need the calibration's mirror ring
for their crop / unwrap and ignore ``n`` (recorded in the model file only).
"""

from __future__ import annotations

import importlib
import time
from dataclasses import dataclass, field, replace

import numpy as np

from pipeline.lines import BearingTable, LineConfig, LineSet, extract_lines
from pipeline.lis import (
    LisConfig,
    LisDescriptor,
    check_field_of_view,
    describe,
    field_of_view,
    overlap_rings,
    restrict_rings,
)
from pipeline.vanishing import VanishingConfig, VanishingPoints, classify_lines

#: descriptor name -> (module, factory)
DESCRIPTORS: dict[str, tuple[str, str]] = {
    "lis": ("pipeline.descriptors", "LisDescriber"),
    "gist": ("pipeline.baselines.gist", "GistDescriber"),
    "omnigist": ("pipeline.baselines.omnigist", "OmniGistDescriber"),
}


def make_describer(name: str, table: BearingTable, n: int = 8):
    """The describer ``name`` for the table's camera.

    Raises
    ------
    ValueError
        Unknown name (the message lists the known ones).
    """
    if name not in DESCRIPTORS:
        raise ValueError(f"descriptor {name!r}: expected one of {', '.join(sorted(DESCRIPTORS))}")
    module, factory = DESCRIPTORS[name]
    return getattr(importlib.import_module(module), factory)(table, n)


@dataclass(frozen=True)
class LisFrame:
    """Every intermediate of one frame's LIS (what layout recovery reuses).

    Attributes
    ----------
    lines, labels, vps, descriptor
        :func:`~pipeline.lines.extract_lines`, :func:`~pipeline.vanishing.classify_lines`,
        :func:`~pipeline.lis.describe`.
    timings : dict of str to float
        ``lines_ms``, ``vanishing_ms``, ``describe_ms``.
    """

    lines: LineSet
    labels: np.ndarray
    vps: VanishingPoints
    descriptor: LisDescriptor
    timings: dict[str, float] = field(default_factory=dict)


class LisDescriber:
    """Image -> LIS: lines, vanishing points, descriptor, with one table's grid.

    Parameters
    ----------
    table
        The calibration's :class:`~pipeline.lines.BearingTable`.
    n
        LIS rings (sectors ``4n``).
    lines, vanishing
        Tunables of the two first stages.
    lis
        The grid's other settings (``reference_deg``, ``binning``; ``elevation_deg`` given is
        kept, None is the camera's field of view); its ``n`` is ``n``.
    rings : (k0, k1), optional
        Bin only the rings ``k0 <= ring < k1`` (the rest 0, each descriptor normalised over
        these: :func:`pipeline.lis.restrict_rings`): the rings a place model and this camera
        both see (:meth:`pipeline.place.PlaceModel.for_camera`). None: the rings this camera
        sees of the band (:func:`pipeline.lis.overlap_rings`; all of them on a camera that
        sees the band).
    clock
        Seconds counter for the timings (injectable for tests).

    Raises
    ------
    ValueError
        The camera sees too little of the band (:func:`pipeline.lis.check_field_of_view`: the
        rings it sees span less than :data:`pipeline.lis.MIN_OVERLAP_DEG`), one line naming
        both bands and the setting.

    Attributes
    ----------
    config
        The grid, ``elevation_deg`` resolved.
    lis_setting
        The grid as it was set (``elevation_deg`` None kept: the camera's own field of view), n
        ``n``: what a place model made with this describer records as ``[place.lis]``
        (:meth:`pipeline.place.PlaceModel.from_describer`).
    field_of_view : (lo, hi)
        The camera's :func:`pipeline.lis.field_of_view`, degrees.
    rings : (k0, k1)
        The rings binned (``(0, n)``: all).
    """

    name = "lis"
    metric = "quadrant-l1"

    def __init__(
        self,
        table: BearingTable,
        n: int = 8,
        *,
        lines: LineConfig | None = None,
        vanishing: VanishingConfig | None = None,
        lis: LisConfig | None = None,
        rings: tuple[int, int] | None = None,
        clock=time.perf_counter,
    ) -> None:
        self.table = table
        self.field_of_view = field_of_view(table)
        lis = lis or LisConfig()
        band = lis.elevation_deg if lis.elevation_deg is not None else self.field_of_view
        why = check_field_of_view(band, n, self.field_of_view)
        if why is not None:
            raise ValueError(
                f"[place.lis] elevation_deg: {why}: set it to a band this camera sees "
                '("" for its own field of view)'
            )
        self.config = replace(lis, n=n, elevation_deg=band)
        self.lis_setting = replace(lis, n=n)
        if rings is None:
            rings = overlap_rings(band, n, self.field_of_view)
        k0, k1 = (int(k) for k in rings)
        if not 0 <= k0 < k1 <= n:
            raise ValueError(f"LIS rings: expected 0 <= k0 < k1 <= {n}, got {rings!r}")
        self.rings = (k0, k1)
        self.n = self.config.n
        self.size = self.config.size
        self.line_config = lines or LineConfig()
        self.vanishing_config = vanishing or VanishingConfig()
        self.clock = clock

    def frame(self, image: np.ndarray, gravity_cam=None) -> LisFrame:
        """All the stages of one frame (see :class:`LisFrame`)."""
        t0 = self.clock()
        lines = extract_lines(image, self.table, self.line_config)
        t1 = self.clock()
        vps, labels = classify_lines(lines, gravity_cam, self.vanishing_config)
        t2 = self.clock()
        desc = describe(lines, labels, self.config, vps, gravity_cam)
        if self.rings != (0, self.n):
            values = restrict_rings(desc.values, self.n, self.rings)
            desc = LisDescriptor(values, desc.orientation_deg, desc.n)
        t3 = self.clock()
        timings = {
            "lines_ms": 1e3 * (t1 - t0),
            "vanishing_ms": 1e3 * (t2 - t1),
            "describe_ms": 1e3 * (t3 - t2),
        }
        return LisFrame(lines, labels, vps, desc, timings)

    def describe(self, image: np.ndarray, gravity_cam=None) -> LisDescriptor:
        """The frame's LIS."""
        return self.frame(image, gravity_cam).descriptor


__all__ = ["DESCRIPTORS", "LisDescriber", "LisFrame", "make_describer"]

"""Helpers of the vision commands (``lines``, ``describe``, ``train``, ``classify``): calibrations,
bearing tables and images, with one-line errors."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)


def add_calib_argument(p: argparse.ArgumentParser, *, required: bool = True) -> None:
    p.add_argument(
        "--calib",
        metavar="FILE",
        required=required,
        help="calibration of the images (any format `omnihelm calib` reads; an omni or ocam "
        "calibration needs its [mirror] ring: `omnihelm calib convert --mirror`)",
    )


def add_descriptor_arguments(p: argparse.ArgumentParser, *, configured: bool = False) -> None:
    """``--n`` and ``--descriptor``; ``configured``: ``--n`` defaults to the configuration's
    ``[place.lis] n`` (see :func:`add_config_argument`)."""
    from pipeline.descriptors import DESCRIPTORS

    if configured:
        p.add_argument("--n", type=int, help="LIS rings n (sectors 4n; default: [place.lis] n, 8)")
    else:
        p.add_argument("--n", type=int, default=8, help="LIS rings n (sectors 4n; default 8)")
    p.add_argument(
        "--descriptor",
        default="lis",
        choices=sorted(DESCRIPTORS),
        help="whole-image descriptor (default lis)",
    )


def add_config_argument(p: argparse.ArgumentParser, sections: str = "[lines] and [place]") -> None:
    p.add_argument(
        "--config",
        metavar="FILE",
        help=f"configuration whose {sections} settings describe the images (default: "
        "the system's, /etc/omnihelm/omnihelm.toml, if any; OMNIHELM_* variables apply)",
    )


def place_settings(config_file: str | None, n: int | None = None):
    """The configuration's place settings (:class:`pipeline.place.PlaceConfig`), with ``--n``
    over ``[place.lis] n`` when given.

    Raises
    ------
    ConfigError
        A bad configuration (one line).
    """
    from device.config import load_config

    config = load_config({("place.lis", "n"): n}, config_file=config_file)
    return config.stage_settings().place


def describer_for(name: str, table, place):
    """The describer ``name`` for ``table``'s camera. The LIS uses the place settings' lines,
    vanishing points and grid (a model made with it records them:
    :meth:`pipeline.place.PlaceModel.from_describer`); the baselines use none of them (``n`` is
    only recorded)."""
    if name == "lis":
        return place.describer(table)
    from pipeline.descriptors import make_describer

    return make_describer(name, table, place.lis.n)


def load_calib(path: str):
    """The calibration in ``path``; an omni/ocam one must have its mirror ring.

    Raises
    ------
    CalibrationError, ValueError
        Unreadable, or a catadioptric calibration without ``[mirror]``.
    """
    from hal.calibration import load_calibration

    calib = load_calibration(path)
    if calib.model != "pinhole" and calib.mirror is None:
        raise ValueError(
            f"{path}: a {calib.model} calibration needs its [mirror] ring (find it with "
            "`omnihelm calib ring IMAGE`, add it with `omnihelm calib convert --mirror`)"
        )
    return calib


def camera_for(calib):
    """The front end's camera tables of ``calib`` (:class:`pipeline.frontend.CameraTables`:
    bearings, pixel angles, valid pixels, nominal down), as the helmet's stages use them."""
    from pipeline.frontend import CameraTables

    return CameraTables.from_calibration(calib)


def table_for(calib):
    """The bearing table of ``calib``'s front-end tables (:func:`camera_for`)."""
    return camera_for(calib).table


def read_image(path: str | Path, table=None) -> np.ndarray:
    """A gray uint8 image; checked against the table's (or calibration's) size when given.

    Raises
    ------
    ValueError
        Unreadable, or not the calibration's size (the message names the file).
    """
    from hal.mirror_ring import read_gray

    image = read_gray(path)
    if table is not None:
        h, w = image.shape
        if (w, h) != tuple(table.size):
            raise ValueError(
                f"{path}: image is {w}x{h}, the calibration is for {table.size[0]}x{table.size[1]}"
            )
    return image


def parse_gravity(values) -> np.ndarray | None:
    if values is None:
        return None
    g = np.asarray(values, dtype=np.float64)
    if not np.all(np.isfinite(g)) or np.linalg.norm(g) < 1e-9:
        raise ValueError(f"--gravity {values}: expected a finite non-zero vector X Y Z")
    return g

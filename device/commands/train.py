"""``omnihelm train``: build a place model (training descriptors + labels) for ``classify``.

    omnihelm train [--labels LABELS.csv ...] [--session DIR|FILE.mcap ...] [--calib FILE]
                   [--every K] --out MODEL [--n 8] [--descriptor lis] [--config FILE]
    omnihelm train --sim [--force] [--camera omni|pinhole] [--size WxH] [--config FILE]

``--labels`` and ``--session`` may be given several times, mixed: the model holds the
descriptors of every input in the order given (``omnihelm batch train`` computes them in parallel
and writes the same model, byte for byte); all inputs must share one calibration.
``LABELS.csv`` has a header with the columns ``image,label`` (others are ignored); image paths are
relative to the CSV's folder or absolute. ``--session`` takes a simulated data set folder
(``frames/``, ``truth.jsonl``, ``calibration.toml``) or a session file with its truth
(``/truth/place``), every K-th frame; its calibration comes with it unless ``--calib`` is given.
The LIS is made with the configuration's ``[lines]``, ``[place.vanishing]`` and ``[place.lis]``
settings (``--config``, else the system's; ``--n`` over ``[place.lis] n``), and the model records
them: the daemon refuses it, naming the setting, if its own differ.
``--sim`` makes the simulated helmet's model, the one ``omnihelm run`` loads by default: trained
on the survey routes of buildings 2, 4, 5 and 6 (``device.place_model.TRAIN_BUILDINGS``, about
1.5 min here) with the configuration's place settings, written to
``$XDG_CACHE_HOME/omnihelm/place-model-KEY.npz`` (``~/.cache/omnihelm`` by default,
``$CACHE_DIRECTORY`` under systemd), KEY a digest of the calibration, the recipe, the place
settings and the sources of ``sim/``, ``hal/`` and ``pipeline/``; kept when it is there unless
``--force``. The set-up step runs it.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import pickle
import tempfile
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from device.commands._common import print_json
from device.commands._vision import (
    add_config_argument,
    add_descriptor_arguments,
    describer_for,
    load_calib,
    place_settings,
    read_image,
    table_for,
)
from pipeline.tasks import chunks

log = logging.getLogger(__name__)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "train",
        description="Describe labelled images and save them as a 1-NN place model (.npz). --sim "
        "makes the simulated helmet's model from its survey walks of buildings 2, 4, 5 and 6 and "
        "caches it where "
        "omnihelm run loads it ($XDG_CACHE_HOME/omnihelm or ~/.cache/omnihelm, $CACHE_DIRECTORY "
        "under systemd), named by a digest of what it is made from; the set-up step runs it.",
    )
    add_source_arguments(p)
    p.add_argument(
        "--sim",
        action="store_true",
        help="the simulated helmet's model, into the cache omnihelm run loads it from",
    )
    p.add_argument("--calib", metavar="FILE", help="calibration (required with --labels)")
    p.add_argument("--every", type=int, default=1, metavar="K", help="--session: every K-th frame")
    p.add_argument("--out", metavar="MODEL", help="model file to write (.npz; not with --sim)")
    p.add_argument("--force", action="store_true", help="--sim: train even if it is cached")
    p.add_argument(
        "--camera",
        choices=("omni", "pinhole"),
        default="omni",
        help="--sim: the simulated camera (default omni, the helmet's)",
    )
    p.add_argument(
        "--size", metavar="WxH", default="640x480", help="--sim: the image size (640x480)"
    )
    add_descriptor_arguments(p, configured=True)
    add_config_argument(p)
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.set_defaults(func=run)


class _Source(argparse.Action):
    """Appends ``(option, value)`` to ``sources``: the inputs in command-line order."""

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        sources = list(getattr(namespace, "sources", None) or [])
        sources.append((self.dest, values))
        namespace.sources = sources


def add_source_arguments(p: argparse.ArgumentParser) -> None:
    """``--labels`` and ``--session``, each repeatable (shared with ``omnihelm batch train``)."""
    p.set_defaults(sources=[])
    p.add_argument(
        "--labels",
        action=_Source,
        metavar="LABELS.csv",
        help="CSV with columns image,label (repeatable)",
    )
    p.add_argument(
        "--session",
        action=_Source,
        metavar="DIR|FILE.mcap",
        help="simulated data set or session (repeatable)",
    )


def csv_samples(path: Path) -> list[tuple[Path, str]]:
    """``(image path, label)`` rows of a labels CSV.

    Raises
    ------
    ValueError
        Unreadable, no ``image``/``label`` columns, an empty cell or no rows (names the line).
    """
    try:
        text = path.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise ValueError(f"{path}: cannot read: {exc.strerror or exc}") from None
    reader = csv.DictReader(text.splitlines())
    cols = [c.strip() for c in (reader.fieldnames or [])]
    if "image" not in cols or "label" not in cols:
        raise ValueError(f"{path}: expected a header with the columns image,label, got {cols}")
    reader.fieldnames = cols
    rows = []
    for line_no, row in enumerate(reader, start=2):
        image, label = (row.get("image") or "").strip(), (row.get("label") or "").strip()
        if not image or not label:
            raise ValueError(f"{path}: line {line_no}: expected an image path and a label")
        p = Path(image)
        rows.append((p if p.is_absolute() else path.parent / p, label))
    if not rows:
        raise ValueError(f"{path}: no labelled images")
    return rows


def _session_calibration_from_mcap(path: Path):
    from hal.calibration import load_calibration
    from hal.recording.reader import SessionReader

    text = SessionReader(path).calibration_toml
    if text is None:
        raise ValueError(f"{path}: the session has no calibration.toml attachment: give --calib")
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "calibration.toml"
        f.write_text(text, encoding="utf-8")
        return load_calibration(f)


def session_frames(path: Path, every: int) -> Iterator[tuple[str, np.ndarray | Path, str]]:
    """``(name, image or image path, place)`` of every ``every``-th frame of a session."""
    if path.is_dir():
        truth_file = path / "truth.jsonl"
        if not truth_file.is_file():
            raise ValueError(f"{path}: not a simulated data set (no truth.jsonl)")
        with open(truth_file, encoding="utf-8") as fh:
            for line_no, line in enumerate(fh, start=1):
                if not line.strip():
                    continue
                try:
                    t = json.loads(line)
                    k, place = int(t["frame"]), str(t["place"])
                except (ValueError, KeyError, TypeError):
                    raise ValueError(
                        f"{truth_file}: line {line_no}: expected frame and place"
                    ) from None
                if k % every == 0:
                    yield f"frames/{k:06d}.png", path / "frames" / f"{k:06d}.png", place
        return
    from hal.recording.reader import SessionReader
    from hal.recording.replay import frame_from_message

    reader = SessionReader(path)
    places: dict[int, str] = {}
    pending: dict[int, np.ndarray] = {}
    for msg in reader.messages(topics=["/camera/image/compressed", "/truth/place"]):
        if msg.topic == "/truth/place":
            places[int(msg.message["frame"])] = str(msg.message["place"])
        elif msg.sequence % every == 0:
            pending[msg.sequence] = frame_from_message(msg, path).image
        for k in [k for k in pending if k in places]:
            yield f"frame {k}", pending.pop(k), places[k]
    if pending:
        log.warning("%s: %d frames without a /truth/place were left out", path, len(pending))


def _run_sim(args: argparse.Namespace) -> int:
    """``--sim``: the simulated helmet's model (the daemon's default), cached."""
    from device.place_model import DESCRIPTOR, make_default_model
    from sim.session import default_calibration, parse_size

    if args.calib:
        raise ValueError("--sim takes no --calib: the model is for the simulator's calibration")
    if args.descriptor != DESCRIPTOR:
        raise ValueError(f"--sim: the daemon's model is --descriptor {DESCRIPTOR}")
    if args.out:
        raise ValueError("--sim writes into the cache omnihelm run reads (see --help): no --out")
    calib = default_calibration(args.camera, parse_size(args.size))
    place = place_settings(args.config, args.n)
    path, trained = make_default_model(calib, place, force=args.force)
    if args.json:
        print_json({"model": str(path), "trained": trained})
    else:
        print(f"{path}: {'trained' if trained else 'already made (--force trains it again)'}")
    return 0


#: images per task of a labels file or a data set folder (``omnihelm batch train``)
CHUNK = 32


def training_inputs(args: argparse.Namespace) -> tuple[Any, list[tuple]]:
    """The calibration of the inputs and the pieces of work that describe them, in order:
    ``("images", ((name, path, label), ...))`` of at most :data:`CHUNK` images, or
    ``("mcap", path, every)`` for a session file (read as a stream by one task).

    Raises
    ------
    ValueError
        No input, a missing one, ``--labels`` without ``--calib``, a session without a
        calibration, or inputs of different calibrations.
    """
    sources = args.sources or []
    if not sources:
        raise ValueError("expected --labels, --session or --sim")
    if args.every < 1:
        raise ValueError(f"--every {args.every}: expected a positive number of frames")
    calib = load_calib(args.calib) if args.calib else None
    first = None
    units: list[tuple] = []
    for option, value in sources:
        path = Path(value)
        if option == "labels":
            if calib is None:
                raise ValueError("--labels needs --calib FILE (the calibration of the images)")
            rows = [(str(p), str(p), label) for p, label in csv_samples(path)]
            own = calib
        else:
            if not path.exists():
                raise ValueError(f"--session {path}: no such folder or file")
            if calib is not None:
                own = calib
            elif path.is_dir():
                own = load_calib(str(path / "calibration.toml"))
            else:
                own = _session_calibration_from_mcap(path)
            rows = None
            if path.is_dir():
                rows = [(n, str(p), label) for n, p, label in session_frames(path, args.every)]
        if first is None:
            first = (f"--{option} {value}", own)
        elif own.fingerprint() != first[1].fingerprint():
            raise ValueError(
                f"--{option} {value}: its calibration differs from that of {first[0]}; "
                "expected one calibration for the model"
            )
        if rows is None:
            units.append(("mcap", str(path), args.every))
        else:
            units.extend(("images", tuple(rows[a:b])) for a, b in chunks(len(rows), CHUNK))
    return first[1], units


_describers: dict[bytes, tuple] = {}


def _describer(calib, descriptor: str, place) -> tuple:
    """``(table, describer)`` of ``calib``, made once per process (the camera's
    tables take a while; a worker describes many pieces of one calibration)."""
    key = pickle.dumps((calib.to_dict(), descriptor, place), protocol=4)
    if key not in _describers:
        table = table_for(calib)
        _describers.clear()  # one calibration at a time
        _describers[key] = (table, describer_for(descriptor, table, place))
    return _describers[key]


def describe_unit(unit: tuple, calib, descriptor: str, place) -> tuple[np.ndarray, list[str]]:
    """Describe one piece of :func:`training_inputs`: ``(values (N, D) float32, labels)``."""
    table, describer = _describer(calib, descriptor, place)
    if unit[0] == "mcap":
        items = session_frames(Path(unit[1]), unit[2])
    else:
        items = ((name, Path(image), label) for name, image, label in unit[1])
    values, names = [], []
    for name, image, label in items:
        img = read_image(image, table) if isinstance(image, Path) else image
        if not isinstance(image, Path):
            table.check_image(img, what=name)
        values.append(np.asarray(describer.describe(img).values, dtype=np.float32))
        names.append(label)
    if not values:
        return np.zeros((0, 0), np.float32), []
    return np.stack(values), names


def run(args: argparse.Namespace) -> int:
    """Run ``omnihelm train`` (and ``omnihelm batch train``, whose ``args.mapper`` describes
    the inputs on a cluster: :data:`pipeline.tasks.Mapper`)."""
    from pipeline.place import PlaceModel
    from pipeline.tasks import serial_map

    if args.sim:
        if args.sources:
            raise ValueError("--sim takes no --labels or --session")
        return _run_sim(args)
    if not args.out:
        raise ValueError("--out MODEL: expected the model file to write")
    if (args.camera, args.size) != ("omni", "640x480"):
        raise ValueError("--camera and --size are --sim's (the images' calibration says them)")
    place = place_settings(args.config, args.n)
    calib, units = training_inputs(args)
    mapper = getattr(args, "mapper", None) or serial_map
    parts = mapper(describe_unit, [(u, calib, args.descriptor, place) for u in units])
    parts = [(v, n) for v, n in parts if n]
    if not parts:
        raise ValueError("no training images")
    values = np.concatenate([v for v, _ in parts])
    names = [label for _, n in parts for label in n]
    _, describer = _describer(calib, args.descriptor, place)
    model = PlaceModel.from_describer(describer, values, names, calib)
    model.save(args.out)
    summary = {
        "model": args.out,
        "descriptor": args.descriptor,
        "n": model.n,
        "size": model.size,
        "images": len(model),
        "classes": dict(sorted(Counter(names).items())),
    }
    if args.json:
        print_json(summary)
    else:
        counts = ", ".join(f"{k} {v}" for k, v in summary["classes"].items())
        print(f"{args.out}: {len(model)} {args.descriptor} descriptors of {model.size} ({counts})")
    return 0

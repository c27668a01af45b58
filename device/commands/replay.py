"""``omnihelm replay SESSION``: the daemon's pipeline on a recorded session.

The session's camera, IMU and GPS are read back through the HAL (``file:///SESSION``), as fast as
possible by default and without loss (every frame is processed, in order), so the same session
gives the same events on every run; ``--realtime`` replays at the recorded pace (a live-like run:
frames may then be dropped when the pipeline is behind). Writes, into ``--out DIR`` (default:
``SESSION`` without ``.mcap`` + ``.replay``):

- ``events.jsonl``: every event but ``health`` (whose timings differ run to run);
- ``trajectory.tum`` (or ``--trajectory OUT.tum``): the poses, TUM format (``t tx ty tz qx qy qz
  qw``, as evo reads it), t = the frame's time on the session's timebase (its recorded log
  time, s: a simulated session's walk time, so its ``/truth/pose`` and the ``omnihelm sim --out
  DIR`` ground truth ``trajectory.tum`` associate with it exactly), said in a header comment;
- ``summary.json``: frames, events per type, per-frame latency median/p99, per-stage median ms,
  stages not run and why.

A session that is not a recording is exit 2; a damaged one (cut by a crash) replays up to the
damage, said in one line on stderr.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from device.commands.run import (
    add_source_arguments,
    config_from_args,
    print_summary,
    run_with_signals,
)
from device.config import Config
from device.events import JsonlFileSink
from hal.errors import RecordingError

#: the header comment of the TUM files replay writes
TUM_HEADER = (
    "timestamp tx ty tz qx qy qz qw (TUM; evo_ape tum GT.tum THIS.tum --align)\n"
    "time: the session's timebase: each frame's recorded log time (t_host_ns), s\n"
    "pose: camera in world (world = the odometry's first camera frame), m"
)

if TYPE_CHECKING:
    from device.daemon import StageSlot
    from device.runtime import Session as RuntimeSession


class TumSink:
    """Collect ``pose`` events into a TUM trajectory file at close (``t_ns``: the frame's time
    on the session's timebase)."""

    name = "trajectory"

    def __init__(self, path: Path) -> None:
        self.path = path
        self.times: list[int] = []
        self.poses: list[np.ndarray] = []

    def emit(self, event: dict[str, Any], line: bytes) -> None:
        if event["type"] == "pose":
            from pipeline.geometry import make_pose, matrix_from_quat

            R = matrix_from_quat(np.asarray(event["orientation"], dtype=np.float64))
            self.times.append(int(event["t_ns"]))
            self.poses.append(make_pose(R, np.asarray(event["position"], dtype=np.float64)))

    def close(self) -> None:
        from pipeline.geometry import format_tum

        poses = np.array(self.poses).reshape(-1, 4, 4)
        text = format_tum(np.array(self.times, dtype=np.int64), poses, header=TUM_HEADER)
        self.path.write_text(text, encoding="utf-8")


class ReplayEventsSink(JsonlFileSink):
    """The replay's ``events.jsonl``: every event but ``health``."""

    name = "replay-events"

    def emit(self, event: dict[str, Any], line: bytes) -> None:
        if event["type"] != "health":
            super().emit(event, line)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``omnihelm replay``."""
    parser = subparsers.add_parser(
        "replay",
        description=__doc__.split("\n\n", 1)[1],
    )
    parser.add_argument("session", type=Path, metavar="SESSION", help="a .mcap recording")
    add_source_arguments(parser)
    parser.add_argument("--realtime", action="store_true", help="replay at the recorded pace")
    parser.add_argument("--out", type=Path, metavar="DIR", help="output folder")
    parser.add_argument(
        "--trajectory",
        type=Path,
        metavar="OUT.tum",
        help="the TUM trajectory file (default: DIR/trajectory.tum)",
    )
    parser.set_defaults(func=run)


def check_session(path: Path) -> str | None:
    """Raise RecordingError when ``path`` is no session; the damage line when it is cut."""
    from hal.recording import SessionReader

    if not path.is_file():
        raise RecordingError(f"session {path}: no such file; expected a .mcap recording")
    with SessionReader(path) as reader:
        if reader.damage is not None:
            return f"{reader.damage}; replaying up to it"
    return None


def _progress():
    from tqdm import tqdm

    bar = tqdm(unit=" frames", file=sys.stderr, disable=None, mininterval=0.5)
    return bar, lambda n: bar.update(n - bar.n)


def session_config(config: Config, session: Path, *, realtime: bool = False) -> Config:
    """``config`` with the camera, IMU and GPS read back from ``session`` and the voice off (a
    replay on a laptop or a cluster's worker does not talk)."""
    uri = f"file://{session}?rate={1 if realtime else 0}"
    return replace(
        config,
        devices=replace(config.devices, camera=uri, imu=uri, gps=uri),
        speech=replace(config.speech, enabled=False),
    )


def replay_session(
    config: Config,
    session: Path,
    out: Path,
    *,
    realtime: bool = False,
    damage: str | None = None,
    trajectory: Path | None = None,
    slots: list[StageSlot] | None = None,
    on_progress: Callable[[int], None] | None = None,
    signals: bool = True,
) -> tuple[RuntimeSession, dict[str, Any]]:
    """Replay ``session`` through the pipeline of ``config`` into ``out``: ``events.jsonl``,
    ``trajectory.tum``, then ``summary.json`` (written last, by a rename: its presence says the
    replay is complete). Both ``omnihelm replay`` and ``omnihelm batch replay`` run this.

    Parameters
    ----------
    config
        The configuration; its devices are set to ``session`` (:func:`session_config`).
    damage
        :func:`check_session`'s line, kept in the summary.
    trajectory
        Where the TUM trajectory goes (default ``out/trajectory.tum``).
    slots
        The stage slots to reuse, warmed up (a batch worker's, reset here); default: built and
        warmed for the run.
    signals
        Stop cleanly on SIGINT/SIGTERM (only in a process's main thread).

    Returns
    -------
    The run (:class:`device.runtime.Session`) and the summary written.
    """
    from device.runtime import run as run_daemon
    from device.stages import reset_slots

    config = session_config(config, session, realtime=realtime)
    out.mkdir(parents=True, exist_ok=True)
    events_path = out / "events.jsonl"
    summary_path = out / "summary.json"
    summary_path.unlink(missing_ok=True)
    events_path.unlink(missing_ok=True)
    if slots is not None:
        reset_slots(slots)
    trajectory = trajectory or out / "trajectory.tum"
    sinks = [ReplayEventsSink(events_path), TumSink(trajectory)]
    result = (run_with_signals if signals else run_daemon)(
        config,
        health_events=bool(realtime),
        extra_sinks=sinks,
        on_progress=on_progress,
        slots=slots,
        warmed=slots is not None,
    )
    s = result.stats
    summary = {
        "session": str(session),
        "frames": s.frames,
        "dropped": s.dropped,
        "events": s.events,
        "latency_ms": _stats(s.latency_ms),
        "stage_ms": {name: _stats(v) for name, v in s.stage_ms.items()},
        "stages_not_run": {x.name: x.reason for x in result.slots if x.stage is None},
        "wall_s": round(s.wall_s, 3),
        "stopped": s.reason,
        "damage": damage,
        "out": {
            "events": str(events_path),
            "trajectory": str(trajectory),
            "summary": str(summary_path),
        },
    }
    tmp = summary_path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, summary_path)
    return result, summary


def run(args: argparse.Namespace) -> int:
    """Run ``omnihelm replay``."""
    session = args.session.resolve()
    damage = check_session(session)
    if damage:
        print(f"omnihelm replay: warning: {damage}", file=sys.stderr)
    out = args.out or session.with_suffix(".replay")
    trajectory = args.trajectory
    if trajectory is not None:
        if trajectory.is_dir():
            raise ValueError(f"--trajectory {trajectory}: is a folder (expected a .tum file)")
        if not trajectory.parent.is_dir():
            raise ValueError(f"--trajectory {trajectory}: no such folder {trajectory.parent}")
    config = config_from_args(args)
    bar, progress = _progress()
    try:
        result, summary = replay_session(
            config,
            session,
            out,
            realtime=args.realtime,
            damage=damage,
            trajectory=trajectory,
            on_progress=progress,
        )
    finally:
        bar.close()
    print_summary(result, to=sys.stderr if config.sinks.json else sys.stdout)
    if not config.sinks.json:
        o = summary["out"]
        print(f"wrote {o['events']}, {o['trajectory']}, {o['summary']}")
    return result.stats.exit_status


def _stats(values: list[float]) -> dict[str, float] | None:
    if not values:
        return None
    a = np.asarray(values)
    return {
        "median": round(float(np.median(a)), 3),
        "p99": round(float(np.percentile(a, 99)), 3),
        "n": len(values),
    }

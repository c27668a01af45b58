"""The room sizes the wearer hears on simulated walks, against the true rooms:
``python -m tools.sizes_said [--buildings 1 2 3] [--walks route reverse] [--frames N] [--fps F]
[--exposure S] [--config FILE] [--json] [--events-dir DIR [--reuse]]``.

Each building's route (and the same route walked backwards, ``reverse``) goes through the daemon
as a user runs it (``omnihelm run`` on the simulated helmet,
``sim:?building=B&walk=W&frames=N&fps=F&rate=0``: every frame, as fast as it goes, the default
place model and every stage; ``--exposure S`` adds ``&exposure=S``, each frame blurred by the
head's motion over S seconds; ``--config FILE`` is the daemon's), its events to a file. Their
``pose``, ``place`` and ``layout`` events then go to the product's announcer
(:class:`device.speech.Announcer`, its defaults) on the frames' own clock, polled at 10 Hz, with
:class:`device.speech_eval.SimSpeaker` (the utterance lengths of the configured rate), as
``omnihelm eval speech`` does with its own filter: the daemon's own speech events are paced on
its wall clock, which at ``rate=0`` runs ahead of the walk. Each utterance that says a size
("about 3 by 4 metres") is scored against the space the camera stands in as it starts (the
simulator's truth): right when that is a room and each spoken side is within 1 m of the true one
rounded (:func:`pipeline.geometry.floor_size`, the voice's measure, and
``tools.layout_speech``'s criterion). Also counted: the true rooms of the walk (stays of at
least ``device.speech_eval.TRUE_CHANGE_S``, 3 s) and those whose word was said during the stay
or 2.5 s after; and every place word said ("corridor", "stairs", ...): right when the camera was
in that place at some time from :data:`WORD_BEFORE_S` before the word starts (the place filter's
lag and the announcer's dwell) to 0.5 s after. A walk whose daemon ran with a stage off (its
last ``health`` event: no place model, say) is refused, naming the stage and why, rather than
scored as a walk where nothing was said. About 80 s a walk (1400 frames at 5 fps: the whole
route, as ``omnihelm eval speech``'s)."""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from device.speech import SpeechConfig
from device.speech_eval import TRUE_CHANGE_S as STAY_S
from device.speech_eval import announce_frames, raw_segments
from pipeline.geometry import floor_size

S = 1_000_000_000
SIZE = re.compile(r"about (\d+) by (\d+) metres")
#: a place word may come this long after the camera was in the place (s): the word of a stay
#: of 3 s is said during it or up to 2.5 s after (the rooms' count above)
WORD_BEFORE_S = 2.5


def daemon_events(
    building: int,
    walk: str,
    frames: int,
    fps: float,
    out: Path,
    reuse: bool = False,
    exposure: float = 0.0,
    config: Path | None = None,
) -> list[dict]:
    """Run the daemon on the building's walk (every frame; the camera's ``exposure`` s, its
    ``config`` file) and read its events (``reuse``: read ``out`` as an earlier run left it)."""
    if not reuse:
        uri = f"sim:?building={building}&walk={walk}&frames={frames}&fps={fps:g}&rate=0"
        if exposure > 0:
            uri += f"&exposure={exposure:g}"
        cmd = [sys.executable, "-m", "device", "run", "--camera", uri, "--imu", uri, "--gps", uri]
        if config is not None:
            cmd += ["--config", str(config)]
        env = dict(os.environ, OMNIHELM_SPEECH_PLAYER="")
        out.unlink(missing_ok=True)  # --events appends
        run = subprocess.run([*cmd, "--events", str(out)], env=env, capture_output=True, text=True)
        if run.returncode != 0:
            tail = run.stderr.strip().splitlines()[-1:] or ["no output"]
            raise SystemExit(f"omnihelm run on {uri} failed ({run.returncode}): {tail[0]}")
    return [json.loads(line) for line in out.read_text().splitlines() if line.strip()]


def check_stages(events: list[dict], what: str) -> None:
    """Raise SystemExit naming the first stage that the daemon's last ``health`` event says was
    not running (no place model: the cached default's key follows the sources of ``pipeline/``,
    so an edit there during a run leaves the later walks without one, and they would score as a
    walk where nothing is said)."""
    health = [e for e in events if e.get("type") == "health"]
    if not health:
        raise SystemExit(f"{what}: no health event: not the daemon's events")
    for name, stage in sorted(health[-1].get("stages", {}).items()):
        if stage.get("state") != "running":
            reason = stage.get("reason") or "no reason given"
            raise SystemExit(f"{what}: the {name} stage was {stage.get('state')}: {reason}")


def announce(events: list[dict], config: SpeechConfig | None = None) -> list[dict]:
    """The utterances (the announcer's ``speech`` events as they start, ``t_ns`` on the frames'
    clock) that the daemon's ``pose``, ``place`` and ``layout`` events make, fed at their
    frames' times (:func:`device.speech_eval.announce_frames`)."""
    frame = sorted(
        (e for e in events if e.get("type") in ("pose", "place", "layout")),
        key=lambda e: e["t_ns"],
    )
    if not frame:
        return []
    start, end = int(frame[0]["t_ns"]) - S, int(frame[-1]["t_ns"]) + 5 * S
    said = announce_frames(((int(e["t_ns"]), [e]) for e in frame), start, end, config=config)
    return [e for e in said if e.get("type") == "speech" and e.get("state") == "started"]


def truth_of(building: int, walk: str, frames: int, fps: float) -> dict:
    """Per frame of the walk: the true place and the true space's floor size along its walls
    (m, shorter first)."""
    from sim.session import SimOptions, SimSession

    s = SimSession(SimOptions(building=building, walk=walk, frames=frames, fps=fps))
    view = s.view()
    place, size = [], []
    for k in range(s.walk.n_frames):
        t = view.truth(k)
        space = s.building.space_at(np.asarray(t["position"]))
        place.append(str(t["place"]))
        size.append(None if space is None else floor_size(space.polygon))
    return {"place": place, "size": size}


def score(said: list[dict], truth: dict, poses: list[dict]) -> dict:
    """The sizes said against the truth; the true rooms and whether their word was said.
    ``poses``: the daemon's ``pose`` events (their ``seq``, the walk's frame, and ``t_ns``, the
    frame's time on the daemon's clock, which the utterances' are on)."""
    seq = np.array([p["seq"] for p in poses])
    t_ns = np.array([p["t_ns"] for p in poses])
    order = np.argsort(t_ns)
    seq, t_ns = seq[order], t_ns[order]

    def frame_at(t: int) -> int:
        return int(seq[max(int(np.searchsorted(t_ns, t, side="right")) - 1, 0)])

    rows = []
    for e in said:
        m = SIZE.search(e.get("text", ""))
        if m is None:
            continue
        k = frame_at(e["t_ns"])
        true = truth["size"][k]
        spoken = (int(m.group(1)), int(m.group(2)))
        rounded = None if true is None else tuple(max(1, round(v)) for v in true)
        right = bool(
            truth["place"][k] == "room"
            and rounded is not None
            and all(abs(a - b) <= 1 for a, b in zip(spoken, rounded, strict=True))
        )
        rows.append(
            {
                "t_s": round((e["t_ns"] - t_ns[0]) / S, 1),
                "text": e["text"],
                "true_place": truth["place"][k],
                "true_size_m": None if true is None else [round(v, 1) for v in true],
                "right": right,
            }
        )
    # the true rooms: stays of STAY_S or more, on the daemon's clock through its frames
    rooms = [
        (lo, hi)
        for label, lo, hi in raw_segments(np.asarray(truth["place"])[seq], t_ns / S)
        if label == "room" and hi - lo >= STAY_S
    ]
    heard = sum(
        any(e["text"].startswith("room") and lo <= e["t_ns"] / S <= hi + 2.5 for e in said)
        for lo, hi in rooms
    )
    words = [e for e in said if e.get("kind") == "place"]
    places = np.asarray(truth["place"])
    right = [
        e["place"]
        in places[frame_at(e["t_ns"] - WORD_BEFORE_S * S) : frame_at(e["t_ns"] + S // 2) + 1]
        for e in words
    ]
    return {
        "sizes_said": len(rows),
        "sizes_right": sum(r["right"] for r in rows),
        "rooms": len(rooms),
        "rooms_said": heard,
        "words_said": len(words),
        "words_right": int(sum(right)),
        "words_wrong": [e["text"] for e, ok in zip(words, right, strict=True) if not ok],
        "sizes": rows,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--buildings", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument(
        "--walks", nargs="+", default=["route", "reverse"], choices=["route", "reverse"]
    )
    ap.add_argument("--frames", type=int, default=1400)
    ap.add_argument("--fps", type=float, default=5.0)
    ap.add_argument("--exposure", type=float, default=0.0, help="the camera's exposure, s")
    ap.add_argument("--config", type=Path, help="the daemon's TOML configuration")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--events-dir", type=Path, help="keep the daemon's events there")
    ap.add_argument("--reuse", action="store_true", help="score the events kept in --events-dir")
    args = ap.parse_args(argv)
    if args.reuse and args.events_dir is None:
        ap.error("--reuse needs --events-dir")
    report = {}
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.events_dir or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        for b in args.buildings:
            for walk in args.walks:
                name = f"b{b}-{walk}-f{args.frames}-fps{args.fps:g}"
                name += f"-exp{args.exposure:g}" if args.exposure > 0 else ""
                path = folder / f"{name}.jsonl"
                events = daemon_events(
                    b, walk, args.frames, args.fps, path, args.reuse, args.exposure, args.config
                )
                check_stages(events, str(path))
                poses = [e for e in events if e.get("type") == "pose"]
                truth = truth_of(b, walk, args.frames, args.fps)
                report[f"building {b} {walk}"] = score(announce(events), truth, poses)
    total = {k: sum(r[k] for r in report.values()) for k in ("sizes_said", "sizes_right")}
    total |= {k: sum(r[k] for r in report.values()) for k in ("rooms", "rooms_said")}
    total |= {k: sum(r[k] for r in report.values()) for k in ("words_said", "words_right")}
    if args.json:
        print(json.dumps({"walks": report, "total": total}, indent=1))
        return 0
    for name, r in report.items():
        print(f"{name}: rooms {r['rooms']}, said {r['rooms_said']}; sizes said "
              f"{r['sizes_said']}, right {r['sizes_right']}; place words said "
              f"{r['words_said']}, right {r['words_right']} {r['words_wrong'] or ''}")  # fmt: skip
        for row in r["sizes"]:
            mark = "right" if row["right"] else "WRONG"
            print(f"  {row['t_s']:7.1f} s  {row['text']!r}: {row['true_place']} "
                  f"{row['true_size_m']} {mark}")  # fmt: skip
    print(f"all: rooms {total['rooms']}, said {total['rooms_said']}; sizes said "
          f"{total['sizes_said']}, right {total['sizes_right']}; place words said "
          f"{total['words_said']}, right {total['words_right']}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

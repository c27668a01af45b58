"""``omnihelm eval speech``: what the wearer would hear on simulated walks, against the truth.

Per building: a training walk makes the 1-NN place model (LIS, n = 8, as ``eval place``); a test
walk (another seed and visit; its route, and the same route walked backwards) is a stream at
``fps`` (at most ``frames``: 1400 at 5 fps is the whole route, about 4 minutes, as ``eval
place``'s stream); each frame's 1-NN label goes through the
product's temporal filter (:class:`pipeline.place.TemporalFilter`, its defaults), whose changes
are the ``place`` events of the daemon (confidence: the filter's posterior); the truth's camera
poses are the ``pose`` events (world up = +z). The :class:`device.speech.Announcer` with its
defaults runs on them, polled at ``poll_hz`` (the daemon polls once per loop turn), with a
simulated speaker whose utterances last what espeak-ng's ``--stdout`` samples say when it is
installed, else :func:`device.speaker.expected_duration_s` at the configured rate. A camera loss
(3 s) is injected at the middle of each walk. Layouts are not computed here (the room words are
said without their summary: utterances are shorter than on the helmet).

Figures (issue 18 item 6): place utterances per minute; the share of utterances completed;
filter changes per minute against the truth's; for each true change of place that lasts >= 3 s
(segments shorter than 3 s are merged into the one before), whether and how soon its place was
said; each urgent place reached (stairs, elevator), whether its word was said and how soon
after the filter's change and the true one; the camera loss's latency.
"""

from __future__ import annotations

import functools
import hashlib
import logging
import shutil
import subprocess
import time
from collections.abc import Callable, Iterable
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from device.speaker import CUT, FINISHED, expected_duration_s, wav_duration_s
from device.speech import URGENT_PLACES, Announcer, SpeechConfig

log = logging.getLogger(__name__)

S = 1_000_000_000
#: a true change counts when the new place lasts this long, s (the issue)
TRUE_CHANGE_S = 3.0
#: targets of issue 18
TARGETS = {
    "urgent_after_filter_s": 1.0,
    "urgent_after_truth_s": 2.0,
    "sensor_loss_s": 1.0,
    "place_utterances_per_minute": 4.0,
    "completed_share": 0.95,
    "true_changes_said_share": 0.90,
    "true_change_latency_s": 2.5,
    "filter_over_truth_changes": 1.5,
}


class SimSpeaker:
    """A speaker on the eval's clock: an utterance lasts ``duration(text, rate)`` s, plus its
    earcon's length."""

    def __init__(self, clock: Callable[[], int], duration: Callable[[str, int], float]) -> None:
        self._clock, self._duration = clock, duration
        self._playing: tuple[Callable[[str, str], None], int] | None = None

    def say(self, text: str, *, rate: int, volume: int, on_end, sound=None) -> None:
        if self._playing is not None:
            self._playing[0](CUT, "")
        seconds = (wav_duration_s(sound) if sound is not None else 0.0) + (
            self._duration(text, rate) if text else 0.0
        )
        self._playing = (on_end, self._clock() + int(seconds * S))

    def tick(self, now_ns: int) -> None:
        if self._playing is not None and now_ns >= self._playing[1]:
            on_end, self._playing = self._playing[0], None
            on_end(FINISHED, "")

    def cut(self) -> None:
        if self._playing is not None:
            on_end, self._playing = self._playing[0], None
            on_end(CUT, "")

    def close(self, timeout: float = 3.0) -> None:
        pass


def espeak_duration(voice: str = "en") -> Callable[[str, int], float] | None:
    """Durations from espeak-ng's own samples (``--stdout``: a 44-byte WAV header, 16-bit
    mono at 22050 Hz), or None when espeak-ng is not installed."""
    exe = shutil.which("espeak-ng")
    if exe is None:
        return None
    cache: dict[tuple[str, int], float] = {}

    def duration(text: str, rate: int) -> float:
        key = (text, rate)
        if key not in cache:
            wav = subprocess.run(
                [exe, "-v", voice, "-s", str(rate), "--stdout", text],
                capture_output=True,
                check=True,
            ).stdout
            cache[key] = max(0, len(wav) - 44) / 2 / 22050.0
        return cache[key]

    return duration


def stable_segments(places: np.ndarray, t_s: np.ndarray, min_s: float) -> list[tuple]:
    """``(label, start_s, end_s)`` of the truth with segments shorter than ``min_s`` merged
    into the one before (a doorway crossed is not a place the wearer stays in)."""
    raw = []
    start = 0
    for k in range(1, len(places) + 1):
        if k == len(places) or places[k] != places[start]:
            raw.append([str(places[start]), float(t_s[start]), float(t_s[min(k, len(t_s) - 1)])])
            start = k
    out: list[list] = []
    for seg in raw:
        if out and (seg[2] - seg[1] < min_s or seg[0] == out[-1][0]):
            out[-1][2] = seg[2]
        else:
            out.append(seg)
    return [tuple(s) for s in out]


def raw_segments(places: np.ndarray, t_s: np.ndarray) -> list[tuple]:
    """``(label, start_s, end_s)`` of every run of one label in the truth."""
    return stable_segments(places, t_s, 0.0)


def announce_frames(
    frames: Iterable[tuple[int, list[dict[str, Any]]]],
    start_ns: int,
    end_ns: int,
    *,
    config: SpeechConfig | None = None,
    duration: Callable[[str, int], float] | None = None,
    poll_hz: float = 10.0,
    sensors: Callable[[int], dict[str, str]] | None = None,
) -> list[dict[str, Any]]:
    """The product's announcer on a walk's own clock: every event it gives (``t_ns`` on that
    clock), polled at ``poll_hz`` from ``start_ns`` to ``end_ns``, with a :class:`SimSpeaker`
    (``duration``: None, :func:`device.speaker.expected_duration_s`). ``frames``: ``(t_ns,
    events)`` in time order, each frame's ``pose`` / ``place`` / ``layout`` events observed
    once the clock reaches it (drawn one frame ahead); ``sensors(t_ns)``: the supervisor's
    states at a poll (None: the camera ok)."""
    now = [start_ns]
    speaker = SimSpeaker(lambda: now[0], duration or expected_duration_s)
    announcer = Announcer(speaker, config or SpeechConfig(), clock=lambda: now[0])
    frames = iter(frames)
    pending = next(frames, None)
    out: list[dict[str, Any]] = []
    for t in range(start_ns, end_ns + 1, int(S / poll_hz)):
        now[0] = t
        while pending is not None and pending[0] <= t:
            for e in pending[1]:
                announcer.observe(e)
            pending = next(frames, None)
        speaker.tick(t)
        out += announcer.poll(t, sensors(t) if sensors else {"camera": "ok"})
    return out


def simulate(
    truth: np.ndarray,
    t_s: np.ndarray,
    labels: np.ndarray,
    positions: np.ndarray,
    R_wc: np.ndarray,
    *,
    config: SpeechConfig | None = None,
    duration: Callable[[str, int], float] | None = None,
    poll_hz: float = 10.0,
    loss_at_s: float | None = None,
    loss_s: float = 3.0,
) -> dict[str, Any]:
    """Run the filter and the announcer over one walk; the events and the filter's changes.

    Parameters
    ----------
    truth, labels
        (N,) the true place and the 1-NN label of each frame.
    t_s
        (N,) frame times, s.
    positions, R_wc
        (N, 3) and (N, 3, 3): the camera's true poses (world z up), m.
    """
    from pipeline.eval.place import CLASSES
    from pipeline.frontend import Confirmation
    from pipeline.geometry import quat_from_matrix
    from pipeline.place import TemporalFilter

    extra = sorted(set(map(str, labels)) - set(CLASSES))  # building 1's street: "outdoor"
    filt = TemporalFilter([*CLASSES, *extra])
    confirmation = Confirmation()  # the daemon's place stage's second event of a change
    t0 = float(t_s[0])
    frame_ns = ((t_s - t0) * S).astype(np.int64) + S  # the walk starts 1 s after "ready"
    changes: list[tuple[float, str, float]] = []  # (t_s, label, confidence) of the filter

    def frames():
        for k, tk in enumerate(map(int, frame_ns)):
            pose = {
                "type": "pose",
                "t_ns": tk,
                "position": positions[k].tolist(),
                "orientation": quat_from_matrix(R_wc[k]).tolist(),
                "up": [0.0, 0.0, 1.0],
            }
            best, changed = filt.update(str(labels[k]), tk)
            confidence = float(np.max(filt.posterior))
            confirmed = confirmation.update(changed, confidence)
            if not (changed or confirmed):
                yield tk, [pose]
                continue
            place = {"type": "place", "t_ns": tk, "category": best, "confidence": confidence}
            if changed:
                changes.append((tk / S, best, confidence))
            else:
                place["confirmed"] = True
            yield tk, [pose, place]

    def sensors(t: int) -> dict[str, str]:
        lost = loss_at_s is not None and loss_at_s <= (t - S) / S + t0 < loss_at_s + loss_s
        return {"camera": "reopening" if lost else "ok"}

    events = announce_frames(
        frames(),
        0,
        int(frame_ns[-1]) + 5 * S,
        config=config,
        duration=duration,
        poll_hz=poll_hz,
        sensors=sensors,
    )
    for e in events:
        e["t_s"] = (e["t_ns"] - S) / S + t0  # back on the walk's clock
    changes = [((tc * S - S) / S + t0, lab, c) for tc, lab, c in changes]
    return {"events": events, "changes": changes}


def score(
    truth: np.ndarray, t_s: np.ndarray, sim: dict[str, Any], loss_at_s: float | None
) -> dict[str, Any]:
    """The figures of one walk (module docstring)."""
    events, changes = sim["events"], sim["changes"]
    started = [e for e in events if e["type"] == "speech" and e["state"] == "started"]
    ended = [e for e in events if e["type"] == "speech" and e["state"] != "started"]
    places = [e for e in started if e["kind"] == "place"]
    minutes = (float(t_s[-1]) - float(t_s[0])) / 60.0
    stable = stable_segments(truth, t_s, TRUE_CHANGE_S)
    true_changes = []
    for prev, seg in zip(stable, stable[1:], strict=False):
        label, start, end = seg
        if end - start < TRUE_CHANGE_S:
            continue
        said = [e for e in places if e["place"] == label and start - 1.0 <= e["t_s"] <= end]
        true_changes.append(
            {
                "from": prev[0],
                "to": label,
                "t_s": round(start, 2),
                "said_after_s": round(said[0]["t_s"] - start, 2) if said else None,
            }
        )
    urgent = []
    for label, start, end in raw_segments(truth, t_s):
        if label not in URGENT_PLACES:
            continue
        said = [e for e in places if e["place"] == label and start - 1.0 <= e["t_s"] <= end + 2.0]
        filt = [c for c in changes if c[1] == label and start - 1.0 <= c[0] <= end + 2.0]
        u = {"place": label, "t_s": round(start, 2), "lasts_s": round(end - start, 2)}
        u["said"] = bool(said)
        u["after_truth_s"] = round(said[0]["t_s"] - start, 2) if said else None
        # the filter's change the word answers: the last one to this place before it was said
        # (a filter that flickers out and back restarts the dwell)
        before = [c for c in filt if said and c[0] <= said[0]["t_s"]]
        u["after_filter_s"] = round(said[0]["t_s"] - before[-1][0], 2) if before else None
        u["filter_changed"] = bool(filt)
        urgent.append(u)
    loss = None
    if loss_at_s is not None:
        lost = [e for e in started if e["kind"] == "sensor" and e["t_s"] >= loss_at_s - 1e-6]
        loss = round(lost[0]["t_s"] - loss_at_s, 2) if lost else None
    truth_changes = len(raw_segments(truth, t_s)) - 1
    return {
        "minutes": round(minutes, 2),
        "utterances": len(started),
        "place_utterances": len(places),
        "place_utterances_per_minute": round(len(places) / minutes, 2),
        "completed_share": round(
            sum(e["state"] == FINISHED for e in ended) / max(1, len(ended)), 3
        ),
        "cut": sum(e["state"] == CUT for e in ended),
        "filter_changes": len(changes),
        "truth_changes": truth_changes,
        "filter_over_truth_changes": round(len(changes) / max(1, truth_changes), 2),
        "true_changes": true_changes,
        "urgent": urgent,
        "sensor_loss_said_after_s": loss,
        "said": [(round(e["t_s"], 2), _heard(e), e["priority"]) for e in started],
        "filter": [(round(t, 2), label, round(c, 3)) for t, label, c in changes],
        "truth": [(label, round(a, 2), round(b, 2)) for label, a, b in raw_segments(truth, t_s)],
    }


@functools.cache
def _labels_digest() -> str:
    """12 hex digits of the sources the cached labels are made by: the simulator's renders, the
    LIS and the 1-NN of the pipeline and its evaluations (labels kept from other code are made
    again, not read)."""
    from device.place_model import hash_sources

    h = hashlib.sha256()
    hash_sources(h, evaluations=True)
    return h.hexdigest()[:12]


def _walk_labels(building: int, walk: str, frames: int | None, fps: float, size, cache_dir) -> dict:
    """Render (cached) the training and test walks of ``building``; the test stream's truth,
    times, 1-NN labels and true poses (kept in ``cache_dir`` too, under the digest of their
    sources: the policy's figures can be remade without describing the frames again)."""
    keys = ("truth", "t_s", "labels", "positions", "R_wc")
    store = None
    if cache_dir is not None:
        tag = "" if walk == "route" else f"-{walk}"
        name = (
            f"speech-walk-b{building}{tag}-f{frames}-fps{fps:g}-{size[0]}x{size[1]}"
            f"-{_labels_digest()}.npz"
        )
        store = Path(cache_dir) / name
        if store.is_file():
            with np.load(store) as z:
                return {k: z[k] for k in keys}
    from pipeline.eval.frames import render_walk
    from pipeline.eval.place import describe_lis, nearest_labels
    from sim.session import SimOptions, SimSession

    common = {"building": building, "size": tuple(size), "imu": "mpu6050-calibrated"}
    train = render_walk(
        "train", SimOptions(frames=480, seed=1, visit=0, **common), cache_dir=cache_dir
    )
    test_opts = SimOptions(walk=walk, frames=frames, fps=fps, seed=2, visit=1, **common)
    test = render_walk("test", test_opts, cache_dir=cache_dir)
    (tr,), _ = describe_lis(train, (8,))
    (te,), _ = describe_lis(test, (8,))
    labels, _ = nearest_labels(te, tr, train.places)
    view = SimSession(test_opts).view()
    positions = np.array([np.asarray(view.camera_pose(k)[1], float) for k in range(len(test))])
    out = {
        "truth": np.asarray(test.places).astype(str),
        "t_s": test.t_s,
        "labels": np.asarray(labels).astype(str),
        "positions": positions,
        "R_wc": test.R_wc,
    }
    if store is not None:
        store.parent.mkdir(parents=True, exist_ok=True)
        np.savez(store, **out)
    return out


def run(
    buildings=(1, 2, 3),
    *,
    walks=("route", "reverse"),
    frames: int | None = 1400,
    fps: float = 5.0,
    size=(640, 480),
    cache_dir=None,
    config: SpeechConfig | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Every building's walk and the pooled figures with the targets."""
    say = progress or (lambda m: log.info("%s", m))
    config = config or SpeechConfig()
    t_start = time.perf_counter()
    duration = espeak_duration(config.voice)
    results = {}
    for b, kind in [(b, k) for b in buildings for k in walks]:
        say(f"building {b}, {kind}: rendering (cached), describing, 1-NN")
        w = _walk_labels(b, kind, frames, fps, size, cache_dir)
        mid = float(w["t_s"][0] + (w["t_s"][-1] - w["t_s"][0]) / 2)
        sim = simulate(
            w["truth"],
            w["t_s"],
            w["labels"],
            w["positions"],
            w["R_wc"],
            config=config,
            duration=duration,
            loss_at_s=mid,
        )
        results[f"building-{b}" + ("" if kind == "route" else f"-{kind}")] = score(
            w["truth"], w["t_s"], sim, mid
        )
    report = pooled(results)
    report["config"] = {
        "buildings": list(buildings),
        "walks": list(walks),
        "frames": frames,
        "fps": fps,
        "size": list(size),
        "speech": asdict(config),
        "durations": "espeak-ng --stdout" if duration is not None else "expected_duration_s",
    }
    report["walks"] = results
    report["seconds"] = round(time.perf_counter() - t_start, 1)
    return report


def pooled(walks: dict[str, dict]) -> dict[str, Any]:
    """The figures over every walk, and the targets."""
    rows = list(walks.values())
    minutes = sum(r["minutes"] for r in rows)
    places = sum(r["place_utterances"] for r in rows)
    ended = sum(r["utterances"] for r in rows)
    cut = sum(r["cut"] for r in rows)
    true = [c for r in rows for c in r["true_changes"]]
    said = [c["said_after_s"] for c in true if c["said_after_s"] is not None]
    in_time = [s for s in said if s <= TARGETS["true_change_latency_s"]]
    urgent = [u for r in rows for u in r["urgent"]]
    losses = [r["sensor_loss_said_after_s"] for r in rows]
    ratio = sum(r["filter_changes"] for r in rows) / max(1, sum(r["truth_changes"] for r in rows))
    figures = {
        "minutes": round(minutes, 2),
        "place_utterances_per_minute": round(places / max(minutes, 1e-9), 2),
        "completed_share": round(1.0 - cut / max(1, ended), 3),
        "filter_over_truth_changes": round(ratio, 2),
        "true_changes": len(true),
        "true_changes_said_share": round(len(said) / max(1, len(true)), 3),
        "true_changes_said_in_time_share": round(len(in_time) / max(1, len(true)), 3),
        "true_change_latency_s_median": float(np.median(said)) if said else None,
        "true_change_latency_s_p90": float(np.percentile(said, 90)) if said else None,
        "true_changes_never_said": [c for c in true if c["said_after_s"] is None],
        "urgent_reached": len(urgent),
        "urgent_said": sum(u["said"] for u in urgent),
        "urgent_after_filter_s_max": _max(u["after_filter_s"] for u in urgent),
        "urgent_after_truth_s_max": _max(u["after_truth_s"] for u in urgent),
        "sensor_loss_said_after_s_max": _max(losses),
    }
    f = figures
    targets = [
        _target(
            "urgent places said",
            f["urgent_said"],
            "==",
            f["urgent_reached"],
        ),
        _target(
            "urgent: started after the filter's change, s (max)",
            f["urgent_after_filter_s_max"],
            "<=",
            TARGETS["urgent_after_filter_s"],
        ),
        _target(
            "urgent: started after the true change, s (max)",
            f["urgent_after_truth_s_max"],
            "<=",
            TARGETS["urgent_after_truth_s"],
        ),
        _target(
            "sensor loss said after, s (max)",
            f["sensor_loss_said_after_s_max"],
            "<=",
            TARGETS["sensor_loss_s"],
        ),
        _target(
            "place utterances per minute",
            f["place_utterances_per_minute"],
            "<=",
            TARGETS["place_utterances_per_minute"],
        ),
        _target("utterances completed", f["completed_share"], ">=", TARGETS["completed_share"]),
        _target(
            "true changes (>= 3 s) said within 2.5 s",
            f["true_changes_said_in_time_share"],
            ">=",
            TARGETS["true_changes_said_share"],
        ),
        _target(
            "filter changes / true changes",
            f["filter_over_truth_changes"],
            "<=",
            TARGETS["filter_over_truth_changes"],
        ),
    ]
    return {"figures": figures, "targets": targets}


def write_plots(report: dict[str, Any], out_dir: Path) -> list[Path]:
    """``speech-<walk>.png`` per walk: the true places, the filter's and what was said, on
    one time axis (needs matplotlib, the ``plots`` extra)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    colours = {
        "corridor": "#9ecae1",
        "room": "#a1d99b",
        "door": "#fdae6b",
        "stairs": "#de2d26",
        "elevator": "#756bb1",
        "outdoor": "#bdbdbd",
    }
    paths = []
    for name, walk in report["walks"].items():
        end = walk["truth"][-1][2]
        fig, ax = plt.subplots(figsize=(max(8.0, end / 12.0), 3.2))
        for label, a, b in walk["truth"]:
            ax.barh(2, b - a, left=a, color=colours.get(label, "#dddddd"), edgecolor="none")
        changes = walk["filter"]
        for (t, label, _), nxt in zip(changes, [*changes[1:], (end, None, 0)], strict=True):
            ax.barh(1, nxt[0] - t, left=t, color=colours.get(label, "#dddddd"), edgecolor="none")
        for t, text, priority in walk["said"]:
            ax.plot([t], [0], marker="v", color="#de2d26" if priority == "urgent" else "black")
            ax.text(t, -0.25, text, rotation=60, ha="right", va="top", fontsize=6)
        ax.set_yticks([0, 1, 2], ["said", "filter", "truth"])
        ax.set_ylim(-2.2, 2.6)
        ax.set_xlabel("time, s")
        ax.set_title(f"{name}: what the wearer hears")
        handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in colours.values()]
        ax.legend(handles, list(colours), ncol=6, fontsize=6, loc="upper right")
        fig.tight_layout()
        path = out_dir / f"speech-{name}.png"
        fig.savefig(path, dpi=120)
        plt.close(fig)
        paths.append(path)
    return paths


def _heard(e: dict[str, Any]) -> str:
    """What the wearer heard of a ``speech`` event: its earcon's tones, then its text."""
    tones = f"({e['earcon']} tones)" if e.get("earcon") else ""
    return " ".join(t for t in (tones, e["text"]) if t)


def _max(values) -> float | None:
    vals = [v for v in values if v is not None]
    return max(vals) if vals else None


def _target(what: str, value, op: str, bound) -> dict:
    if value is None:
        ok = False
    elif op == "<=":
        ok = value <= bound
    elif op == ">=":
        ok = value >= bound
    else:
        ok = value == bound
    return {"target": what, "value": value, "bound": f"{op} {bound:g}", "reached": bool(ok)}


__all__ = ["SimSpeaker", "pooled", "run", "score", "simulate", "stable_segments", "write_plots"]

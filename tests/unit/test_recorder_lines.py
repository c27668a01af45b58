"""/pipeline/lines built over all lines at once (device.recorder.lines_annotations): the same
LINE_LIST as drawing every edge pixel, with one point per LINE_STEP_PX of path."""

from __future__ import annotations

import numpy as np

from device import recorder as rec


class _Lines:
    """The part of pipeline.lines.LineSet the recorder reads."""

    def __init__(self, pixels: list[np.ndarray]) -> None:
        self.pixels = np.concatenate(pixels) if pixels else np.zeros((0, 2))
        self.offsets = np.concatenate([[0], np.cumsum([len(p) for p in pixels])]).astype(int)


def _arcs(rng: np.random.Generator, n: int) -> list[np.ndarray]:
    """Circle arcs of radius 20-300 px, one edge pixel per ~1 px of arc (jittered)."""
    out = []
    for _ in range(n):
        radius = rng.uniform(20.0, 300.0)
        span = rng.uniform(5.0, 150.0) / radius
        a = rng.uniform(0, 2 * np.pi) + np.linspace(0.0, span, int(span * radius) + 1)
        c = rng.uniform(100, 500, size=2)
        out.append(c + radius * np.c_[np.cos(a), np.sin(a)] + rng.normal(0, 0.05, (len(a), 2)))
    return out


def _segments(msg: dict) -> list[np.ndarray]:
    return [
        np.array([[q["x"], q["y"]] for q in p["points"]]).reshape(-1, 2, 2) for p in msg["points"]
    ]


def test_every_point_is_the_per_line_drawing() -> None:
    rng = np.random.default_rng(3)
    pixels = [*_arcs(rng, 12), np.array([[5.0, 6.0]]), np.zeros((0, 2))]
    labels = np.array([0, 1, 2, 3, 7, -2, 1, 1, 2, 0, 3, 3, 2, 1])
    got = rec.lines_annotations(_Lines(pixels), labels, 5_000_000_123, step_px=0.0)
    want = rec.annotations(list(zip(pixels, labels.tolist(), strict=True)), 5_000_000_123)
    assert [p["outline_color"] for p in got["points"]] == [
        p["outline_color"] for p in want["points"]
    ]
    assert got["points"][0]["timestamp"] == {"sec": 5, "nsec": 123}
    for a, b in zip(_segments(got), _segments(want), strict=True):
        assert a.shape == b.shape and np.abs(a - b).max() <= 0.005  # 0.01 px rounding
    # labels 7 and -2 (unknown): a grey list of their own, first; then labels 0 to 3
    assert len(got["points"]) == 5 and got["points"][0]["outline_color"] == rec.LINE_COLOURS[0]


def test_subsampled_lines_draw_the_same() -> None:
    rng = np.random.default_rng(4)
    pixels = _arcs(rng, 40)
    labels = rng.integers(0, 4, size=len(pixels))
    dense = rec.lines_annotations(_Lines(pixels), labels, 0, step_px=0.0)
    sparse = rec.lines_annotations(_Lines(pixels), labels, 0)
    n_dense = sum(len(p["points"]) for p in dense["points"])
    n_sparse = sum(len(p["points"]) for p in sparse["points"])
    assert n_sparse < n_dense / 3
    drawn = np.concatenate(_segments(sparse))  # (S, 2, 2)
    a, b = drawn[:, 0], drawn[:, 1]
    ab = b - a
    for arc in pixels:
        # every edge pixel within 0.3 px of a drawn segment (the 0.05 px jitter included)
        t = np.clip(np.einsum("psk,sk->ps", arc[:, None] - a, ab) / (ab**2).sum(1), 0, 1)
        d = np.linalg.norm(arc[:, None] - (a + t[..., None] * ab), axis=2).min(axis=1)
        assert d.max() < 0.3
    # both ends of each line are drawn
    ends = {tuple(np.round(p, 2)) for arc in pixels for p in (arc[0], arc[-1])}
    points = {(q["x"], q["y"]) for p in sparse["points"] for q in p["points"]}
    assert ends <= points


def test_subsample_path_keeps_one_point_per_step() -> None:
    line = np.c_[np.arange(11.0), np.zeros(11)]  # 10 px, a point per px
    pixels = np.concatenate([line, line + 100.0, [[0.0, 0.0]]])
    keep = rec.subsample_path(pixels, np.array([0, 11, 22, 23]), 4.0)
    assert np.flatnonzero(keep[:11]).tolist() == [0, 4, 8, 10]
    assert np.flatnonzero(keep[11:22]).tolist() == [0, 4, 8, 10]  # from its own first point
    assert keep[22]

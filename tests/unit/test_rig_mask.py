"""The rig's self-occlusion mask: the file and its errors, the calibration's ``[mirror] rig_mask``,
the valid areas that leave it out, and ``omnihelm calib mask`` on a synthetic recording."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from device.cli import main
from hal.calibration import Calibration, MirrorRing, load_calibration, save_calibration
from hal.calibration.rig_mask import read_rig_mask, write_rig_mask
from hal.errors import CalibrationError
from hal.recording import SessionWriter
from hal.types import Frame
from pipeline.calibration.rig_mask import NotEnoughMotionError, find_rig_mask
from pipeline.features import calibration_mask
from pipeline.lines import BearingTable

W, H = 160, 120
CENTER, RADIUS = (79.5, 59.5), (14.0, 56.0)
ROD_AZIMUTH, ROD_HALF_WIDTH = 2.3, 3.0


def calibration(mirror: MirrorRing | None = None) -> Calibration:
    return Calibration(
        model="omni",
        size=(W, H),
        center=CENTER,
        focal=(60.0, 60.0),
        xi=1.0,
        mirror=mirror or MirrorRing(CENTER, RADIUS),
    )


def rod_band() -> np.ndarray:
    """The planted rod: a radial band at ROD_AZIMUTH, on the ring."""
    v, u = np.mgrid[0:H, 0:W]
    du, dv = u - CENTER[0], v - CENTER[1]
    along = du * math.cos(ROD_AZIMUTH) + dv * math.sin(ROD_AZIMUTH)
    across = -du * math.sin(ROD_AZIMUTH) + dv * math.cos(ROD_AZIMUTH)
    return (
        (np.abs(across) <= ROD_HALF_WIDTH) & (along > 0) & MirrorRing(CENTER, RADIUS).mask((H, W))
    )


def walk_frames(n: int = 40, moving: bool = True, seed: int = 3) -> list[np.ndarray]:
    """A textured scene turning and shifting about the mirror's centre (the head turning while
    walking), the rod planted on top, sensor noise."""
    rng = np.random.default_rng(seed)
    texture = cv2.GaussianBlur(rng.uniform(0, 255, (3 * H, 3 * W)).astype(np.float32), (0, 0), 2.5)
    texture = cv2.normalize(texture, None, 20, 235, cv2.NORM_MINMAX)
    band = rod_band()
    v, _ = np.mgrid[0:H, 0:W]
    out = []
    for k in range(n):
        angle = 37.0 * k if moving else 0.0
        shift = (rng.uniform(-W, W), rng.uniform(-H, H)) if moving else (0.0, 0.0)
        M = cv2.getRotationMatrix2D((1.5 * W, 1.5 * H), angle, 1.0)
        M[:, 2] += shift
        scene = cv2.warpAffine(texture, M, (3 * W, 3 * H), borderMode=cv2.BORDER_REFLECT)
        img = scene[H : 2 * H, W : 2 * W].copy()
        img[band] = 40.0 + 60.0 * (v[band] % 7 == 0)  # dark metal with marks along it
        img += rng.normal(0.0, 2.0, img.shape)
        out.append(np.clip(np.rint(img), 0, 255).astype(np.uint8))
    return out


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum()) / float((a | b).sum())


# ---------------------------------------------------------------------- the finder


def test_finds_a_planted_rod_band():
    res = find_rig_mask(walk_frames(), MirrorRing(CENTER, RADIUS))
    ring = MirrorRing(CENTER, RADIUS).mask((H, W))
    found = ~res.scene & ring
    truth = rod_band()
    assert res.kept == 40 and res.components == 1
    assert (found & truth).sum() >= 0.95 * truth.sum()  # the whole band
    # and little else: its blurred edge and the grown margin, within 3 px of the band
    near = cv2.dilate(truth.astype(np.uint8), np.ones((7, 7), np.uint8)).astype(bool)
    assert not (found & ~near).any()
    assert iou(found, truth) >= 0.5
    assert res.coverage == pytest.approx(found.sum() / ring.sum())


def test_a_scene_without_a_rig_gives_an_empty_mask():
    frames = walk_frames()
    clean = walk_frames(seed=3)
    for f, c in zip(frames, clean, strict=True):
        c[rod_band()] = f[np.roll(rod_band(), 40, axis=1)]  # the band shows the scene too
    res = find_rig_mask(iter(clean), MirrorRing(CENTER, RADIUS))
    assert res.coverage < 0.002


def test_a_still_helmet_is_refused():
    with pytest.raises(NotEnoughMotionError, match=r"only 1 of 30 frames show motion"):
        find_rig_mask(walk_frames(30, moving=False), MirrorRing(CENTER, RADIUS))


# ---------------------------------------------------------------------- the file


def test_mask_file_errors_are_one_line(tmp_path):
    good = tmp_path / "m.png"
    write_rig_mask(~rod_band(), good)
    assert np.array_equal(read_rig_mask(good, (W, H)), ~rod_band())
    cases = {
        "missing.png": r"missing.png: no such rig mask file",
        "text.png": r"text.png: not an image",
        "colour.png": r"colour.png: not a rig mask: 3 channels",
        "gray.png": r"gray.png: not a rig mask: \d+ gray levels",
        "small.png": r"small.png: the rig mask is 80x60, the calibration is for 160x120",
    }
    (tmp_path / "text.png").write_text("not a picture")
    cv2.imwrite(str(tmp_path / "colour.png"), np.full((H, W, 3), 255, np.uint8))
    cv2.imwrite(str(tmp_path / "gray.png"), np.arange(W * H, dtype=np.uint8).reshape(H, W))
    cv2.imwrite(str(tmp_path / "small.png"), np.full((H // 2, W // 2), 255, np.uint8))
    for name, pattern in cases.items():
        with pytest.raises(ValueError, match=pattern) as info:
            read_rig_mask(tmp_path / name, (W, H))
        assert "\n" not in str(info.value)


def test_calibration_names_the_mask_relative_to_its_folder(tmp_path, monkeypatch):
    folder = tmp_path / "helmet"
    folder.mkdir()
    write_rig_mask(~rod_band(), folder / "rig-mask.png")
    mirror = MirrorRing(CENTER, RADIUS, rig_mask=str(folder / "rig-mask.png"))
    save_calibration(calibration(mirror), folder / "calibration.toml")
    text = (folder / "calibration.toml").read_text()
    assert 'rig_mask = "rig-mask.png"' in text
    monkeypatch.chdir(tmp_path)  # read from elsewhere: still beside the calibration
    calib = load_calibration(folder / "calibration.toml")
    assert calib.mirror.rig_mask == str((folder / "rig-mask.png").resolve())
    assert calib == calibration(MirrorRing(CENTER, RADIUS, rig_mask=calib.mirror.rig_mask))
    plain = calibration()
    assert calib.fingerprint() != plain.fingerprint()
    # the fingerprint names the mask's contents, not where it is
    moved = tmp_path / "elsewhere.png"
    moved.write_bytes((folder / "rig-mask.png").read_bytes())
    again = calib.with_mirror(MirrorRing(CENTER, RADIUS, rig_mask=str(moved)))
    assert again.fingerprint() == calib.fingerprint()
    assert plain.to_dict()["mirror"] == {"center": list(CENTER), "radius": list(RADIUS)}


def test_a_bad_mask_named_by_a_calibration_is_one_line(tmp_path):
    cv2.imwrite(str(tmp_path / "rig-mask.png"), np.full((H // 2, W // 2), 255, np.uint8))
    (tmp_path / "calibration.toml").write_text(
        calibration().dumps().replace("[mirror]\n", '[mirror]\nrig_mask = "rig-mask.png"\n')
    )
    with pytest.raises(CalibrationError) as info:
        load_calibration(tmp_path / "calibration.toml")
    msg = str(info.value)
    assert "\n" not in msg
    assert "calibration.toml: key 'mirror.rig_mask': " in msg
    assert "the rig mask is 80x60, the calibration is for 160x120" in msg


def test_every_valid_area_leaves_the_rig_out(tmp_path):
    write_rig_mask(~rod_band(), tmp_path / "m.png")
    plain = calibration()
    masked = calibration(MirrorRing(CENTER, RADIUS, rig_mask=str(tmp_path / "m.png")))
    ring = plain.mirror.mask((H, W))
    assert np.array_equal(masked.mirror.mask((H, W)), ring & ~rod_band())
    v, u = np.nonzero(rod_band())
    assert not masked.mirror.contains(u, v).any() and plain.mirror.contains(u, v).all()
    # lines (and so LIS) and the odometry's interest points
    t0, t1 = BearingTable.from_calibration(plain), BearingTable.from_calibration(masked)
    assert np.array_equal(t1.valid, t0.valid & ~rod_band())
    # the lines are found on the ring with the rig (its lines dropped after: test below)
    assert np.array_equal(t1.area, t0.valid) and t1.n_valid == t0.n_valid
    assert np.array_equal(calibration_mask(masked, (H, W)), ring & ~rod_band())
    # a crop or a resize has other pixels: the mask is not carried over
    assert masked.scaled(0.5).mirror.rig_mask is None


# ---------------------------------------------------------------------- the command


def write_walk(path: Path, frames: list[np.ndarray], calib: Calibration) -> None:
    t0 = 10**12
    with SessionWriter(path, calibration=calib, device={"camera": "synthetic"}) as w:
        for k, image in enumerate(frames):
            w.write_frame(Frame(image, k, t0 + k * 50_000_000, None))


def test_calib_mask_finds_the_rod_on_a_recording(tmp_path, capsys):
    session = tmp_path / "walk.mcap"
    write_walk(session, walk_frames(), calibration())
    save_calibration(calibration(), tmp_path / "camera.toml")
    out = tmp_path / "calib.toml"
    code = main(
        ["calib", "mask", str(session), "--calib", str(tmp_path / "camera.toml"), "--out", str(out)]
    )
    text = capsys.readouterr().out
    assert code == 0, text
    assert "40 of 40 frames in motion; the rig covers" in text and "% of the ring (1 part)" in text
    calib = load_calibration(out)
    assert Path(calib.mirror.rig_mask) == (tmp_path / "rig-mask.png").resolve()
    hidden = ~calib.mirror.rig_scene((W, H)) & calib.mirror.without_rig_mask().mask((H, W))
    assert (hidden & rod_band()).sum() >= 0.95 * rod_band().sum() and iou(hidden, rod_band()) >= 0.5
    # the session's own calibration by default, JSON
    code = main(["calib", "mask", str(session), "--mask", str(tmp_path / "m2.png"), "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 0 and doc["kept"] == 40 and doc["components"] == 1
    assert np.array_equal(read_rig_mask(tmp_path / "m2.png"), calib.mirror.rig_scene())


def test_calib_mask_refuses_a_still_recording(tmp_path, capsys):
    session = tmp_path / "still.mcap"
    write_walk(session, walk_frames(25, moving=False), calibration())
    assert main(["calib", "mask", str(session), "--mask", str(tmp_path / "m.png")]) == 2
    err = capsys.readouterr().err
    assert "only 1 of 25 frames show motion" in err and err.strip().count("\n") == 0
    assert not (tmp_path / "m.png").exists()


def test_an_eval_refuses_a_mask_of_another_size(tmp_path, capsys):
    small = tmp_path / "small.png"
    write_rig_mask(np.ones((48, 64), bool), small)
    assert main(["eval", "layout", "--frames", "1", "--rig-mask", str(small)]) == 2
    err = capsys.readouterr().err
    assert "small.png: the rig mask is 64x48, the calibration is for 1024x768" in err
    assert err.strip().count("\n") == 0


# ---------------------------------------------------------------------- the lines


def _line_scene():
    """A 640x480 helmet (horizon at r ~ 120.5 px): the horizon, a step between a dark floor and a
    bright wall, and a rod's radial band below it; the rig mask a wider band at the rod's
    azimuth across the whole ring (as a found mask is wider than the rod)."""
    size, center = (640, 480), (319.5, 239.5)
    calib = Calibration(
        model="omni",
        size=size,
        center=center,
        focal=(120.0, 120.0),
        xi=1.0,
        mirror=MirrorRing(center, (40.0, 230.0)),
    )
    v, u = np.mgrid[0 : size[1], 0 : size[0]]
    du, dv = u - center[0], v - center[1]
    r = np.hypot(du, dv)
    az = 0.8
    along = du * math.cos(az) + dv * math.sin(az)
    across = np.abs(-du * math.sin(az) + dv * math.cos(az))
    image = np.where(r < 120.5, 60, 180).astype(np.uint8)
    image[(across <= 2.5) & (along > 45) & (along < 100)] = 250
    rig = (across <= 8) & (along > 0)
    return calib, image, rig


def test_a_line_across_the_rig_stays_whole_and_the_rigs_lines_go(tmp_path):
    from pipeline.lines import extract_lines

    calib, image, rig = _line_scene()
    write_rig_mask(~rig, tmp_path / "m.png")
    masked = calib.with_mirror(
        MirrorRing(calib.center, calib.mirror.radius, str(tmp_path / "m.png"))
    )
    plain_t, masked_t = BearingTable.from_calibration(calib), BearingTable.from_calibration(masked)
    assert np.array_equal(masked_t.rig, plain_t.valid & rig) and plain_t.rig is None

    def kinds(t):
        lines = extract_lines(image, t)
        up = np.abs(lines.normals @ t.upright)
        return lines, np.flatnonzero(up > 0.98), np.flatnonzero(up < 0.2)

    plain, horizon, radial = kinds(plain_t)
    assert len(horizon) == 1 and len(radial) >= 1  # the rod's edges are lines without the mask
    lines, horizon, radial = kinds(masked_t)
    # the mask changes nothing but which lines are the rig's: the others, the same
    on_rig = [
        rig[p[:, 1], p[:, 0]].mean() > 0.5
        for p in (np.rint(plain.line_pixels(i)).astype(int) for i in range(len(plain)))
    ]
    assert np.array_equal(lines.normals, plain.normals[~np.asarray(on_rig)]) and any(on_rig)
    assert len(radial) == 0  # wholly on the rig: dropped
    assert len(horizon) == 1  # one line, not cut where it crosses the mask
    px = np.rint(lines.line_pixels(int(horizon[0]))).astype(int)
    assert rig[px[:, 1], px[:, 0]].any()  # its points on the rig kept
    assert len(px) >= 0.9 * 2 * math.pi * 120.5

"""The simulator's numba kernels against brute-force numpy references, and compiled against
``NUMBA_DISABLE_JIT=1`` (the same frame, rendered by the plain Python of the kernels).

The ray caster's reference walks every cell border the ray crosses (no rectangles, no
acceleration) and takes the first point where the ray leaves the free space of the cells, or
enters a clutter object; the object hits' reference samples the ray every 0.5 mm.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sim import kernels as kern
from sim.generate import generate_building
from sim.geometry import CELL, EYE_HEIGHT
from sim.kernels import KIND_ELEV_DOOR, KIND_SHAFT, SHAPE_BOX, SHAPE_CYLINDER
from sim.people import PARTS
from sim.render import Renderer

ROOT = Path(__file__).resolve().parents[2]
#: the tiny frame rendered compiled and interpreted
TINY = (48, 36)


def _tiny_pose(b):
    """A camera in building 1's corridor 1.5 m behind a walker (time 0), axis world-down."""
    from sim.people import WALK_LANE, People

    people = People(b)
    p = next(q for q in people.persons if q.walking)
    x, y, _, _ = people.pose(p, 0.0)
    cor = next(s for s in b.spaces if s.category == "corridor" and s.storey == p.storey)
    yc = 0.5 * (cor.bbox[1] + cor.bbox[3])
    assert abs(abs(y - yc) - WALK_LANE) < 1e-9
    t = np.array([x - 1.5, yc, p.z + EYE_HEIGHT])  # on the centre line, as the wearer walks
    R = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
    return R, t


def _tiny_frame(out: str | None = None, **renderer_args) -> dict[str, np.ndarray]:
    """A 48x36 omni frame of building 1's corridor with a walker in view: image, range and the
    linear exposure straight from the kernel."""
    from sim.session import default_calibration

    b = generate_building(1)
    r = Renderer(b, default_calibration("omni", TINY), **renderer_args)
    R, t = _tiny_pose(b)
    res = r.render(R, t, lines=False, time_s=0.0)
    _, lin = _kernel_rays(r, r._bear, t, R)
    frame = {"image": res.image, "range": res.range, "linear": lin}
    if out is not None:
        np.savez(out, **frame)
    return frame


def test_tiny_frame_is_the_same_compiled_and_interpreted(tmp_path):
    out = tmp_path / "nojit.npz"
    env = dict(os.environ, NUMBA_DISABLE_JIT="1", PYTHONPATH=str(ROOT))
    proc = subprocess.run(
        [sys.executable, "-m", "tests.unit.test_sim_kernels", str(out)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    slow = dict(np.load(out))
    fast = _tiny_frame()
    # the frame exercises the people's kernel too: a walker covers part of it
    empty = _tiny_frame(people=False)
    assert np.sum(np.nan_to_num(empty["range"] - fast["range"]) > 0.05) > 5
    # the geometry is exact in both: the same rays hit the same surfaces at the same distance
    np.testing.assert_array_equal(np.isnan(fast["range"]), np.isnan(slow["range"]))
    ok = np.isfinite(fast["range"])
    np.testing.assert_array_equal(ok, np.isfinite(slow["range"]))
    np.testing.assert_allclose(fast["range"][ok], slow["range"][ok], rtol=1e-6, atol=1e-6)
    # shading: the same hashes and the same arithmetic. On x86-64 the two frames are
    # bit-identical (measured, fastmath on or off); fastmath's contraction into fused
    # multiply-adds (aarch64) rounds the last bits differently, which may flip a texture edge
    # in a rare pixel: two of the 1728 at the most
    rel = np.abs(fast["linear"] - slow["linear"]) / np.maximum(np.abs(slow["linear"]), 1e-3)
    assert np.sum(rel >= 1e-4) <= 2
    diff = np.abs(fast["image"].astype(int) - slow["image"].astype(int))
    assert np.sum(diff > 1) <= 2 and np.sum(diff > 0) <= 5


def test_hash_is_the_same_for_numpy_ints_python_ints_and_compiled():
    rng = np.random.default_rng(3)
    ijk = rng.integers(-(2**31), 2**31, size=(200, 3))
    hashes = [kern._hash3(int(i), int(j), int(k)) for i, j, k in ijk]
    # the interpreted kernel (what NUMBA_DISABLE_JIT runs), with numpy int32 / int64 arguments
    py = kern._hash3.py_func
    for (i, j, k), h in zip(ijk, hashes, strict=True):
        assert py(np.int32(i), np.int64(j), int(k)) == h
    assert all(0.0 <= h < 1.0 for h in hashes)
    assert len(set(hashes)) > 190


def test_object_keys_agree_with_python():
    rng = np.random.default_rng(4)
    counts = rng.integers(0, 6, size=2 * 3 * 4)
    start = np.zeros(counts.size + 1, np.int32)
    np.cumsum(counts, out=start[1:])
    objs = rng.integers(0, 2**31 - 1, size=int(start[-1]), dtype=np.int32)
    fast = kern._object_keys(start, objs, 2, 3, 4)
    slow = kern._object_keys.py_func(start, objs, 2, 3, 4)
    np.testing.assert_array_equal(fast, slow)
    ref = []
    for n in range(counts.size):
        h = 0
        for o in objs[start[n] : start[n + 1]]:
            h = (h * 1000003 + int(o) + 1) % (1 << 62)
        ref.append(h)
    np.testing.assert_array_equal(fast.reshape(-1), ref)


# --------------------------------------------------------------------------- edge mask
def _edges(rng: np.ndarray, img: np.ndarray, sat: float = 12.0) -> np.ndarray:
    h, w = rng.shape
    out = np.zeros(h * w, bool)
    traced = np.ones(h * w, bool)
    args = (rng.astype(np.float32).reshape(-1), img.astype(np.float32).reshape(-1), traced)
    kern._edge_mask(*args, w, h, 0.05, 1.0, sat, out)
    slow = np.zeros(h * w, bool)
    kern._edge_mask.py_func(*args, w, h, 0.05, 1.0, sat, slow)
    np.testing.assert_array_equal(out, slow)
    return out.reshape(h, w)


def test_edge_mask_marks_steps_not_grazing_surfaces_nor_saturated_texture():
    w = 24
    flat = np.full((6, w), 0.5)
    # a floor seen at a grazing angle: the range grows 9 % per pixel, smoothly: no edge
    ramp = np.tile(2.0 * 1.09 ** np.arange(w), (6, 1))
    assert not _edges(ramp, flat).any()
    # a silhouette: a near object in front of that floor: only the pixels either side
    step = ramp.copy()
    step[:, 10:] = ramp[:, 10:] * 2.0
    e = _edges(step, flat)
    assert e[:, 9:11].all() and e.sum() == 2 * 6
    # the sky behind a wall is an edge
    sky = np.full((6, w), 5.0)
    sky[:, 12:] = np.inf
    assert _edges(sky, flat)[:, 11:13].all() and _edges(sky, flat).sum() == 2 * 6
    # contrast: a lamp's louvres (both sides saturate) are not an edge, its border is
    lamp = np.full((6, w), 0.3)
    lamp[:, 6:] = np.where(np.arange(6, w) % 2 == 0, 20.0, 60.0)
    e = _edges(np.full((6, w), 3.0), lamp)
    assert e[:, 5:7].all() and e.sum() == 2 * 6
    # below saturation the same texture is
    assert _edges(np.full((6, w), 3.0), lamp / 60.0)[:, 8:].all()


# --------------------------------------------------------------------------- object hits
def _inside(row: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(N,) bool: points p (N, 3) inside the object ``row`` of the renderer's table."""
    q = p[:, :2] - row[1:3]
    zin = (p[:, 2] >= row[7]) & (p[:, 2] <= row[8])
    if row[0] == SHAPE_BOX:
        c, s = row[5], row[6]
        lx = c * q[:, 0] + s * q[:, 1]
        ly = -s * q[:, 0] + c * q[:, 1]
        return zin & (np.abs(lx) <= row[3]) & (np.abs(ly) <= row[4])
    return zin & (np.hypot(q[:, 0], q[:, 1]) <= row[3])


def test_object_hits_against_dense_sampling():
    rng = np.random.default_rng(5)
    step = 5e-4
    ts = np.arange(step, 6.0, step)
    checked = hits = 0
    for n in range(300):
        shape = SHAPE_BOX if n % 2 == 0 else SHAPE_CYLINDER
        yaw = rng.uniform(-np.pi, np.pi)
        z0 = rng.uniform(0.0, 1.0)
        row = np.array(
            [
                shape,
                rng.uniform(-0.3, 0.3),
                rng.uniform(-0.3, 0.3),
                rng.uniform(0.1, 0.6),
                rng.uniform(0.1, 0.6),
                np.cos(yaw),
                np.sin(yaw),
                z0,
                z0 + rng.uniform(0.2, 1.5),
                0.0,
            ]
        )
        objs = np.ascontiguousarray(row[None, :])
        # origins 1.5-3 m away, aimed near the object (some miss, some graze the caps)
        az = rng.uniform(-np.pi, np.pi)
        o = np.array([2.2 * np.cos(az), 2.2 * np.sin(az), rng.uniform(-1.0, 3.0)])
        target = np.array([row[1], row[2], 0.5 * (row[7] + row[8])]) + rng.normal(0, 0.4, 3)
        d = (target - o) / np.linalg.norm(target - o)
        t = kern._hit_obj(objs, 0, *o, *d)
        inside = _inside(row, o + ts[:, None] * d)
        checked += 1
        if inside.any():
            hits += 1
            t_ref = ts[np.argmax(inside)]
            assert t_ref - step - 1e-9 <= t <= t_ref + 1e-9, (n, t, t_ref)
        else:
            assert t < 0.0 or t > 6.0, (n, t)
    assert hits > 100 and checked - hits > 30  # both outcomes are exercised


# --------------------------------------------------------------------------- the ray caster
def _cell_fc(g, cab, b, r, c):
    """Floor and ceiling of cells (arrays) with the elevator's rules (the reference's own)."""
    f = g.floor[b, r, c].astype(np.float64)
    cl = g.ceil[b, r, c].astype(np.float64)
    k = g.kind[b, r, c]
    shaft = k == KIND_SHAFT
    f = np.where(shaft, cab[0], f)
    cl = np.where(shaft, cab[1], cl)
    closed = (k == KIND_ELEV_DOOR) & (b != int(cab[2]))
    f = np.where(closed, kern.BIG, f)
    cl = np.where(closed, -kern.BIG, cl)
    return f, cl


def _grid_hit_ref(g, cab, o: np.ndarray, d: np.ndarray, t_max: float = 60.0) -> float:
    """First distance where the ray (o, d) leaves the free space of the grid cells (inf: none).

    Every crossing of a cell border (x, y) and of a band border (z) splits the ray into pieces
    inside one cell of one band; in each the ray is free while floor <= z <= ceiling.
    """
    nb, ny, nx = g.floor.shape
    gx0, gy0 = g.origin
    cuts = [np.array([0.0, t_max])]
    for axis, g0, n in ((0, gx0, nx), (1, gy0, ny)):
        if abs(d[axis]) > 1e-12:
            k = np.arange(n + 1)
            cuts.append((g0 + k * CELL - o[axis]) / d[axis])
    if abs(d[2]) > 1e-12:
        cuts.append((g.band_z - o[2]) / d[2])
    ts = np.unique(np.concatenate(cuts))
    ts = ts[(ts >= 0.0) & (ts <= t_max)]
    ta, tb = ts[:-1], ts[1:]
    keep = tb - ta > 1e-12
    ta, tb = ta[keep], tb[keep]
    mid = o + 0.5 * (ta + tb)[:, None] * d
    c = np.floor((mid[:, 0] - gx0) / CELL).astype(int)
    r = np.floor((mid[:, 1] - gy0) / CELL).astype(int)
    b = np.searchsorted(g.band_z, mid[:, 2], side="right") - 1
    out = (c < 0) | (c >= nx) | (r < 0) | (r >= ny) | (b < 0) | (b >= nb)
    if out.any():  # the ray leaves the grid: nothing beyond
        first_out = int(np.argmax(out))
        ta, tb, c, r, b = (
            ta[:first_out],
            tb[:first_out],
            c[:first_out],
            r[:first_out],
            b[:first_out],
        )
    f, cl = _cell_fc(g, cab, b, r, c)
    za = o[2] + ta * d[2]
    zb = o[2] + tb * d[2]
    eps = 1e-9
    # blocked where the piece starts (a wall, a riser, a lintel, a slab across a band border)
    blocked = (za < f - eps) | (za > cl + eps)
    t_hit = np.where(blocked, ta, np.inf)
    # or inside the piece: the floor or the ceiling plane
    down = (zb < f - eps) & ~blocked
    up = (zb > cl + eps) & ~blocked
    with np.errstate(divide="ignore", invalid="ignore"):
        t_hit = np.where(down, (f - o[2]) / d[2], t_hit)
        t_hit = np.where(up, (cl - o[2]) / d[2], t_hit)
    return float(t_hit.min()) if t_hit.size else np.inf


def _obj_hit_ref(objs: np.ndarray, o: np.ndarray, d: np.ndarray) -> float:
    """Nearest intersection of the ray with any object: exact slabs and quadrics, all objects
    at once (no cell lists)."""
    q = o[:2] - objs[:, 1:3]
    box = objs[:, 0] == SHAPE_BOX
    c, s = objs[:, 5], objs[:, 6]
    lo = np.stack(
        [c * q[:, 0] + s * q[:, 1], -s * q[:, 0] + c * q[:, 1], np.full(len(objs), o[2])], 1
    )
    ld = np.stack([c * d[0] + s * d[1], -s * d[0] + c * d[1], np.full(len(objs), d[2])], 1)
    lo_b = np.stack([-objs[:, 3], -objs[:, 4], objs[:, 7]], 1)
    hi_b = np.stack([objs[:, 3], objs[:, 4], objs[:, 8]], 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (lo_b - lo) / ld
        t2 = (hi_b - lo) / ld
    par = np.abs(ld) < 1e-15
    outside = par & ((lo < lo_b) | (lo > hi_b))
    t1 = np.where(par, -np.inf, t1)
    t2 = np.where(par, np.inf, t2)
    tn = np.minimum(t1, t2).max(1)
    tf = np.maximum(t1, t2).min(1)
    ok = box & (tn <= tf) & (tn > 1e-6) & ~outside.any(1)
    best = np.where(ok, tn, np.inf)
    # vertical cylinders: the side, then the two caps
    rad = objs[:, 3]
    a2 = d[0] ** 2 + d[1] ** 2
    bq = q[:, 0] * d[0] + q[:, 1] * d[1]
    disc = bq * bq - a2 * (np.einsum("ij,ij->i", q, q) - rad**2)
    with np.errstate(invalid="ignore", divide="ignore"):
        ts = (-bq - np.sqrt(disc)) / a2
        zs = o[2] + ts * d[2]
        side = (~box) & (disc >= 0) & (ts > 1e-6) & (zs >= objs[:, 7]) & (zs <= objs[:, 8])
        best = np.where(side, np.minimum(best, ts), best)
        for zc in (objs[:, 7], objs[:, 8]):
            tc = (zc - o[2]) / d[2]
            p = q + tc[:, None] * d[:2]
            cap = (~box) & (tc > 1e-6) & (np.einsum("ij,ij->i", p, p) <= rad**2)
            best = np.where(cap, np.minimum(best, tc), best)
    return float(best.min()) if best.size else np.inf


def _kernel_rays(r: Renderer, d: np.ndarray, o: np.ndarray, R: np.ndarray, gp=None, time_s=0.0):
    """(range, linear exposure) of rays ``d`` (N, 3) (camera frame) from ``o``, straight from
    the render kernel (no optics, no camera response), with the people at ``time_s``."""
    n = d.shape[0]
    objs, dyn = r._frame_objects(o, time_s)
    rng_out = np.full(n, np.nan, np.float32)
    img = np.zeros(n, np.float32)
    if gp is None:
        from sim import textures

        gp = textures.global_params(r.building, r.visit, 1.0)
        gp[kern.G_PIX] = r._pix_ang
    r._cast(
        np.ascontiguousarray(d, dtype=np.float64),
        np.arange(n, dtype=np.int64),
        np.ascontiguousarray(R, dtype=np.float64),
        np.ascontiguousarray(o, dtype=np.float64),
        r.cabin_state(o),
        objs,
        gp,
        dyn,
        rng_out,
        img,
    )
    return rng_out, img


@pytest.fixture(scope="module")
def building():
    return generate_building(1)


def test_ray_caster_against_the_cell_walk_reference(building):
    from sim.session import default_calibration

    r = Renderer(building, default_calibration("omni", (40, 30)))
    rng = np.random.default_rng(6)
    spaces = [s for s in building.spaces if s.category in ("corridor", "room", "stairs")]
    n_rays = n_people = 0
    max_err = 0.0
    for k in range(12):
        sp = spaces[int(rng.integers(len(spaces)))]
        x0, y0, x1, y1 = sp.bbox
        o = np.array([rng.uniform(x0 + 0.3, x1 - 0.3), rng.uniform(y0 + 0.3, y1 - 0.3), 0.0])
        fz = building.floor_z_at(o)
        if not np.isfinite(fz):
            continue
        o[2] = fz + EYE_HEIGHT
        if any(_inside(row, o[None])[0] for row in r._objs):
            continue
        cab = r.cabin_state(o)
        d = rng.normal(size=(30, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        rng_out, _ = _kernel_rays(r, d, o, np.eye(3), time_s=1.7 * k)
        # every object of the frame, the people included (brute force: no cell lists, no bounds)
        objs = r._frame_objects(o, 1.7 * k)[0]
        n_people += (objs.shape[0] - r._objs.shape[0]) // PARTS
        for n in range(d.shape[0]):
            t_ref = min(_grid_hit_ref(building.grid, cab, o, d[n]), _obj_hit_ref(objs, o, d[n]))
            t = float(rng_out[n])
            if np.isinf(t_ref):
                assert np.isinf(t), (k, n, t)
            else:
                err = abs(t - t_ref)
                max_err = max(max_err, err)
                assert err < 1e-4 + 1e-5 * t_ref, (k, n, t, t_ref)
            n_rays += 1
    assert n_rays >= 200 and n_people > 0
    assert max_err < 1e-4


if __name__ == "__main__":
    # run by the test above under NUMBA_DISABLE_JIT=1: write the tiny frame to argv[1]
    _tiny_frame(sys.argv[1])


def test_people_hits_against_the_brute_force_reference(building):
    from sim.session import default_calibration

    r = Renderer(building, default_calibration("omni", (40, 30)))
    rng = np.random.default_rng(8)
    hits = n_rays = 0
    for k, p in enumerate(r.people.persons[:12]):
        x, y, _, _ = r.people.pose(p, 0.9 * k)
        az = rng.uniform(-np.pi, np.pi)
        o = np.array([x + 1.6 * np.cos(az), y + 1.6 * np.sin(az), p.z + EYE_HEIGHT])
        fz = building.floor_z_at(o)
        if not np.isfinite(fz) or abs(fz - p.z) > 0.05:
            continue
        if any(_inside(row, o[None])[0] for row in r._objs):
            continue
        aim = np.array([x, y, p.z + 1.0]) + rng.normal(0.0, [0.25, 0.25, 0.5], size=(25, 3))
        d = aim - o
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        rng_out, _ = _kernel_rays(r, d, o, np.eye(3), time_s=0.9 * k)
        objs = r._frame_objects(o, 0.9 * k)[0]
        people_rows = objs[r._objs.shape[0] :]
        cab = r.cabin_state(o)
        for n in range(d.shape[0]):
            t_static = min(
                _grid_hit_ref(building.grid, cab, o, d[n]), _obj_hit_ref(r._objs, o, d[n])
            )
            t_people = _obj_hit_ref(people_rows, o, d[n]) if len(people_rows) else np.inf
            t_ref = min(t_static, t_people)
            hits += t_people < t_static
            assert abs(float(rng_out[n]) - t_ref) < 1e-4 + 1e-5 * t_ref, (k, n)
            n_rays += 1
    assert n_rays >= 100 and hits >= 50

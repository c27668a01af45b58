"""``omnihelm eval real``: the panorama lookup, real frames turned about the mirror's axis, the
quick run through the command."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from pipeline.eval import real


def _direction(lon: float, lat: float) -> np.ndarray:
    """The unit direction of a longitude ``atan2(x, y)`` and latitude (z up), radians."""
    return np.array([math.sin(lon) * math.cos(lat), math.cos(lon) * math.cos(lat), math.sin(lat)])


# ---------------------------------------------------------------- the lookup
def test_lookup_at_pixel_centres_is_the_pixel_and_between_them_bilinear():
    H, W = 32, 64
    cols = np.tile(np.arange(W, dtype=np.uint8) * 3, (H, 1))
    rows = np.tile((np.arange(H, dtype=np.uint8) * 5)[:, None], (1, W))

    def at(u, v):  # continuous pixel coordinates (pixel j centred at j + 0.5)
        lon = (u / W - 0.5) * 2 * math.pi
        lat = (0.5 - v / H) * math.pi
        return _direction(lon, lat)

    assert real.equirect_lookup(cols, at(10.5, 7.5)) == 30
    assert real.equirect_lookup(rows, at(10.5, 7.5)) == 35
    assert real.equirect_lookup(cols, at(11.0, 7.5)) in (31, 32)  # halfway between 30 and 33
    assert real.equirect_lookup(rows, at(10.5, 8.25)) in (38, 39)  # a quarter from 35 to 40
    # any length, any shape; the panorama's centre is straight ahead (+y), lon grows with +x
    d = np.stack([at(32.5, 16.5) * 4.0, at(40.5, 16.5)]).reshape(1, 2, 3)
    np.testing.assert_array_equal(real.equirect_lookup(cols, d), [[96, 120]])
    np.testing.assert_allclose(at(32.0, 16.0), [0.0, 1.0, 0.0], atol=1e-12)
    # the longitude wraps: between the last column and the first
    assert real.equirect_lookup(cols, at(0.0, 7.5)) in (94, 95)  # (189 + 0) / 2
    # straight up and down: the top and bottom rows; no ray: 0
    assert real.equirect_lookup(rows, np.array([0.0, 0.0, 1.0])) == 0
    assert real.equirect_lookup(rows, np.array([0.0, 0.0, -1.0])) == rows[-1, 0]
    assert real.equirect_lookup(cols, np.array([np.nan, 0, 1])) == 0


@pytest.mark.parametrize(
    ("pano", "directions", "message"),
    [
        (np.zeros((8, 16), np.float32), np.zeros((1, 3)), "uint8"),
        (np.zeros((8, 16, 3), np.uint8), np.zeros((1, 3)), r"\(H, W\) uint8"),
        (np.zeros((8, 16), np.uint8), np.zeros((4, 2)), r"\(\.\.\., 3\)"),
    ],
)
def test_lookup_bad_input(pano, directions, message):
    with pytest.raises(ValueError, match=message):
        real.equirect_lookup(pano, directions)


def test_missing_annotation_is_one_clear_line(tmp_path):
    with pytest.raises(ValueError, match=r"zind_data\.json: not found"):
        real.load_rooms(tmp_path)
    (tmp_path / "panoramas" / "zind").mkdir(parents=True)
    (tmp_path / "panoramas" / "zind" / "zind_data.json").write_text('{"merger": 3}')
    with pytest.raises(ValueError, match="not a ZInD annotation"):
        real.load_rooms(tmp_path)


# ---------------------------------------------------------------- real frames
@pytest.fixture(scope="module")
def rooms(shared_data):
    return real.load_rooms(shared_data)


def test_a_static_room_holds_on_the_size_held_on_each_frame():
    """The static camera in sequence is judged on the size the wearer holds on each frame from
    the first layout given: two layouts 9 % apart, the second held from frame 4, do not hold,
    though each is 4.5 % off the median of the two given; the frames before the first layout do
    not count, a "no layout" held after it does."""
    a, b = (3.0, 4.0), (3.0, 4.36)
    held = [None, a, a, a, b, b, b, b, b, b]
    assert real._holds([a, b])[0]  # the layouts given alone pass
    ok, rel = real._held_holds(held, 1)
    assert not ok and rel == pytest.approx(1.0 - 4.0 / 4.36)  # a, off the median b
    assert real._held_holds([None, a, a, a, a, a, a, a, a, a], 1) == (True, 0.0)
    assert not real._held_holds([None, a, None, a, a, a, a, a, a, a], 1)[0]
    assert real._held_holds([None] * 10, None) == (False, None)


def test_the_rooms_and_their_units(rooms):
    zind = [r for r in rooms if r.name.startswith("pano_")]
    assert len(zind) == 17 and len({r.room for r in zind}) == 13
    assert {"bedroom", "closet", "bathroom"} <= {r.label for r in zind}
    for r in rooms:  # ZInD: one unit is the camera height, about 1.43 m here
        assert 1.2 < r.camera_height_m < 1.7 and r.ceiling_height_m > r.camera_height_m
        assert r.polygon.ndim == 2 and r.polygon.shape[1] == 2 and len(r.polygon) >= 4
    # LGT-Net's pair, after ZInD's, scaled to a 1.6 m camera: a 6-corner bathroom of 5.3 x 2.9 m
    # and an 8-corner hotel room (its file's camera at 2.8 of the annotator's units)
    lgt = {r.name: r for r in rooms[17:]}
    assert set(lgt) == {"demo_bathroom", "example_hotelroom"}
    bath, hotel = lgt["demo_bathroom"], lgt["example_hotelroom"]
    assert len(bath.polygon) == 6 and len(hotel.polygon) == 8
    assert np.ptp(bath.polygon, axis=0) == pytest.approx([5.27, 2.85], abs=0.01)
    assert bath.ceiling_height_m == pytest.approx(2.98, abs=0.01)
    assert hotel.ceiling_height_m == pytest.approx(1.6 * 4.88 / 2.8, abs=0.01)
    for r in lgt.values():
        assert r.camera_height_m == 1.6 and r.inside and r.visible is r.polygon
        assert _contains_origin(r.polygon) and r.image().shape == (512, 1024)


def _lgtnet_file(folder, points, camera=1.6, top=2.9, image=True):
    """An LGT-Net annotation of corners ``points`` ((x, z) on the horizon plane, their image
    columns from ``lon = atan2(x, -z)``) in ``folder/panoramas/lgtnet/room.json``."""
    root = folder / "panoramas" / "lgtnet"
    root.mkdir(parents=True, exist_ok=True)
    pts = [
        {"coords": [math.atan2(x, -z) / (2 * math.pi) + 0.5, 0.5], "xyz": [x, 0.0, z]}
        for x, z in points
    ]
    doc = {"cameraHeight": camera, "layoutHeight": top, "layoutPoints": {"points": pts}}
    (root / "room.json").write_text(json.dumps(doc))
    if image:
        import cv2

        cv2.imwrite(str(root / "room.png"), np.zeros((8, 16), np.uint8))
    return root / "room.json"


def test_an_lgtnet_folder_alone_is_read_in_metres_of_a_1_6_m_camera(tmp_path):
    square = [(2.0, -1.0), (2.0, 3.0), (-2.0, 3.0), (-2.0, -1.0)]
    _lgtnet_file(tmp_path, square, camera=3.2, top=5.0)
    (room,) = real.load_rooms(tmp_path)  # no ZInD folder: LGT-Net's alone
    assert room.name == room.label == "room" and room.camera_height_m == 1.6
    assert room.ceiling_height_m == pytest.approx(2.5)
    np.testing.assert_allclose(room.polygon, [[1, 0.5], [1, -1.5], [-1, -1.5], [-1, 0.5]])


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"image": False}, r"room\.json: no panorama beside it \(expected room\.png or \.jpg\)"),
        (
            {"camera": 3.0, "top": 2.9},
            r"room\.json: not an LGT-Net layout annotation .*cameraHeight",
        ),
        ({"mirrored": True}, r"room\.json: a corner's xyz is [0-9.]+ deg from its image column"),
        ({"garbled": True}, r"room\.json: not an LGT-Net layout annotation"),
    ],
)
def test_a_bad_lgtnet_file_is_one_line_naming_it(tmp_path, change, message):
    points = [(2.0, -1.0), (2.0, 3.0), (-2.0, 3.0), (-2.0, -1.0)]
    kwargs = {k: v for k, v in change.items() if k not in ("mirrored", "garbled")}
    path = _lgtnet_file(tmp_path, points, **kwargs)
    doc = json.loads(path.read_text())
    if change.get("mirrored"):  # the corners in another convention than their columns
        for p in doc["layoutPoints"]["points"]:
            p["xyz"][2] = -p["xyz"][2]
    if change.get("garbled"):
        doc["layoutPoints"] = 3
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=message):
        real.load_rooms(tmp_path)


def _area(p: np.ndarray) -> float:
    return 0.5 * abs(float(p[:, 0] @ np.roll(p[:, 1], 1) - p[:, 1] @ np.roll(p[:, 0], 1)))


def _contains_origin(p: np.ndarray) -> bool:
    """Ray casting along +x from the origin."""
    x0, y0 = p[:, 0], p[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    crosses = (y0 > 0) != (y1 > 0)
    x_at = x0 + (0 - y0) * (x1 - x0) / np.where(y1 == y0, 1.0, y1 - y0)
    return bool(np.sum(crosses & (x_at > 0)) % 2)


def test_the_visible_layouts(rooms):
    """ZInD's visible layout, where it gives one: around the camera, in the units and frame of
    the partial room's polygon (equal to it in a room of one partial room), the open plan's
    (the living / dining room) several times larger than its annotated part."""
    seen = {r.name: r for r in rooms if r.visible is not None and r.name.startswith("pano_")}
    assert len(seen) == 12 and all(r.inside for r in seen.values() if r.name != "pano_3")
    for r in seen.values():
        assert _contains_origin(r.visible), r.name
        assert _corner_edge_strength(r, r.visible) > _corner_edge_strength(
            r, r.visible * np.array([-1.0, 1.0])
        ), r.name
    for name in ("pano_7", "pano_8", "pano_3"):
        assert _area(seen[name].visible) > 3 * _area(seen[name].polygon)
    for name in ("pano_14", "pano_24", "pano_27", "pano_29"):
        assert _area(seen[name].visible) == pytest.approx(_area(seen[name].polygon), rel=0.05)


def _corner_edge_strength(room, polygon) -> float:
    """Mean horizontal gradient of the panorama at the columns of the polygon's corners,
    between their floor and ceiling rows (a room's corner is a vertical edge)."""
    import cv2

    im = cv2.GaussianBlur(room.image().astype(np.float32), (5, 5), 1.0)
    gx = np.abs(cv2.Sobel(im, cv2.CV_32F, 1, 0))
    H, W = im.shape
    total = 0.0
    for x, y in polygon:
        u = (math.atan2(x, y) / (2 * math.pi) + 0.5) * W
        d = math.hypot(x, y)
        top = math.atan2(room.ceiling_height_m - room.camera_height_m, d)
        bottom = math.atan2(-room.camera_height_m, d)
        v0, v1 = (int((0.5 - lat / math.pi) * H) for lat in (top, bottom))
        cols = np.arange(int(u) - 2, int(u) + 3) % W
        total += float(gx[v0:v1, cols].max(axis=1).mean())
    return total / len(polygon)


def test_the_floor_polygons_corners_stand_on_the_panoramas_vertical_edges(rooms):
    """The human polygon in the panorama's frame: its corners at the room's corners (vertical
    edges) in every panorama; its mirror image (ZInD's x as stored) puts them between."""
    for r in rooms:
        mirrored = r.polygon * np.array([-1.0, 1.0])
        assert _corner_edge_strength(r, r.polygon) > _corner_edge_strength(r, mirrored), r.name
    assert {r.name for r in rooms if not r.inside} == {
        "pano_3",
        "pano_9",
        "pano_13",
        "pano_20",
        "pano_23",
        "pano_32",
    }


def _band(lo_deg: float, hi_deg: float) -> np.ndarray:
    """Bearings (camera frame) seeing every azimuth between two elevations (z up)."""
    el, az = np.meshgrid(
        np.radians(np.linspace(lo_deg, hi_deg, 60)), np.radians(np.arange(0.0, 360.0, 0.5))
    )
    return np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1)


def test_boundaries_in_view_follow_the_band_of_elevations_the_calibration_sees():
    # a 4 m square about the camera, 1.5 m above the floor, the ceiling 1 m above it: the floor
    # boundary at -36.9 deg (wall middles) to -27.9 deg (corners), the ceiling's 26.6..19.5 deg
    room = real.RealRoom(
        "pano_0", "r", "bedroom", None,
        np.array([[2.0, 2.0], [-2.0, 2.0], [-2.0, -2.0], [2.0, -2.0]]), 1.5, 2.5,
    )  # fmt: skip
    eye = np.eye(3)
    assert real.boundaries_in_view(room, _band(-40, 30), eye) == (1.0, 1.0)
    assert real.boundaries_in_view(room, _band(-20, 10), eye) == (0.0, 0.0)
    # down to -30 deg: the floor boundary only where the wall is beyond 1.5 / tan 30 = 2.60 m
    # (39.7..45 deg from each wall's middle), the ceiling's up to 20 deg beyond 2.75 m (43.3..)
    floor, ceiling = real.boundaries_in_view(room, _band(-30, 20), eye)
    assert floor == pytest.approx(1.0 - math.degrees(math.acos(2.0 / 2.598)) / 45.0, abs=0.05)
    assert ceiling == pytest.approx(1.0 - math.degrees(math.acos(2.0 / 2.747)) / 45.0, abs=0.05)
    # the camera upside down (z down): its band -40..20 deg is -20..40 deg of the room's
    flip = np.diag([1.0, -1.0, -1.0])
    assert real.boundaries_in_view(room, _band(-40, 20), eye)[0] == 1.0
    assert real.boundaries_in_view(room, _band(-40, 20), flip) == (0.0, 1.0)
    assert real.boundaries_in_view(room, _band(-30, 20)[:0], eye) == (None, None)


def test_confidence_calibration_counts_the_confident_layouts_inside_their_room():
    rows = [
        {"iou": 0.9, "confidence": 0.8, "reason": "", "inside": True},
        {"iou": 0.5, "confidence": 0.75, "reason": "", "inside": True},
        {"iou": 0.1, "confidence": 0.9, "reason": "", "inside": False},  # another room's
        {"iou": 0.0, "confidence": 0.2, "reason": "confidence below 0.3", "inside": True},
        {"iou": 0.2, "confidence": 0.4, "reason": "", "inside": True},
    ]
    out = real.confidence_calibration(rows)
    assert out == {"layouts": 3, "confident": 2, "confident_iou_share": 0.5, "reached": False}
    assert real.confidence_calibration(rows[:1])["reached"]
    assert real.confidence_calibration([])["confident_iou_share"] is None


def test_a_real_frame_turned_by_1_to_359_degrees_keeps_its_lis(rooms, shared_data):
    """The LIS of a real room turned about the mirror's axis stays far closer to the unturned
    frame than any other room's frame is, at every turn (the vertical-edge reference jumped by
    ~40 degrees after 9 and gave 5x the distance)."""
    from pipeline.lines import BearingTable
    from pipeline.lis import distance
    from pipeline.place import PlaceConfig

    view = real.calibrations(shared_data, ("helmet-640",))[0]
    table = BearingTable.from_calibration(view.calibration)
    describer = PlaceConfig().describer(table)
    by_name = {r.name: r for r in rooms}
    room, others = by_name["pano_24"], [by_name[n] for n in ("pano_3", "pano_29", "pano_32")]
    pano = room.image()

    def lis(pano_image, turn=0.0):
        return describer.describe(real.render(pano_image, table.bearings, view.rotation(0, turn)))

    d0 = lis(pano)
    between = min(distance(d0, lis(o.image())) for o in others)
    turns = (1, 9, 11, 44, 46, 89, 91, 135, 179, 181, 226, 271, 314, 359)
    dist = [distance(d0, lis(pano, t)) for t in turns]
    assert max(dist) < 0.6 * between, dict(zip(turns, np.round(dist, 1), strict=True))


def test_quick_run_through_the_command(shared_data, capsys, tmp_path):
    from device.cli import main

    assert main(["eval", "real", "--quick", "--json", "--data", str(shared_data)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert len(doc["rooms"]) == 3 and len({r["room"] for r in doc["rooms"]}) == 3
    assert set(doc["views"]) == {"helmet-640", "helmet-1280", "mei-1230"}
    assert doc["simulator"] is None and doc["noise_grey"] == 0
    for v in doc["views"].values():
        rot = v["rotation"]
        for name in ("lis", "gist", "omnigist"):
            assert 0 < rot[name]["ratio"] < 2 and len(rot[name]["curve"]) == 5
        assert rot["lis"]["ratio"] < min(rot["gist"]["ratio"], rot["omnigist"]["ratio"])
        for mode in ("estimated", "given"):
            lay = v["layout"][mode]
            assert 0 <= lay["mean_iou"] <= 1 and len(lay["rooms"]) == 3
            assert all(0 <= x["iou"] <= 1 for x in lay["rooms"])
            assert all(x["confidence"] is None or 0 <= x["confidence"] <= 1 for x in lay["rooms"])
            assert lay["inside"] == sum(x["inside"] for x in lay["rooms"])
            seen = [x["iou_visible"] for x in lay["rooms"] if x["iou_visible"] is not None]
            assert lay["visible"] == len(seen) and all(0 <= x <= 1 for x in seen)
            assert lay["visible"] == 0 or lay["mean_iou_visible"] == pytest.approx(np.mean(seen))
            assert set(lay["confidence"]) >= {"confident", "confident_iou_share", "reached"}
            for x in lay["rooms"]:
                assert all(
                    x[k] is None or 0 <= x[k] <= 1 for k in ("floor_in_view", "ceiling_in_view")
                )
                assert len(x["lines"]) == 4 and x["lines"][1] > 0  # a room has vertical lines
                assert 0 <= x["vertical_error_deg"] < 5  # the real vertical, the head level
                # a known ceiling is a measured height; estimated, a layout says which it is
                if x["reason"] == "":
                    assert x["height_measured"] == 1.0 or (
                        mode == "estimated" and x["height_measured"] == 0.0
                    )
    # the real mirror's camera hides the floor below -20 deg (the helmet's: below -41 deg): it
    # sees no room's wall-floor boundary more than the helmet does
    rows = [doc["views"][n]["layout"]["given"]["rooms"] for n in ("helmet-640", "mei-1230")]
    for h, m in zip(*rows, strict=True):
        assert h["pano"] == m["pano"] and (m["floor_in_view"] or 0) <= (h["floor_in_view"] or 0)
    names = set(doc["views"])
    pairs = {(a["train"], a["test"]) for a in doc["place_agreement"]}
    assert pairs == {(a, b) for a in names for b in names if a != b}
    for row in doc["place_agreement"]:
        assert 0 <= row["lis"]["label_agreement"] <= 1 and 0 <= row["lis"]["same_room"] <= 1
    # the static camera: through the helmet only in the quick form, ten frames per room
    assert doc["views"]["mei-1230"]["stability"] is None
    st = doc["views"]["helmet-640"]["stability"]
    assert len(st["rooms"]) == 3 and all(len(r["per_frame_m"]) == 10 for r in st["rooms"])
    # as the daemon runs it (the odometry's pose to the layout): the place's window is fused and
    # a refined layout given on a frame whose place did not change (without the pose, one layout
    # per room held trivially), so the target is judged on the sequence
    assert any(r["sequence_refined"] > 0 for r in st["rooms"]) and st["judged_on"] == "sequence"
    assert all(len(r["sequence_m"]) == 10 and r["sequence_given"] >= 1 for r in st["rooms"])
    t = st["target"]
    assert 0 <= t["holding"] <= t["rooms"] <= 3 and t["reached"] == (t["holding"] == t["rooms"] > 0)
    # the same rooms at two sizes: the lines match with no bias
    two = doc["two_sizes"]
    assert two["pair"] == ["helmet-640", "helmet-1280"]
    assert two["lines"]["matched"] > 0.3 * two["lines"]["lines"][0]
    assert two["lines"]["arc_ratio_median"] == pytest.approx(1.0, abs=0.05)
    for mode in ("estimated", "given"):
        lay = two["layout"][mode]
        assert len(lay["per_room"]) == 3 and 0 <= lay["within"] <= lay["rooms"] <= 3
    assert len(two["place"]["labels"]["helmet-1280"]) == 3
    # the ring: its quick form (two variants of each real mirror at half size, two photographs)
    ring = doc["mirror_ring"]
    assert len(ring["mirrors"]) == 4 and all(m["found"] for m in ring["mirrors"])
    assert ring["centre_error_max_pct"] < 2.0 and ring["centre_target"]["reached"]
    assert all(p["refused"] for p in ring["photographs"]) and len(ring["photographs"]) == 2
    assert ring["margin"] >= 1.5 and ring["margin_target"]["reached"]
    text = real.format_tables(doc)
    assert "Rotation ratio" in text and "mei-1230" in text and "not run (--quick)" in text
    assert "taken inside their room" in text
    for table in ("Static camera", "The same scene at two sizes", "Mirror ring"):
        assert table in text
    assert "eval place --cameras" in text


def test_static_frames_are_the_render_with_their_own_noise():
    base = np.full((60, 80), 100, np.uint8)
    frames = real.static_frames(base, 4, noise=2.0, seed=3)
    assert len(frames) == 4 and all(f.dtype == np.uint8 and f.shape == base.shape for f in frames)
    for f in frames:
        assert abs(f.astype(float).mean() - 100) < 0.2 and 1.8 < f.astype(float).std() < 2.2
    assert not np.array_equal(frames[0], frames[1])
    again = real.static_frames(base, 4, noise=2.0, seed=3)
    assert all(np.array_equal(a, b) for a, b in zip(frames, again, strict=True))


def test_sensor_noise_is_a_draw_of_sigma_rounded_and_clipped():
    base = np.tile(np.array([0, 100, 255], np.uint8), (200, 100))
    assert real.sensor_noise(base, 0.0, np.random.default_rng(1)) is base
    noisy = real.sensor_noise(base, 4.0, np.random.default_rng(1)).astype(float)
    mid = noisy[:, 1::3]
    assert abs(mid.mean() - 100) < 0.2 and 3.8 < mid.std() < 4.2
    assert noisy.min() == 0 and noisy.max() == 255 and np.all(noisy == np.rint(noisy))
    assert noisy[:, 0::3].mean() > 1  # clipped above 0: its mean rises
    again = real.sensor_noise(base, 4.0, np.random.default_rng(1))
    assert np.array_equal(noisy, again)


@pytest.mark.parametrize(
    ("flag", "value", "message"),
    [
        ("--noise", -1.0, "sensor noise: expected >= 0 grey levels"),
        ("--noise", float("nan"), "sensor noise: expected >= 0 grey levels"),
        ("--noise", float("inf"), "sensor noise: expected >= 0 grey levels"),
        ("--yaw-blur", -2.0, "yaw blur: expected 0..90 degrees"),
        ("--yaw-blur", 120.0, "yaw blur: expected 0..90 degrees"),
        ("--yaw-blur", float("nan"), "yaw blur: expected 0..90 degrees"),
    ],
)
def test_a_bad_noise_or_blur_is_one_line(flag, value, message, shared_data, capsys):
    from device.cli import main

    field = {"--noise": "noise", "--yaw-blur": "yaw_blur_deg"}[flag]
    with pytest.raises(ValueError, match=message):
        real.RealEvalConfig(shared_data, **{field: value})
    assert main(["eval", "real", "--quick", flag, str(value), "--data", str(shared_data)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


def test_yaw_blur_is_a_box_along_the_longitude_that_wraps():
    pano = np.zeros((4, 360), np.uint8)
    pano[:, 0] = 180  # one bright column at the seam
    assert real.yaw_blurred(pano, 0.0) is pano
    out = real.yaw_blurred(pano, 9.0).astype(float)  # 9 columns of a 360-column panorama
    lit = np.flatnonzero(out[0])
    # 10 samples 1 column apart over -4.5..4.5, the ends between two columns
    assert set(lit) == {*range(355, 360), *range(6)}  # wrapped round the seam
    assert out[0, 0] == 18 and out[0, 5] == out[0, 355] == 9
    assert out[0].sum() == 180  # its light spread, not lost
    assert np.array_equal(out[0], np.roll(out[0, ::-1], 1))  # symmetric about the column


def test_yaw_blur_is_the_mean_of_the_frames_over_the_turn(rooms, shared_data):
    """Rendering the blurred panorama is the mean of sharp frames across the yaw (the upright
    helmet: a yaw is a turn about the mirror's axis)."""
    from pipeline.lines import BearingTable

    view = real.calibrations(shared_data, ("helmet-640",))[0]
    table = BearingTable.from_calibration(view.calibration)
    pano = rooms[5].image()
    blur = 2.0
    turns = np.linspace(-blur / 2, blur / 2, 21)
    mean = np.mean([real.render(pano, table.bearings, view.rotation(turn_deg=t)) for t in turns], 0)
    blurred = real.render(real.yaw_blurred(pano, blur), table.bearings, view.rotation())
    sharp = real.render(pano, table.bearings, view.rotation())
    ok = table.valid
    err = np.abs(blurred.astype(float) - mean)[ok]
    assert np.median(err) <= 0.5 and np.percentile(err, 99) <= 3
    assert np.abs(sharp.astype(float) - mean)[ok].mean() > 3 * err.mean()  # the blur is seen


@pytest.mark.xfail(
    strict=True,
    reason="not reached (issue 17 items 2 and 5; all 17 panoramas, the lines' seed 1): with the "
    "1280x1024 frame analysed at the working pixel angle (reduced by 2; 1771 lines against "
    "1690) the same label for 10 of 17 (16 of 17 with [place.lis] binning = 'soft'), the "
    "layout within 5 % in 7 of 13 rooms laid out (ceiling estimated; median 2.9 %; given: 8 of "
    "13, 2.9 %); one size against itself with "
    "another RANSAC seed is not within 5 % everywhere either (640x480: 8-9 of 14-16 rooms, the "
    "same label 71-82 %; "
    "python -m tools.two_sizes_noise): the layout's and the 1-NN's sensitivity to the lines is "
    "left, not the size; the long lines hold (1.4 %, median)",
)
def test_a_real_room_through_two_calibrations_same_label_and_layout(rooms, shared_data):
    """Issue 17's Done-when: every real room through the helmet's calibration at 640x480 and at
    1280x1024 (the same mirror) gets the same place label (a LIS model of the other rooms at each
    size) and a layout (ceiling estimated) within 5 % (width and length), at both sizes or at
    neither."""
    two = real.two_sizes(shared_data, rooms)
    labels = two["place"]["labels"]
    rels = {r["pano"]: r["rel"] for r in two["layout"]["estimated"]["per_room"]}
    laid = {r["pano"] for r in two["layout"]["estimated"]["per_room"]
            if r["reference_m"] is not None or r["other_m"] is not None}  # fmt: skip
    assert labels["helmet-640"] == labels["helmet-1280"], labels
    off = {n: rels[n] for n in laid if rels[n] is None or rels[n] > 0.05}
    assert not off, off


def test_one_view_against_itself_with_another_seed(rooms, shared_data):
    """The two-size figures' own noise (``tools.two_sizes_noise``): one view twice, the lines'
    RANSAC seeded differently, keyed by the seeds; one seed twice is refused."""
    few = rooms[:5]
    two = real.two_sizes(shared_data, few, ("helmet-640", "helmet-640"), (1, 2))
    keys = ["helmet-640 seed 1", "helmet-640 seed 2"]
    assert two["pair"] == keys and sorted(two["place"]["labels"]) == keys
    assert [r["pano"] for r in two["layout"]["estimated"]["per_room"]] == [r.name for r in few]
    assert all(len(two["place"]["labels"][k]) == len(few) for k in keys)
    with pytest.raises(ValueError, match="needs two seeds"):
        real.two_sizes(shared_data, few, ("helmet-640", "helmet-640"), (3, 3))


def test_missing_data_folder_is_exit_2(tmp_path, capsys):
    from device.cli import main

    assert main(["eval", "real", "--quick", "--data", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "expected the shared data folder" in err[0]


# ---------------------------------------------------------------- one model, several cameras
def test_a_model_through_one_calibration_classifies_another_cameras_frames(rooms, shared_data):
    """A LIS model of real rooms made through the helmet's camera (640x480) classifies the same
    rooms seen through another mirror (the real Mei one, 1230x1000) by the place stage itself:
    accepted (its field of view covers the model's band), each room its own label, and each
    room's frame through the other camera nearer to its own than to any other room's."""
    from pipeline.lines import BearingTable
    from pipeline.lis import LisConfig, distance, field_of_view
    from pipeline.place import PlaceConfig, PlaceModel, PlaceRecognizer

    helmet, mei = real.calibrations(shared_data, ("helmet-640", "mei-1230"))
    t_helmet = BearingTable.from_calibration(helmet.calibration)
    t_mei = BearingTable.from_calibration(mei.calibration)
    f_helmet, f_mei = field_of_view(t_helmet), field_of_view(t_mei)
    band = (max(f_helmet[0], f_mei[0]), min(f_helmet[1], f_mei[1]))
    place = PlaceConfig(lis=LisConfig(elevation_deg=band))
    by_name = {r.name: r for r in rooms}
    picked = [by_name[n] for n in ("pano_24", "pano_3", "pano_29", "pano_32")]
    panos = [r.image() for r in picked]
    train = place.describer(t_helmet)
    values = [train.describe(real.render(p, t_helmet.bearings, helmet.rotation())) for p in panos]
    labels = [f"{r.label}-{r.room}" for r in picked]
    model = PlaceModel.from_describer(
        train, np.stack([v.values for v in values]), labels, helmet.calibration
    )
    assert model.fingerprint != t_mei.fingerprint  # another calibration, accepted
    recognizer = PlaceRecognizer(model, t_mei, place)
    other = place.describer(t_mei)
    for k, p in enumerate(panos):
        image = real.render(p, t_mei.bearings, mei.rotation())
        assert recognizer.update(image).label == labels[k]
        d = other.describe(image)
        own = distance(d, values[k])
        assert all(own < distance(d, values[j]) for j in range(len(panos)) if j != k)


def test_a_real_room_is_nearer_itself_through_the_tilted_head_and_another_mirror(
    rooms, shared_data
):
    """The two rooms whose rotation reference moved between calibrations (pano_31 through the
    head tilted 10 degrees, described about the IMU's vertical; pano_32 through Mei's mirror
    against the helmet's at 1280x1024), with the pair of different rooms that is nearest
    (pano_15, pano_25): each room's frame through one calibration is nearer its own frame
    through the other than any two different rooms are."""
    from pipeline.lis import distance

    views = real.calibrations(shared_data)
    place = real.shared_place(views)
    by_name = {r.name: r for r in rooms}
    picked = [by_name[n] for n in ("pano_31", "pano_32", "pano_15", "pano_25")]
    panos = [r.image() for r in picked]
    tilted = next(v for v in views if v.name == "helmet-tilt10")
    assert math.degrees(math.acos(tilted.down()[2])) == pytest.approx(10.0)  # the known tilt
    values = {}
    for view in views:
        table, describers = real._describers(view, place, ("lis",))
        f = describers["lis"][0]
        values[view.name] = [
            f(real.render(p, table.bearings, view.rotation()), view.down()) for p in panos
        ]
    for a, b in (("helmet-640", "helmet-tilt10"), ("helmet-1280", "mei-1230")):
        D = np.array([[distance(x, y) for y in values[b]] for x in values[a]])
        other = ~np.eye(len(picked), dtype=bool)
        assert np.diag(D).max() < D[other].min(), (a, b, D.round(1))

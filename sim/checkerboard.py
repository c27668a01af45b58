"""A printed checkerboard held in front of the helmet's camera, rendered through any calibration.

The truth of ``omnihelm calib camera``: :class:`Board` (``cols x rows`` inner corners, squares
of ``square`` m, a white margin), :func:`held_poses` (the poses a person holding it takes: 0.3-1.5
m away, tilted up to ~50 degrees, at azimuths all round the mirror, the whole board on the mirror
ring) and :class:`BoardRenderer`, which draws it through a :class:`hal.calibration.Calibration`
(omni, pinhole or ocam; its camera model lifts every pixel) and returns the image with the true
corners (pixels, the same model's projection) and pose.

The image, in the order a camera makes it: per pixel the board's reflectance where the pixel's
ray meets it, else a smooth background of the room (a function of the bearing); pixels where
the shading changes (a square's edge, the board's border) are supersampled (``supersample`` x
``supersample`` sub-pixel rays, lifted exactly); outside the ring the dark camera housing, inside
``r_min`` the camera's reflection (a dark disc with lens rings), so that
:func:`hal.mirror_ring.estimate_mirror_ring` finds the ring on it; then a Gaussian blur, the
vignetting, the camera's tone curve (:func:`sim.render.tone_curve`), Gaussian noise and rounding
to ``uint8``. Corners are at pixel centres' convention (``(0, 0)`` the centre of the top-left
pixel), as OpenCV's detector reports them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from sim.render import tone_curve

#: reflectance (linear exposure) of the board's white paper and black ink
WHITE = 1.0
BLACK = 0.06
#: the room behind the board: mean exposure and the amplitude of its variation
BACKGROUND = 0.35
BACKGROUND_VAR = 0.5
#: the housing outside the mirror and the camera's reflection, gray levels
HOUSING_GRAY = 30.0
DISC_GRAY = 22.0
#: brightness lost from the inner ring to the rim (the mirror's vignetting)
VIGNETTE = 0.25
#: corners kept this many pixels inside the ring's rims (a detector needs a window round them)
RING_MARGIN_PX = 6.0


@dataclass(frozen=True)
class Board:
    """A checkerboard: ``cols x rows`` inner corners (OpenCV's pattern size), squares of
    ``square`` metres, a white margin of ``margin`` squares round the ``(cols + 1) x (rows + 1)``
    squares. The board frame: x along a row of corners, y along a column, z into the board
    (away from the camera that sees its printed side); corner ``(i, j)`` at ``(i S, j S, 0)``."""

    cols: int
    rows: int
    square: float
    margin: float = 0.6

    def __post_init__(self) -> None:
        if not (self.cols >= 2 and self.rows >= 2):
            raise ValueError(f"board: expected at least 2x2 inner corners, got {self}")
        if not (self.square > 0 and math.isfinite(self.square)):
            raise ValueError(f"board: expected a square side > 0 m, got {self.square}")

    def corners(self) -> np.ndarray:
        """(cols * rows, 3) float64 m: the inner corners, row by row (x fastest), z = 0."""
        j, i = np.mgrid[0 : self.rows, 0 : self.cols]
        pts = np.stack([i.ravel(), j.ravel(), np.zeros(i.size)], axis=1)
        return pts * self.square

    def extent(self) -> tuple[float, float, float, float]:
        """``(x0, y0, x1, y1)`` m: the paper's edges in the board frame."""
        s, m = self.square, self.margin
        return (-s * (1 + m), -s * (1 + m), s * (self.cols + m), s * (self.rows + m))

    def outline(self) -> np.ndarray:
        """(4, 3) float64 m: the paper's corners."""
        x0, y0, x1, y1 = self.extent()
        return np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]], dtype=np.float64)

    def centre(self) -> np.ndarray:
        """(3,) float64 m: the middle of the inner corners."""
        return np.array([(self.cols - 1) / 2, (self.rows - 1) / 2, 0.0]) * self.square

    def reflectance(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Linear reflectance at board coordinates ``(x, y)`` m; NaN off the paper."""
        s = self.square
        x0, y0, x1, y1 = self.extent()
        on = (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
        ix = np.floor(x / s)
        iy = np.floor(y / s)
        inner = (ix >= -1) & (ix <= self.cols - 1) & (iy >= -1) & (iy <= self.rows - 1)
        black = inner & ((ix + iy) % 2 == 0)
        out = np.where(black, BLACK, WHITE)
        return np.where(on, out, np.nan)


@dataclass
class BoardView:
    """One rendered board.

    Attributes
    ----------
    image : (H, W) uint8
    corners : (cols * rows, 2) float64
        True pixels of the inner corners (the calibration's projection), :meth:`Board.corners`
        order.
    R, t : (3, 3), (3,) float64
        The board's pose: ``p_cam = R p_board + t`` (m).
    """

    image: np.ndarray
    corners: np.ndarray
    R: np.ndarray
    t: np.ndarray


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation by ``angle`` rad about the unit ``axis`` (Rodrigues)."""
    R, _ = cv2.Rodrigues(np.asarray(axis, dtype=np.float64).reshape(3, 1) * float(angle))
    return R


def _ring(calibration) -> tuple[float, float, float, float]:
    """``(cx, cy, r_min, r_max)``: the mirror ring, or the image's inscribed circle."""
    if calibration.mirror is not None:
        (cx, cy), (r0, r1) = calibration.mirror.center, calibration.mirror.radius
        return cx, cy, r0, r1
    w, h = calibration.size
    return (w - 1) / 2, (h - 1) / 2, 0.0, min(w, h) / 2


def held_poses(
    board: Board,
    calibration,
    n: int,
    rng: np.random.Generator,
    *,
    distance: tuple[float, float] = (0.3, 1.5),
    max_tilt_deg: float = 50.0,
    tries: int = 400,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` poses ``(R, t)`` of ``board`` as a person holds it in view of ``calibration``.

    The board's centre on the bearing of a pixel of the ring (azimuths spread evenly round
    the mirror with jitter, radii across the ring), ``distance`` m away (uniform), facing the
    camera tilted by up to ``max_tilt_deg`` about a random axis and turned in its plane at
    random; a pose is kept when every corner projects onto the ring ``RING_MARGIN_PX`` inside
    its rims and the whole paper is in the image.

    Raises
    ------
    ValueError
        No pose fits after ``tries`` attempts for one of them (the board too large for the
        ring at these distances).
    """
    model = calibration.camera_model()
    cx, cy, r0, r1 = _ring(calibration)
    corners = board.corners()
    outline = board.outline()
    poses: list[tuple[np.ndarray, np.ndarray]] = []
    for k in range(n):
        for _ in range(tries):
            az = 2 * math.pi * (k + rng.uniform(-0.35, 0.35)) / max(n, 1)
            rho = r0 + (r1 - r0) * rng.uniform(0.3, 0.75)
            px = np.array([[cx + rho * math.cos(az), cy + rho * math.sin(az)]])
            d = model.lift(px)[0]
            if not np.all(np.isfinite(d)):
                continue
            dist = rng.uniform(*distance)
            # board z (into the board) along the ray, tilted about an axis across it
            axis = np.cross(d, rng.normal(size=3))
            axis /= np.linalg.norm(axis)
            tilt = math.radians(max_tilt_deg) * math.sqrt(rng.uniform())
            zb = _rotation(axis, tilt) @ d
            xb = np.cross(rng.normal(size=3), zb)
            xb /= np.linalg.norm(xb)
            yb = np.cross(zb, xb)
            R = np.stack([xb, yb, zb], axis=1)
            t = dist * d - R @ board.centre()
            pc = corners @ R.T + t
            pix, ok = model.project(pc)
            if not ok.all():
                continue
            rr = np.hypot(pix[:, 0] - cx, pix[:, 1] - cy)
            if rr.min() < r0 + RING_MARGIN_PX or rr.max() > r1 - RING_MARGIN_PX:
                continue
            _, ok_out = model.project(outline @ R.T + t)
            if not ok_out.all():
                continue
            poses.append((R, t))
            break
        else:
            raise ValueError(
                f"checkerboard: no pose of a {board.cols}x{board.rows} board of "
                f"{board.square} m squares fits on the mirror ring at {distance} m"
            )
    return poses


class BoardRenderer:
    """Draws :class:`Board` views through ``calibration`` (a :class:`hal.calibration.Calibration`).

    Parameters
    ----------
    calibration
        Any calibration; its mirror ring (if any) frames the image.
    board
        The board drawn.
    supersample
        Sub-pixel rays per side on the pixels where the shading changes (4: 16 rays).

    Raises
    ------
    ValueError
        The calibration gives no pixel with a ray.
    """

    def __init__(self, calibration, board: Board, *, supersample: int = 4) -> None:
        self.calibration = calibration
        self.board = board
        self.model = calibration.camera_model()
        self.supersample = int(supersample)
        w, h = calibration.size
        self.size = (w, h)
        bearings = self.model.lift_grid().reshape(-1, 3)
        cx, cy, r0, r1 = _ring(calibration)
        vv, uu = np.mgrid[0:h, 0:w].astype(np.float64)
        rr = np.hypot(uu - cx, vv - cy)
        self._scene = (np.all(np.isfinite(bearings), axis=1) & (rr.ravel() <= r1)) & (
            rr.ravel() >= r0
        )
        if not self._scene.any():
            raise ValueError("checkerboard: the calibration gives no pixel with a ray")
        self._idx = np.flatnonzero(self._scene)
        self._bear = np.ascontiguousarray(bearings[self._idx])
        # the room: smooth variation over the sphere (a few random waves of the bearing)
        wave_rng = np.random.default_rng(2017)
        self._waves = wave_rng.normal(size=(6, 3)) * np.array(
            [[2.0], [3.0], [5.0], [8.0], [13.0], [21.0]]
        )
        self._phases = wave_rng.uniform(0, 2 * math.pi, size=6)
        self._amps = np.array([1.0, 0.8, 0.6, 0.5, 0.35, 0.25])
        self._bg = self._background(self._bear)
        rho = np.clip((rr - r0) / max(r1 - r0, 1e-9), 0.0, 1.0).ravel()
        self._vig = 1.0 - VIGNETTE * rho**2
        # housing outside the ring (dark, smoothly uneven) and the camera's reflection inside
        field = wave_rng.standard_normal((max(h // 64, 3), max(w // 64, 3))).astype(np.float32)
        field = cv2.resize(field, (w, h), interpolation=cv2.INTER_CUBIC).ravel()
        fixed = HOUSING_GRAY + 6.0 * np.clip(field, -2.0, 2.0)
        disc = (rr.ravel() < r0) if r0 > 0 else np.zeros(w * h, bool)
        ring_r = rr.ravel() / max(r0, 1e-9)
        fixed = np.where(disc, DISC_GRAY + 10.0 * np.cos(ring_r * 18.0) * (ring_r > 0.5), fixed)
        self._fixed = fixed.astype(np.float32)

    def _background(self, bearings: np.ndarray) -> np.ndarray:
        """Linear exposure of the room seen along ``bearings`` (N, 3)."""
        s = np.sin(bearings @ self._waves.T + self._phases) @ self._amps
        return BACKGROUND * np.exp(BACKGROUND_VAR * s / self._amps.sum() * 2.0)

    def _shade(
        self, bearings: np.ndarray, R: np.ndarray, t: np.ndarray, background: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Linear exposure along ``bearings`` (N, 3) and what each ray sees (0 the room, 1 the
        paper, 2 the ink): the board where the ray meets it in front of the camera, else
        ``background`` (N,)."""
        nc = R[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = (nc @ t) / (bearings @ nc)
            hit = bearings * lam[:, None] - t
            refl = self.board.reflectance(hit @ R[:, 0], hit @ R[:, 1])
        on = (lam > 0) & np.isfinite(refl)
        out = background.copy()
        out[on] = refl[on]
        label = np.zeros(bearings.shape[0], np.int8)
        label[on] = np.where(refl[on] == BLACK, 2, 1)
        return out, label

    def render(
        self,
        R: np.ndarray,
        t: np.ndarray,
        *,
        rng: np.random.Generator | None = None,
        noise_sigma: float = 2.0,
        blur: float = 0.7,
        exposure: float = 0.8,
    ) -> BoardView:
        """The board at pose ``p_cam = R p_board + t`` (m) seen through the calibration.

        ``noise_sigma`` gray levels of Gaussian noise (0: none; ``rng`` for it, default seeded
        by the pose), ``blur`` px Gaussian sigma of the optics, ``exposure`` scales the light.
        """
        R = np.asarray(R, dtype=np.float64)
        t = np.asarray(t, dtype=np.float64).reshape(3)
        w, h = self.size
        lin = np.zeros(w * h)
        vals, lab = self._shade(self._bear, R, t, self._bg)
        lin[self._idx] = vals
        labels = np.zeros(w * h, np.int8)
        labels[self._idx] = lab
        # supersample where what the rays see changes between neighbours (squares' edges, paper)
        img2 = lin.reshape(h, w)
        lab2 = labels.reshape(h, w)
        scene2 = self._scene.reshape(h, w)
        edge = np.zeros((h, w), bool)
        step = np.diff(lab2, axis=1) != 0
        edge[:, 1:] |= step
        edge[:, :-1] |= step
        step = np.diff(lab2, axis=0) != 0
        edge[1:] |= step
        edge[:-1] |= step
        edge = cv2.dilate(edge.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool) & scene2
        ev, eu = np.nonzero(edge)
        k = self.supersample
        if ev.size and k > 1:
            offs = (np.arange(k) + 0.5) / k - 0.5
            ou, ov = np.meshgrid(offs, offs)
            sub = np.stack(
                [
                    (eu[:, None] + ou.ravel()[None]).ravel(),
                    (ev[:, None] + ov.ravel()[None]).ravel(),
                ],
                axis=1,
            )
            b = self.model.lift(sub, backend="numba")
            ok = np.all(np.isfinite(b), axis=1)
            s = np.full(b.shape[0], np.nan)
            s[ok] = self._shade(b[ok], R, t, self._background(b[ok]))[0]
            s = s.reshape(-1, k * k)
            cnt = np.isfinite(s).sum(axis=1)
            good = cnt > 0
            mean = np.where(np.isfinite(s), s, 0.0).sum(axis=1) / np.maximum(cnt, 1)
            img2[ev[good], eu[good]] = mean[good]
        img2 *= float(exposure)
        if blur > 0:
            img2 = cv2.GaussianBlur(img2, (0, 0), float(blur))
        gray = tone_curve(img2.ravel() * self._vig)
        gray = np.where(self._scene, gray, self._fixed)
        if noise_sigma > 0:
            gen = (
                rng
                if rng is not None
                else np.random.default_rng(
                    int.from_bytes(np.concatenate([R.ravel(), t]).tobytes()[-8:], "little")
                )
            )
            gray = gray + gen.normal(0.0, float(noise_sigma), size=gray.shape)
        image = np.clip(np.rint(gray), 0, 255).astype(np.uint8).reshape(h, w)
        pix, _ = self.model.project(self.board.corners() @ R.T + t, within_image=False)
        return BoardView(image=image, corners=pix, R=R.copy(), t=t.copy())


def board_views(
    calibration,
    board: Board,
    n: int,
    *,
    seed: int = 0,
    noise_sigma: float = 2.0,
    blur: float = 0.7,
) -> list[BoardView]:
    """``n`` views of ``board`` held round the camera of ``calibration`` (seeded)."""
    rng = np.random.default_rng(seed)
    renderer = BoardRenderer(calibration, board)
    return [
        renderer.render(R, t, rng=rng, noise_sigma=noise_sigma, blur=blur)
        for R, t in held_poses(board, calibration, n, rng)
    ]

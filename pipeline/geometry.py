"""Rotations and rigid motions (small helpers shared by the odometry and its evaluation), and a
floor polygon's size along its walls (the layout's, as the console and the voice give it).

Rotations are (3, 3) float64 matrices; rotation vectors are (3,) rad; quaternions are
``[w, x, y, z]`` unless a name says otherwise (the TUM format writes ``qx qy qz qw``).
"""

from __future__ import annotations

import math

import numpy as np

from hal.types import seconds_text

#: the camera's down direction on an upright wearer, by calibration model (the mounting, not the
#: projection's parameters: an ``omni`` calibration with ``xi = 0`` is still a camera under its
#: mirror): a catadioptric camera sees its own reflection straight down at the image centre, the
#: unified model's +z (OCam's too, and the wide-angle models' that calibrate the same camera:
#: double sphere, extended unified, Kannala-Brandt); a pinhole camera looks ahead, its image rows
#: running down +y
_NOMINAL_DOWN = {
    "omni": (0.0, 0.0, 1.0),
    "ocam": (0.0, 0.0, 1.0),
    "ds": (0.0, 0.0, 1.0),
    "eucm": (0.0, 0.0, 1.0),
    "kb": (0.0, 0.0, 1.0),
    "pinhole": (0.0, 1.0, 0.0),
}


def nominal_down(model: str) -> np.ndarray:
    """(3,) float64 unit down direction in the camera frame of a level camera of calibration
    model ``model`` (``omni``, ``ocam``, ``ds``, ``eucm``, ``kb``, ``pinhole``): the vertical
    prior and the first frame's down when no IMU gives gravity.

    Raises
    ------
    ValueError
        An unknown model name.
    """
    try:
        return np.array(_NOMINAL_DOWN[model], dtype=np.float64)
    except KeyError:
        raise ValueError(
            f"camera model {model!r}: expected one of {', '.join(_NOMINAL_DOWN)}"
        ) from None


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` of two (..., 3) float arrays (or (3,) vectors): the same products and
    differences, so the same values, without ``np.cross``'s axis handling (a tenth of its
    cost on the odometry's arrays of a few hundred rows)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def skew(v: np.ndarray) -> np.ndarray:
    """``[v]x`` (3, 3): ``skew(a) @ b == cross(a, b)``."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def exp_so3(v: np.ndarray) -> np.ndarray:
    """Rotation of the rotation vector ``v`` (3,) rad (Rodrigues)."""
    th = math.sqrt(float(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]))
    K = skew(v)
    if th < 1e-8:
        return np.eye(3) + K + 0.5 * (K @ K)
    return np.eye(3) + (math.sin(th) / th) * K + ((1.0 - math.cos(th)) / th**2) * (K @ K)


def log_so3(R: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) rad of ``R`` (the inverse of :func:`exp_so3`, angle in [0, pi])."""
    c = max(-1.0, min(1.0, (float(np.trace(R)) - 1.0) / 2.0))
    th = math.acos(c)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if th < 1e-6:
        return 0.5 * w
    if math.pi - th < 1e-4:  # near pi the antisymmetric part vanishes: use the symmetric one
        B = 0.5 * (R + np.eye(3))
        axis = np.sqrt(np.clip(np.diag(B), 0.0, None))
        k = int(np.argmax(axis))
        axis = B[k] / max(axis[k], 1e-12)
        axis /= np.linalg.norm(axis)
        if axis @ w < 0:
            axis = -axis
        return th * axis
    return (th / (2.0 * math.sin(th))) * w


def angle_between(u: np.ndarray, v: np.ndarray, *, axial: bool = False) -> np.ndarray:
    """Angle between vectors, rad, in [0, pi]: ``atan2(|u x v|, u . v)``.

    ``u``, ``v``: (..., 3) float, broadcast against each other, any non-zero length; ``axial``:
    they are axes (a vanishing direction, a plane's normal), their signs ignored, in [0, pi/2]
    (``atan2(|u x v|, |u . v|)``). Unlike
    ``acos(u . v)`` it stays exact near 0 and pi: acos's slope is infinite at 1, so a dot product
    rounded by 1e-16 gives an angle off by 1.5e-8 rad there (and of non-unit inputs, more).
    Returns (...,) float64 (a 0-d array for two (3,) vectors: ``float()`` it).
    """
    u = np.asarray(u, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    dot = np.sum(u * v, axis=-1)
    return np.arctan2(np.linalg.norm(np.cross(u, v), axis=-1), np.abs(dot) if axial else dot)


def rotation_angle(R: np.ndarray) -> float:
    """Angle of a rotation matrix, rad."""
    return math.acos(max(-1.0, min(1.0, (float(np.trace(R)) - 1.0) / 2.0)))


def project_to_so3(M: np.ndarray) -> np.ndarray:
    """The rotation nearest to ``M`` (3, 3) in the Frobenius norm."""
    U, _, Vt = np.linalg.svd(M)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternion ``[w, x, y, z]`` (w >= 0) of a rotation matrix (3, 3)."""
    m = R
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return -q if q[0] < 0 else q


def matrix_from_quat(q: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of a quaternion ``[w, x, y, z]`` (normalised here)."""
    w, x, y, z = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def floor_size(polygon) -> tuple[float, float]:
    """The floor's extent along its walls, shorter first, m.

    ``polygon`` (K, 2) m is a layout's floor (a box or an L: its edges along the room's two
    wall directions, which the camera's x, the floor frame's x, is not: a room seen at 45
    degrees has a bounding box in that frame up to 1.4 times its own). The directions are
    those of its longest edge and the perpendicular.
    """
    xy = np.asarray(polygon, float)
    edges = np.diff(np.vstack([xy, xy[:1]]), axis=0)
    a = edges[int(np.argmax(np.linalg.norm(edges, axis=1)))]
    a = a / np.linalg.norm(a)
    b = np.array([-a[1], a[0]])
    w, d = sorted((float(np.ptp(xy @ a)), float(np.ptp(xy @ b))))
    return w, d


def make_pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """4x4 homogeneous transform of rotation ``R`` (3, 3) and translation ``t`` (3,)."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def invert_pose(T: np.ndarray) -> np.ndarray:
    """Inverse of a 4x4 rigid transform."""
    R, t = T[:3, :3], T[:3, 3]
    return make_pose(R.T, -R.T @ t)


def format_tum(t_ns: np.ndarray, poses: np.ndarray, notes=None, header: str = "") -> str:
    """TUM trajectory text: one ``timestamp tx ty tz qx qy qz qw`` line per pose.

    Parameters
    ----------
    t_ns
        (N,) int timestamps, ns (written in seconds with 9 decimals).
    poses
        (N, 4, 4) float64 ``T_world_cam``.
    notes
        (N,) str or None per pose: a ``# note`` comment line written before the pose's line
        (TUM readers skip comments); None: no comments.
    header
        Comment lines first (each prefixed ``# ``): which time base, frames, units.
    """
    lines = [f"# {row}" for row in header.splitlines()]
    notes = [None] * len(np.asarray(t_ns)) if notes is None else list(notes)
    for t, T, note in zip(np.asarray(t_ns), np.asarray(poses), notes, strict=True):
        if note:
            lines.append(f"# {note}")
        w, x, y, z = quat_from_matrix(T[:3, :3])
        tx, ty, tz = T[:3, 3]
        lines.append(
            f"{seconds_text(t)} {tx:.6f} {ty:.6f} {tz:.6f} {x:.9f} {y:.9f} {z:.9f} {w:.9f}"
        )
    return "\n".join(lines) + ("\n" if lines else "")


def parse_tum(text: str, source: str = "trajectory") -> tuple[np.ndarray, np.ndarray]:
    """Read TUM lines (``timestamp tx ty tz qx qy qz qw``; ``#`` comments and blank lines skipped).

    Returns
    -------
    t (N,) float64 seconds, poses (N, 4, 4) float64

    Raises
    ------
    ValueError
        A line without 8 numbers (the message names ``source`` and the line number).
    """
    ts, poses = [], []
    for k, line in enumerate(text.splitlines(), 1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = s.replace(",", " ").split()
        try:
            v = [float(p) for p in parts]
        except ValueError:
            v = []
        if len(v) != 8 or not all(math.isfinite(x) for x in v):
            raise ValueError(f"{source}: line {k}: expected 8 numbers 't tx ty tz qx qy qz qw'")
        ts.append(v[0])
        poses.append(make_pose(matrix_from_quat([v[7], v[4], v[5], v[6]]), np.array(v[1:4])))
    return np.array(ts), np.array(poses).reshape(-1, 4, 4)

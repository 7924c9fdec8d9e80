"""Frame conventions and conversions: MAVLink's local NED / body FRD <-> planning z-up / body FLU.

Positions and velocities: (x, y, z)_zup = (x_ned, -y_ned, -z_ned), i.e. north-west-up, x north.
Body rates: (p, q, r)_frd = (wx, -wy, -wz)_flu. SI units throughout. Attitudes: R_ned_frd = F R_zup_flu F with
F = diag(1, -1, -1) (the same flip relates NED to NWU and FRD to FLU). Quaternions are (w, x, y, z)
and rotate body vectors into the world frame.
"""

from __future__ import annotations

import math

import numpy as np

GRAVITY = 9.81  #: [m/s^2], the one value every part of skylap uses
FLIP = np.diag([1.0, -1.0, -1.0])


def ned_to_zup(vec) -> np.ndarray:
    """NED vector(s) (..., 3) -> north-west-up."""
    return np.asarray(vec, dtype=float) * np.array([1.0, -1.0, -1.0])


def flip_vector(vec) -> np.ndarray:
    """:func:`ned_to_zup` (or FRD <-> FLU) of one 3-vector, in scalar arithmetic: half its time,
    for the estimate every tick builds."""
    x, y, z = vec
    return np.array([float(x), -float(y), -float(z)])


zup_to_ned = ned_to_zup  # the flip is its own inverse
frd_to_flu = ned_to_zup
flu_to_frd = ned_to_zup


def rot_zup_to_ned(R_zup_flu: np.ndarray) -> np.ndarray:
    """Attitude(s) body FLU -> world z-up, to body FRD -> world NED."""
    return FLIP @ np.asarray(R_zup_flu, dtype=float) @ FLIP


rot_ned_to_zup = rot_zup_to_ned


def quat_to_rot(q) -> np.ndarray:
    """Unit quaternion (w, x, y, z) -> rotation matrix (body -> world)."""
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def quat_ned_to_rot_zup(q) -> np.ndarray:
    """Unit quaternion (w, x, y, z) body FRD -> NED, to the rotation body FLU -> z-up:
    ``rot_ned_to_zup(quat_to_rot(q))`` in scalar arithmetic, a quarter of its time, for the
    estimate every tick builds. Non-finite where the quaternion is non-finite or zero."""
    w, x, y, z = (float(v) for v in q)
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not n > 0 or not math.isfinite(n):
        return np.full((3, 3), math.nan)
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array([
        [1 - 2 * (y * y + z * z), -2 * (x * y - w * z), -2 * (x * z + w * y)],
        [-2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [-2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def rot_to_quat(R) -> np.ndarray:
    """Rotation matrix -> unit quaternion (w, x, y, z) with w >= 0 (Shepperd's method)."""
    return shepperd(np.ascontiguousarray(R, dtype=float))


def shepperd(R: np.ndarray) -> np.ndarray:
    """:func:`rot_to_quat` on a float (3, 3) array, written so that numba compiles it too
    (:mod:`service.control.setpoint` does; this module stays free of numba for the planner's
    ahead-of-time path)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    q = np.empty(4)
    if tr > max(R[0, 0], R[1, 1], R[2, 2]):
        s = 2.0 * np.sqrt(1.0 + tr)
        q[0], q[1], q[2], q[3] = s / 4, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s
    elif R[0, 0] >= R[1, 1] and R[0, 0] >= R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q[0], q[1], q[2], q[3] = (R[2, 1] - R[1, 2]) / s, s / 4, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s
    elif R[1, 1] >= R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q[0], q[1], q[2], q[3] = (R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, s / 4, (R[1, 2] + R[2, 1]) / s
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q[0], q[1], q[2], q[3] = (R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, s / 4
    q /= math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])  # as np.linalg.norm sums
    return q if q[0] >= 0 else -q


def quat_multiply(a, b) -> np.ndarray:
    """Hamilton product a * b of quaternions (w, x, y, z)."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])

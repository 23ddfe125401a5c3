"""Rotations and gravity: one quaternion convention for the whole package.

Quaternions are scalar-first ``(w, x, y, z)``, Hamilton product, and rotate body-frame vectors
into the navigation frame (NED), as PX4's ``vehicle_attitude.q`` and ArduPilot's attitude do.
Euler angles are the aerospace ZYX sequence (yaw, then pitch, then roll), in radians.
Rotation matrices (3, 3) map body vectors to the navigation frame, like the quaternions.
scipy's :class:`~scipy.spatial.transform.Rotation` stores quaternions scalar-last: convert at
the boundary with ``as_quat(scalar_first=True)`` / ``from_quat(q, scalar_first=True)``.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "GRAVITY",
    "euler_to_quat",
    "quat_to_euler",
    "quat_mul",
    "quat_conj_mul",
    "rotvec_to_matrix",
    "matrix_to_rotvec",
    "matrix_angle",
    "rotation_angle",
    "body_down",
    "tilt_angle",
    "heading_difference",
]

#: Standard gravity, m/s^2.
GRAVITY = 9.80665


def euler_to_quat(roll, pitch, yaw) -> np.ndarray:
    """ZYX Euler angles (rad) -> unit quaternions ``(w, x, y, z)``, shape (n, 4)."""
    cr, sr = np.cos(np.asarray(roll) / 2), np.sin(np.asarray(roll) / 2)
    cp, sp = np.cos(np.asarray(pitch) / 2), np.sin(np.asarray(pitch) / 2)
    cy, sy = np.cos(np.asarray(yaw) / 2), np.sin(np.asarray(yaw) / 2)
    return np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=-1,
    )


def quat_to_euler(q) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quaternions ``(w, x, y, z)``, shape (n, 4), -> ZYX Euler angles (roll, pitch, yaw) in rad.

    The quaternions need not be exactly unit (logged float32 ones are not): they are
    normalised first; a zero (or non-finite) quaternion, as a damaged log holds, gives NaN
    angles. Pitch is clipped to [-pi/2, pi/2] where rounding puts ``sin`` past 1.
    """
    q = np.asarray(q, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):  # 0/0 -> NaN: no attitude there
        q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def quat_mul(p, q) -> np.ndarray:
    """Hamilton product ``p * q`` of quaternions ``(w, x, y, z)``, vectorised over the leading
    axes (shape (..., 4))."""
    w1, x1, y1, z1 = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    w2, x2, y2, z2 = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


def quat_conj_mul(a, b):
    """conj(a) * b for arrays of quaternions (w, x, y, z)."""
    aw, ax, ay, az = a[:, 0], -a[:, 1], -a[:, 2], -a[:, 3]
    bw, bx, by, bz = b[:, 0], b[:, 1], b[:, 2], b[:, 3]
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def rotation_angle(a, b):
    """Angle (rad) of the rotation between attitudes ``a`` and ``b`` (quaternions (w, x, y, z))."""
    d = quat_conj_mul(np.atleast_2d(a), np.atleast_2d(b))
    return 2.0 * np.arctan2(np.linalg.norm(d[:, 1:], axis=1), np.abs(d[:, 0]))


def body_down(q):
    """The body z axis in the navigation frame (NED) for attitudes ``q`` (w, x, y, z), (n, 3)."""
    q = np.atleast_2d(q)
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.stack(
        [2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)], axis=-1
    )


def tilt_angle(a, b):
    """Angle (rad) between the body z axes of attitudes ``a`` and ``b``: the tilt difference,
    whatever the heading."""
    da, db = body_down(a), body_down(b)
    c = np.sum(da * db, axis=1) / (np.linalg.norm(da, axis=1) * np.linalg.norm(db, axis=1))
    s = np.linalg.norm(np.cross(da, db), axis=1) / (
        np.linalg.norm(da, axis=1) * np.linalg.norm(db, axis=1)
    )
    return np.arctan2(s, c)


def heading_difference(a, b):
    """|yaw(a) - yaw(b)| (rad), wrapped to [0, pi]."""
    d = quat_to_euler(np.atleast_2d(a))[2] - quat_to_euler(np.atleast_2d(b))[2]
    return np.abs((d + np.pi) % (2.0 * np.pi) - np.pi)


def rotvec_to_matrix(v) -> np.ndarray:
    """Rotation matrix (3, 3) of one rotation vector ``v`` (rad; Rodrigues' formula).

    A scalar routine for per-step filter loops (scipy's Rotation costs more per call than
    the whole formula); the series expansion below 1e-8 rad keeps it exact to rounding.
    """
    th = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    K = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    if th < 1e-8:
        return np.eye(3) + K + 0.5 * K @ K
    return np.eye(3) + (math.sin(th) / th) * K + ((1.0 - math.cos(th)) / th**2) * (K @ K)


def matrix_to_rotvec(R) -> np.ndarray:
    """Rotation vector (rad, shape (3,)) of one rotation matrix ``R`` (angles below pi)."""
    c = max(-1.0, min(1.0, 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)))
    th = math.acos(c)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if th < 1e-8:
        return 0.5 * w
    return (th / (2.0 * math.sin(th))) * w


def matrix_angle(R_a, R_b) -> np.ndarray:
    """Angle (rad) of the rotation between stacks of rotation matrices ``(m, 3, 3)``."""
    D = np.einsum("kji,kjl->kil", R_a, R_b)
    c = np.clip(0.5 * (np.einsum("kii->k", D) - 1.0), -1.0, 1.0)
    return np.arccos(c)

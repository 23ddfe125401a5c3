"""Rotations: one quaternion convention for the whole package.

Quaternions are scalar-first ``(w, x, y, z)``, Hamilton product, and rotate body-frame vectors
into the navigation frame (NED), as PX4's ``vehicle_attitude.q`` and ArduPilot's attitude do.
Euler angles are the aerospace ZYX sequence (yaw, then pitch, then roll), in radians.
"""

from __future__ import annotations

import numpy as np

__all__ = ["euler_to_quat", "quat_to_euler"]


def euler_to_quat(roll, pitch, yaw) -> np.ndarray:
    """ZYX Euler angles (rad) -> unit quaternions ``(w, x, y, z)``, shape (n, 4)."""
    cr, sr = np.cos(np.asarray(roll) / 2), np.sin(np.asarray(roll) / 2)
    cp, sp = np.cos(np.asarray(pitch) / 2), np.sin(np.asarray(pitch) / 2)
    cy, sy = np.cos(np.asarray(yaw) / 2), np.sin(np.asarray(yaw) / 2)
    return np.stack([cr * cp * cy + sr * sp * sy,
                     sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy], axis=-1)


def quat_to_euler(q) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quaternions ``(w, x, y, z)``, shape (n, 4), -> ZYX Euler angles (roll, pitch, yaw) in rad.

    The quaternions need not be exactly unit (logged float32 ones are not): they are
    normalised first. Pitch is clipped to [-pi/2, pi/2] where rounding puts ``sin`` past 1.
    """
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw

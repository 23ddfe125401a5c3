"""Measurements of gyro drift from a logged attitude reference.

The gyro ``w = omega + b + n`` (body frame, rad/s) drives an attitude
propagation; a logged attitude (ATT, AHR2, ATTITUDE: the autopilot's own
estimate) is the measurement. Per reference
interval ``j`` (between reference samples at ``t_j`` and ``t_{j+1}``) the
body rotation vector ``d_j = log(q_j^-1 q_{j+1})`` is what an ideal gyro
would integrate to over the interval, in that interval's body frame. A
drift that is constant in the body frame therefore adds up linearly::

    G(t_j) - sum_{i<j} d_i = sum over steps of dt * b  (+ noise)

per body axis, whatever the motion (to first order in the per-interval
rotation; coning is second order). ``G`` is the trapezoidal integral of the
logged gyro, evaluated at the reference times by linear interpolation of
that integral (the only interpolation done, and only of the integral).
The measurement handed to the filter is ``z_j = sum_{i<j} d_i - G(t_j)``,
which is the host state ``a = -(integral of the drift)`` of the attitude
filter plus noise.

Observability: roll/pitch references make the x and y body axes' drift
observable; the z (yaw) axis needs a heading reference (the logged yaw).
With a yaw that is constant or zero (no heading source), the z axis is
estimated on still segments only, or not corrected when there is none.
"""

from __future__ import annotations

import numpy as np

__all__ = ["euler_to_quat", "body_increments", "drift_measurements",
           "estimate_reference_noise", "rotation_angle", "tilt_angle", "heading_difference",
           "yaw_of", "body_down"]


def euler_to_quat(roll, pitch, yaw):
    """ZYX Euler angles (rad, aerospace convention) -> unit quaternions (w, x, y, z), shape (n, 4)."""
    cr, sr = np.cos(np.asarray(roll) / 2), np.sin(np.asarray(roll) / 2)
    cp, sp = np.cos(np.asarray(pitch) / 2), np.sin(np.asarray(pitch) / 2)
    cy, sy = np.cos(np.asarray(yaw) / 2), np.sin(np.asarray(yaw) / 2)
    return np.stack([cr * cp * cy + sr * sp * sy,
                     sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy], axis=-1)


def _quat_conj_mul(a, b):
    """conj(a) * b for arrays of quaternions (w, x, y, z)."""
    aw, ax, ay, az = a[:, 0], -a[:, 1], -a[:, 2], -a[:, 3]
    bw, bx, by, bz = b[:, 0], b[:, 1], b[:, 2], b[:, 3]
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def rotation_angle(a, b):
    """Angle (rad) of the rotation between attitudes ``a`` and ``b`` (quaternions (w, x, y, z))."""
    d = _quat_conj_mul(np.atleast_2d(a), np.atleast_2d(b))
    return 2.0 * np.arctan2(np.linalg.norm(d[:, 1:], axis=1), np.abs(d[:, 0]))


def yaw_of(q):
    """ZYX yaw (rad) of attitudes ``q`` (w, x, y, z): the heading of :func:`euler_to_quat`."""
    q = np.atleast_2d(q)
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def body_down(q):
    """The body z axis in the navigation frame (NED) for attitudes ``q`` (w, x, y, z), (n, 3)."""
    q = np.atleast_2d(q)
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.stack([2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)],
                    axis=-1)


def tilt_angle(a, b):
    """Angle (rad) between the body z axes of attitudes ``a`` and ``b``: the tilt difference,
    whatever the heading."""
    da, db = body_down(a), body_down(b)
    c = np.sum(da * db, axis=1) / (np.linalg.norm(da, axis=1) * np.linalg.norm(db, axis=1))
    s = np.linalg.norm(np.cross(da, db), axis=1) / (np.linalg.norm(da, axis=1)
                                                    * np.linalg.norm(db, axis=1))
    return np.arctan2(s, c)


def heading_difference(a, b):
    """|yaw(a) - yaw(b)| (rad), wrapped to [0, pi]."""
    d = yaw_of(a) - yaw_of(b)
    return np.abs((d + np.pi) % (2.0 * np.pi) - np.pi)


def body_increments(q):
    """Body-frame rotation vectors ``log(q_j^-1 q_{j+1})`` (rad), shape (n - 1, 3)."""
    q = np.asarray(q, dtype=np.float64)
    dq = _quat_conj_mul(q[:-1], q[1:])
    # Shortest rotation: q and -q are the same attitude.
    dq[dq[:, 0] < 0] *= -1.0
    v = dq[:, 1:]
    s = np.linalg.norm(v, axis=1)
    angle = 2.0 * np.arctan2(s, dq[:, 0])
    # angle / s -> 2 as s -> 0 (small rotation: the vector part is half the angle).
    scale = np.where(s > 1e-12, angle / np.where(s > 1e-12, s, 1.0), 2.0)
    return v * scale[:, None]


def drift_measurements(t_gyro, gyro, t_ref, q_ref, still_segments=()):
    """Per-axis measurements ``z_j = sum_{i<j} d_i - G(t_j)`` at the reference times.

    Parameters
    ----------
    t_gyro : ndarray, shape (n,)
        Gyro sample times (s), increasing.
    gyro : ndarray, shape (n, 3)
        Body rates (rad/s).
    t_ref : ndarray, shape (m,)
        Reference sample times (s), increasing.
    q_ref : ndarray, shape (m, 4)
        Reference attitudes as quaternions.
    still_segments : sequence of (t0, t1)
        Intervals where the vehicle is known not to rotate: there the
        reference's own increments are replaced by zero (a still vehicle is
        a better reference than the autopilot's estimate, which may drift).

    Returns
    -------
    t : ndarray, shape (k,)
        The reference times inside the gyro's time span.
    z : ndarray, shape (k, 3)
        Measurements (rad); ``z[0] = 0`` by construction is not imposed:
        the filter's host state starts diffuse.
    """
    t_gyro = np.asarray(t_gyro, dtype=np.float64)
    gyro = np.asarray(gyro, dtype=np.float64)
    t_ref = np.asarray(t_ref, dtype=np.float64)
    inside = (t_ref >= t_gyro[0]) & (t_ref <= t_gyro[-1])
    t_ref = t_ref[inside]
    q_ref = np.asarray(q_ref, dtype=np.float64)[inside]
    if t_ref.size < 2:
        return t_ref, np.zeros((t_ref.size, 3))
    # Trapezoidal integral of the gyro at its own sample times.
    dtg = np.diff(t_gyro)
    G = np.zeros((t_gyro.size, 3))
    np.cumsum(0.5 * (gyro[1:] + gyro[:-1]) * dtg[:, None], axis=0, out=G[1:])
    G_at_ref = np.stack([np.interp(t_ref, t_gyro, G[:, i]) for i in range(3)], axis=1)
    inc = body_increments(q_ref)
    for a, b in still_segments:
        inc[(t_ref[:-1] >= a) & (t_ref[1:] <= b)] = 0.0
    cum_ref = np.zeros((t_ref.size, 3))
    np.cumsum(inc, axis=0, out=cum_ref[1:])
    z = cum_ref - (G_at_ref - G_at_ref[0])
    return t_ref, z


def estimate_reference_noise(z, *, floor=1e-4):
    """Variance (rad^2) of the reference noise from the measurements' first differences.

    ``diff(z)`` has twice the reference noise variance plus the (smaller)
    gyro noise integrated over one reference interval; a robust (MAD)
    spread of it, halved, is an upper bound on the reference's own noise.
    ``floor`` (rad) keeps the variance positive on quantised references.
    """
    z = np.asarray(z, dtype=np.float64)
    if z.shape[0] < 3:
        return floor ** 2
    d = np.diff(z, axis=0)
    mad = np.median(np.abs(d - np.median(d, axis=0)), axis=0) * 1.4826
    return np.maximum(mad ** 2 / 2.0, floor ** 2)

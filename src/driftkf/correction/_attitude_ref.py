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

from .._geometry import euler_to_quat
from .._geometry import quat_conj_mul as _quat_conj_mul

__all__ = ["euler_to_quat", "body_increments", "drift_measurements", "estimate_reference_noise"]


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
        return floor**2
    d = np.diff(z, axis=0)
    mad = np.median(np.abs(d - np.median(d, axis=0)), axis=0) * 1.4826
    return np.maximum(mad**2 / 2.0, floor**2)

"""Compiled filters of the scenario runner (private).

- :func:`attitude_filter` -- :meth:`driftkf.AttitudeEstimator.run` (the filterpy
  error-state attitude filter with input-coupled drift states), the same
  equations step for step, compiled with numba so that many Monte-Carlo runs
  stay fast (filterpy's Python loop costs ~50-70 us per step; this ~2 us).
  Checked against ``AttitudeEstimator.run`` in ``tests/test_scenarios.py``.
- :func:`linear_filter` -- the exact linear Kalman filter of the scenario's
  *linear twin* (attitude error linear in the gyro error along the true
  trajectory, linear aiding measurements): with the true drift model it is the
  best linear estimator of its data, the oracle that no estimator can beat.
- :func:`imu_blocks_fast` -- :func:`driftkf.attitude.imu_blocks`, compiled.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..attitude import ImuBlocks, imu_blocks

__all__ = ["attitude_filter", "linear_filter", "imu_blocks_fast"]


@njit(cache=True)
def _exp_so3(v):
    th = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    K = np.zeros((3, 3))
    K[0, 1], K[0, 2], K[1, 0] = -v[2], v[1], v[2]
    K[1, 2], K[2, 0], K[2, 1] = -v[0], -v[1], v[0]
    K2 = K @ K
    out = np.eye(3)
    if th < 1e-8:
        return out + K + 0.5 * K2
    return out + (math.sin(th) / th) * K + ((1.0 - math.cos(th)) / (th * th)) * K2


@njit(cache=True)
def _log_so3(R):
    c = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    c = max(-1.0, min(1.0, c))
    th = math.acos(c)
    w = np.empty(3)
    w[0], w[1], w[2] = R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]
    if th < 1e-8:
        return 0.5 * w
    return (th / (2.0 * math.sin(th))) * w


@njit(cache=True)
def _update(x, P, z, rows, H, Rm):
    """filterpy's ``update`` (Joseph form) on the measurement rows ``rows``."""
    nr = rows.size
    n = x.size
    Ho = np.empty((nr, n))
    Ro = np.empty((nr, nr))
    zo = np.empty(nr)
    for a in range(nr):
        Ho[a] = H[rows[a]]
        zo[a] = z[rows[a]]
        for b in range(nr):
            Ro[a, b] = Rm[rows[a], rows[b]]
    PHt = P @ Ho.T
    S = Ho @ PHt + Ro
    K = PHt @ np.linalg.inv(S)
    x = x + K @ (zo - Ho @ x)
    I_KH = np.eye(n) - K @ Ho
    P = I_KH @ P @ I_KH.T + K @ Ro @ K.T
    return x, P


@njit(cache=True)
def attitude_filter(
    F0,
    Q,
    H,
    Rm,
    x0,
    P0,
    cols,
    coupling0,
    mean_partial,
    accel_rel,
    delta,
    accel_ok,
    reference,
    ref_valid,
    R0,
    gravity,
):
    """One run of the error-state attitude filter; returns (R (m,3,3), x (m,n))."""
    m = delta.shape[0]
    n = x0.size
    F = F0.copy()
    x = x0.copy()
    P = P0.copy()
    Rn = R0.copy()
    out_R = np.empty((m, 3, 3))
    out_x = np.empty((m, n))
    z = np.zeros(5)
    rows = np.empty(5, np.int64)
    nc = cols.size
    for k in range(m):
        C = (Rn @ mean_partial[k]) @ coupling0
        for i in range(3):
            for j in range(nc):
                F[i, cols[j]] = C[i, j]
        x = F @ x
        P = F @ P @ F.T + Q
        f_n = Rn @ accel_rel[k]
        Rn = Rn @ delta[k]
        nr = 0
        if accel_ok[k]:
            z[0], z[1] = f_n[0] / gravity, f_n[1] / gravity
            rows[0], rows[1] = 0, 1
            nr = 2
        if ref_valid[k, 0] or ref_valid[k, 1] or ref_valid[k, 2]:
            w = _log_so3(reference[k] @ Rn.T)
            for i in range(3):
                z[2 + i] = w[i]
                if ref_valid[k, i]:
                    rows[nr] = 2 + i
                    nr += 1
        if nr > 0:
            x, P = _update(x, P, z, rows[:nr].copy(), H, Rm)
        Rn = _exp_so3(x[:3]) @ Rn
        if k % 1000 == 999:  # keep R orthonormal against rounding (as the estimator)
            u, _, vt = np.linalg.svd(Rn)
            Rn = u @ vt
        x = x.copy()
        x[0] = x[1] = x[2] = 0.0
        out_R[k] = Rn
        out_x[k] = x
    return out_R, out_x


@njit(cache=True)
def linear_filter(A, QZ, HZ, W, T, Rbar, H, Rm, x0, P0, z_all, z_ok):
    """Kalman filter of the linear twin, state ``[psi (3); Z]``; returns the filtered states (m, n).

    Drift block ``Z_k = A Z_{k-1} + eta_k`` (``Cov eta = QZ``) with block-mean
    read-out ``HZ Z_k`` per gyro axis; the gyro error of step ``k`` is that
    plus white noise of variance ``W``, and it turns the attitude error by
    ``psi_k = psi_{k-1} - T Rbar_k (HZ Z_k + w_k)``. So the transition and
    the process noise (with the psi-Z cross terms) follow ``Rbar_k`` at every
    step. No reset: ``psi`` is the dead-reckoning attitude error itself.
    """
    m = Rbar.shape[0]
    nZ = A.shape[0]
    n = 3 + nZ
    HA = HZ @ A
    HQ = HZ @ QZ
    G = HQ @ HZ.T
    for i in range(3):
        G[i, i] += W[i]
    F = np.zeros((n, n))
    Q = np.zeros((n, n))
    for i in range(3):
        F[i, i] = 1.0
    F[3:, 3:] = A
    Q[3:, 3:] = QZ
    x = x0.copy()
    P = P0.copy()
    out_x = np.empty((m, n))
    rows = np.empty(5, np.int64)
    for k in range(m):
        Rb = Rbar[k]
        F[:3, 3:] = -T * (Rb @ HA)
        Q[:3, :3] = (T * T) * (Rb @ G @ Rb.T)
        C = -T * (Rb @ HQ)
        Q[:3, 3:] = C
        Q[3:, :3] = C.T
        x = F @ x
        P = F @ P @ F.T + Q
        nr = 0
        for i in range(5):
            if z_ok[k, i]:
                rows[nr] = i
                nr += 1
        if nr > 0:
            x, P = _update(x, P, z_all[k], rows[:nr].copy(), H, Rm)
        out_x[k] = x
    return out_x


@njit(cache=True)
def _blocks_kernel(gyro, accel, fs, N, m):
    """Per step: product of the samples' small rotations, their mean, the rotated mean accel."""
    delta = np.empty((m, 3, 3))
    mean_partial = np.empty((m, 3, 3))
    accel_rel = np.empty((m, 3))
    P = np.empty((3, 3))
    E = np.empty((3, 3))
    Pn = np.empty((3, 3))
    S = np.empty((3, 3))
    a = np.empty(3)
    for k in range(m):
        for r in range(3):
            a[r] = 0.0
            for c in range(3):
                P[r, c] = 1.0 if r == c else 0.0
                S[r, c] = 0.0
        for i in range(N):
            j = k * N + i
            for r in range(3):
                a[r] += P[r, 0] * accel[j, 0] + P[r, 1] * accel[j, 1] + P[r, 2] * accel[j, 2]
                for c in range(3):
                    S[r, c] += P[r, c]
            # Rodrigues: E = I + sin(th)/th K + (1 - cos(th))/th^2 K^2, K = [v]x
            v0, v1, v2 = gyro[j, 0] / fs, gyro[j, 1] / fs, gyro[j, 2] / fs
            th2 = v0 * v0 + v1 * v1 + v2 * v2
            th = math.sqrt(th2)
            if th < 1e-8:
                A, B = 1.0, 0.5
            else:
                A, B = math.sin(th) / th, (1.0 - math.cos(th)) / th2
            E[0, 0] = 1.0 - B * (v1 * v1 + v2 * v2)
            E[1, 1] = 1.0 - B * (v0 * v0 + v2 * v2)
            E[2, 2] = 1.0 - B * (v0 * v0 + v1 * v1)
            E[0, 1] = -A * v2 + B * v0 * v1
            E[1, 0] = A * v2 + B * v0 * v1
            E[0, 2] = A * v1 + B * v0 * v2
            E[2, 0] = -A * v1 + B * v0 * v2
            E[1, 2] = -A * v0 + B * v1 * v2
            E[2, 1] = A * v0 + B * v1 * v2
            for r in range(3):
                for c in range(3):
                    Pn[r, c] = P[r, 0] * E[0, c] + P[r, 1] * E[1, c] + P[r, 2] * E[2, c]
            for r in range(3):
                for c in range(3):
                    P[r, c] = Pn[r, c]
        for r in range(3):
            accel_rel[k, r] = a[r] / N
            for c in range(3):
                delta[k, r, c] = P[r, c]
                mean_partial[k, r, c] = S[r, c] / N
    return delta, mean_partial, accel_rel


def imu_blocks_fast(gyro, accel, fs, average, accel_ok=None):
    """:func:`driftkf.attitude.imu_blocks`, compiled: the rotations of each step from its own start.

    The same quantities (attitude change, mean partial rotation, rotated mean
    specific force per step), products taken inside each step instead of
    from one prefix product over the record: equal to rounding, ~50x faster.
    """
    gyro = np.ascontiguousarray(gyro, dtype=np.float64)
    accel = np.ascontiguousarray(accel, dtype=np.float64)
    n = gyro.shape[0]
    N = int(average)
    m = (n - 1) // N
    if m < 1:
        return imu_blocks(gyro, accel, fs, N, accel_ok)  # raises the library's error
    delta, mp, ar = _blocks_kernel(gyro, accel, float(fs), N, m)
    ok = np.ones(n, bool) if accel_ok is None else np.asarray(accel_ok, bool)
    starts = np.arange(m) * N
    return ImuBlocks(
        dt=N / fs,
        delta=delta,
        mean_partial=mp,
        accel_rel=ar,
        accel_ok=ok[: m * N].reshape(m, N).all(axis=1),
        gyro_mean=gyro[: m * N].reshape(m, N, 3).mean(axis=1),
        end_index=starts + N,
    )

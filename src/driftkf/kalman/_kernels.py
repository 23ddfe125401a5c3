"""numba kernels of :mod:`driftkf.kalman` (private).

Conventions: ``F`` is given per phase in CSR form (row ``i`` of phase ``k``
has the non-zeros ``vals[k, t]`` in columns ``cols[k, t]`` for
``rowptr[k, i] <= t < rowptr[k, i + 1]``), every other matrix dense.
Kernels return a status: -1 on success, else the step index where a
covariance that must be positive definite was not.
"""

import math
import os
from typing import Any, TextIO

import numpy as np
from numba import njit

from .. import _background_compile

__all__ = [
    "filter_kernel",
    "smoother_kernel",
    "announce_compilation",
    "before_kernel_call",
    "cache_is_cold",
]

_LOG_2PI = math.log(2.0 * math.pi)


@njit(cache=True)
def _cp1(dst, src):
    for a in range(dst.shape[0]):
        dst[a] = src[a]


@njit(cache=True)
def _cp2(dst, src):
    for a in range(dst.shape[0]):
        for b in range(dst.shape[1]):
            dst[a, b] = src[a, b]


@njit(cache=True)
def _fill2(dst, v):
    for a in range(dst.shape[0]):
        for b in range(dst.shape[1]):
            dst[a, b] = v


@njit(cache=True)
def _sym(A):
    n = A.shape[0]
    for a in range(n):
        for b in range(a + 1, n):
            v = 0.5 * (A[a, b] + A[b, a])
            A[a, b] = v
            A[b, a] = v


@njit(cache=True)
def _F_x(rowptr, cols, vals, x, out):
    """out = F x with F in CSR form."""
    n = x.shape[0]
    for i in range(n):
        s = 0.0
        for t in range(rowptr[i], rowptr[i + 1]):
            s += vals[t] * x[cols[t]]
        out[i] = s


@njit(cache=True)
def _F_P_Ft(rowptr, cols, vals, P, Q, alpha_sq, tmp, out):
    """out = alpha_sq * F P F' + Q, symmetric by construction (upper triangle mirrored)."""
    n = P.shape[0]
    for i in range(n):  # tmp = F P
        for b in range(n):
            tmp[i, b] = 0.0
        for t in range(rowptr[i], rowptr[i + 1]):
            j = cols[t]
            v = vals[t]
            for b in range(n):
                tmp[i, b] += v * P[j, b]
    for i in range(n):  # out[a, i] = (F P F')[a, i] for a <= i
        for a in range(i + 1):
            s = 0.0
            for t in range(rowptr[i], rowptr[i + 1]):
                s += tmp[a, cols[t]] * vals[t]
            v = alpha_sq * s
            out[a, i] = v + Q[a, i]
            out[i, a] = v + Q[i, a]


@njit(cache=True)
def _cholesky_inverse(S, Sinv, L):
    """Sinv = S^-1 through the Cholesky factor; returns log det S, or NaN when S is not PD."""
    m = S.shape[0]
    _fill2(L, 0.0)
    for j in range(m):
        d = S[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 0.0:
            return np.nan
        L[j, j] = math.sqrt(d)
        for i in range(j + 1, m):
            s = S[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    logdet = 0.0
    for j in range(m):
        logdet += 2.0 * math.log(L[j, j])
    # Sinv = L^-T L^-1: invert L (lower) in place into Linv, then multiply.
    Linv = np.empty((m, m))
    _fill2(Linv, 0.0)
    for j in range(m):
        Linv[j, j] = 1.0 / L[j, j]
        for i in range(j + 1, m):
            s = 0.0
            for k in range(j, i):
                s -= L[i, k] * Linv[k, j]
            Linv[i, j] = s / L[i, i]
    for a in range(m):
        for b in range(a, m):
            s = 0.0
            for k in range(b, m):
                s += Linv[k, a] * Linv[k, b]
            Sinv[a, b] = s
            Sinv[b, a] = s
    return logdet


@njit(cache=True)
def _update_cov_scalar(P, h, r, P_out, k, Sinv, a_):
    """Scalar measurement: the Joseph form expanded, O(n^2), no matrix inverse.

    With a = P h and s = h'a + r, (I - k h') P (I - k h')' + r k k'
    = P - k a' - a k' + s k k' for any gain k; k = a / s here.
    """
    n = P.shape[0]
    s = r
    for i in range(n):
        t = 0.0
        for j in range(n):
            t += P[i, j] * h[j]
        a_[i] = t
        s += h[i] * t
    if not s > 0.0:
        return np.nan
    si = 1.0 / s
    for i in range(n):
        k[i] = a_[i] * si
    for i in range(n):
        ki = k[i]
        ai = a_[i]
        for j in range(i, n):
            v = P[i, j] - ki * a_[j] - ai * k[j] + s * ki * k[j]
            P_out[i, j] = v
            P_out[j, i] = v
    Sinv[0, 0] = si
    return math.log(s)


@njit(cache=True)
def _update_cov(P, Ho, Ro, P_out, K, Sinv, A, W, WH, KR, S, L):
    """Joseph-form update with the observed rows ``Ho`` (mo, n) and their noise ``Ro``.

    ``P_out = (I - K H) P (I - K H)' + K R K'`` evaluated as rank-mo
    corrections: W = P - K (H P), P_out = W - (W H') K' + K R K'.
    Fills K (n, mo) and Sinv (mo, mo); returns log det S (NaN if S is not PD).
    """
    n = P.shape[0]
    mo = Ho.shape[0]
    if mo == 1:
        return _update_cov_scalar(P, Ho[0], Ro[0, 0], P_out, K[:, 0], Sinv, A[:, 0])
    for a in range(n):
        for c in range(mo):
            s = 0.0
            for j in range(n):
                s += P[a, j] * Ho[c, j]
            A[a, c] = s
    for c in range(mo):
        for d in range(mo):
            s = Ro[c, d]
            for j in range(n):
                s += Ho[c, j] * A[j, d]
            S[c, d] = s
    for c in range(mo):
        for d in range(c + 1, mo):
            v = 0.5 * (S[c, d] + S[d, c])
            S[c, d] = v
            S[d, c] = v
    logdet = _cholesky_inverse(S, Sinv, L)
    if math.isnan(logdet):
        return logdet
    for a in range(n):
        for c in range(mo):
            s = 0.0
            for d in range(mo):
                s += A[a, d] * Sinv[d, c]
            K[a, c] = s
    # W = P - K A'   (H P = A' because P is symmetric)
    for a in range(n):
        for b in range(n):
            s = P[a, b]
            for c in range(mo):
                s -= K[a, c] * A[b, c]
            W[a, b] = s
    for a in range(n):
        for c in range(mo):
            s = 0.0
            for j in range(n):
                s += W[a, j] * Ho[c, j]
            WH[a, c] = s
    for a in range(n):
        for c in range(mo):
            s = 0.0
            for d in range(mo):
                s += K[a, d] * Ro[d, c]
            KR[a, c] = s
    for a in range(n):
        for b in range(n):
            s = W[a, b]
            for c in range(mo):
                s += KR[a, c] * K[b, c] - WH[a, c] * K[b, c]
            P_out[a, b] = s
    _sym(P_out)
    return logdet


@njit(cache=True)
def _update_mean(x, K, Ho, zo, Sinv, logdet, y):
    """x += K (zo - Ho x); returns the log-likelihood of the innovation."""
    n = x.shape[0]
    mo = zo.shape[0]
    for c in range(mo):
        s = zo[c]
        for j in range(n):
            s -= Ho[c, j] * x[j]
        y[c] = s
    for a in range(n):
        s = 0.0
        for c in range(mo):
            s += K[a, c] * y[c]
        x[a] += s
    q = 0.0
    for c in range(mo):
        for d in range(mo):
            q += y[c] * Sinv[c, d] * y[d]
    return -0.5 * (mo * _LOG_2PI + logdet + q)


@njit(cache=True)
def _readout(Rr, x, P, ro_m, ro_v, i, tmp):
    nr, n = Rr.shape
    for r in range(nr):
        s = 0.0
        for j in range(n):
            s += Rr[r, j] * x[j]
        ro_m[i, r] = s
        if P.shape[0] > 0:
            v = 0.0
            for a in range(n):
                t = 0.0
                for b in range(n):
                    t += P[a, b] * Rr[r, b]
                v += Rr[r, a] * t
            ro_v[i, r] = v


@njit(cache=True)
def _readout_mean(Rr, x, ro_m, i):
    nr, n = Rr.shape
    for r in range(nr):
        s = 0.0
        for j in range(n):
            s += Rr[r, j] * x[j]
        ro_m[i, r] = s


@njit(cache=True)
def _readout_var(Rr, P, out):
    nr, n = Rr.shape
    for r in range(nr):
        v = 0.0
        for a in range(n):
            t = 0.0
            for b in range(n):
                t += P[a, b] * Rr[r, b]
            v += Rr[r, a] * t
        out[r] = v


@njit(cache=True)
def _converged(P_new, P_old, tol):
    """|P_new - P_old|_ab <= tol * sqrt(P_aa P_bb) for every element: scale-free per state."""
    n = P_new.shape[0]
    for a in range(n):
        for b in range(a, n):
            lim = tol * math.sqrt(abs(P_new[a, a] * P_new[b, b]))
            if not abs(P_new[a, b] - P_old[a, b]) <= lim:
                return False
    return True


@njit(cache=True)
def _predict_mean(rowptr, cols, vals, x, xt, B, U, i, has_u):
    """x = F x + B u[i] (in place, through xt)."""
    n = x.shape[0]
    n_u = B.shape[1]
    _F_x(rowptr, cols, vals, x, xt)
    if has_u and n_u > 0:
        for a in range(n):
            s = 0.0
            for c in range(n_u):
                s += B[a, c] * U[i, c]
            xt[a] += s
    _cp1(x, xt)


@njit(cache=True)
def _update_step(
    P, P_out, x, z, mo, H, R, Ho, Ro, zo, y, Kc, Sinv, A, W, WH, KR, S, L, cLogdet, ph
):
    """Update (x, P) -> (x, P_out) with the observed components of z.

    Returns (failed, loglik term). A fully observed step leaves its gain in
    Kc / Sinv and log det S in cLogdet[ph]; no observation copies P.
    """
    m = z.shape[0]
    n = P.shape[0]
    if mo == 0:
        _cp2(P_out, P)
        return False, 0.0
    k = 0
    for c in range(m):
        if not math.isnan(z[c]):
            zo[k] = z[c]
            for j in range(n):
                Ho[k, j] = H[c, j]
            kk = 0
            for d in range(m):
                if not math.isnan(z[d]):
                    Ro[k, kk] = R[c, d]
                    kk += 1
            k += 1
    if mo == m:
        Hs, Rs, zs, Ks, Sis, As, WHs, KRs, Ss, Ls, ys = Ho, Ro, zo, Kc, Sinv, A, WH, KR, S, L, y
    else:
        # partial step: buffers of the observed size
        Hs = np.empty((mo, n))
        Rs = np.empty((mo, mo))
        zs = np.empty(mo)
        for c in range(mo):
            zs[c] = zo[c]
            for j in range(n):
                Hs[c, j] = Ho[c, j]
            for d in range(mo):
                Rs[c, d] = Ro[c, d]
        Ks, As, WHs, KRs = (
            np.empty((n, mo)),
            np.empty((n, mo)),
            np.empty((n, mo)),
            np.empty((n, mo)),
        )
        Sis, Ss, Ls = np.empty((mo, mo)), np.empty((mo, mo)), np.empty((mo, mo))
        ys = np.empty(mo)
    logdet = _update_cov(P, Hs, Rs, P_out, Ks, Sis, As, W, WHs, KRs, Ss, Ls)
    if math.isnan(logdet):
        return True, 0.0
    if mo == m:
        cLogdet[ph] = logdet
    return False, _update_mean(x, Ks, Hs, zs, Sis, logdet, ys)


@njit(cache=True)
def _steady_scalar_run(
    i0,
    rowptr,
    cols,
    vals,
    k,
    sinv,
    logdet,
    h,
    B,
    U,
    has_u,
    Z,
    x,
    xt,
    store_x,
    xs,
    xps,
    has_ro,
    Rr,
    ro_m,
):
    """Steady-state steps from i0 until a missing z (returned index) or the end."""
    n_steps = Z.shape[0]
    n = x.shape[0]
    n_u = B.shape[1]
    nr = Rr.shape[0]
    use_u = has_u and n_u > 0
    const = -0.5 * (_LOG_2PI + logdet)
    ll = 0.0
    i = i0
    while i < n_steps:
        z = Z[i, 0]
        if math.isnan(z):
            break
        for a in range(n):
            v = 0.0
            for t in range(rowptr[a], rowptr[a + 1]):
                v += vals[t] * x[cols[t]]
            xt[a] = v
        if use_u:
            for a in range(n):
                s = 0.0
                for c in range(n_u):
                    s += B[a, c] * U[i, c]
                xt[a] += s
        if store_x:
            for a in range(n):
                xps[i, a] = xt[a]
        y = z
        for a in range(n):
            y -= h[a] * xt[a]
        for a in range(n):
            x[a] = xt[a] + k[a] * y
        ll += const - 0.5 * y * y * sinv
        if store_x:
            for a in range(n):
                xs[i, a] = x[a]
        if has_ro:
            for r in range(nr):
                s = 0.0
                for a in range(n):
                    s += Rr[r, a] * x[a]
                ro_m[i, r] = s
        i += 1
    return i, ll


@njit(cache=True)
def filter_kernel(
    rowptr,
    cols,
    vals,
    Q,
    H,
    R,
    x0,
    P0,
    B,
    U,
    has_u,
    Z,
    alpha_sq,
    update_first,
    steady_state,
    steady_tol,
    Rr,
    store_x,
    store_P,
    xs,
    Ps,
    xps,
    Pps,
    ro_m,
    ro_v,
    x_last,
    P_last,
    i_offset,
):
    n_steps, m = Z.shape
    n = x0.shape[0]
    p = rowptr.shape[0]
    nr = Rr.shape[0]
    has_ro = ro_m.shape[0] > 0

    x = np.empty(n)
    _cp1(x, x0)
    xt = np.empty(n)
    P = np.empty((n, n))
    _cp2(P, P0)
    P_a = np.empty((n, n))  # scratch covariances
    P_b = np.empty((n, n))
    tmp = np.empty((n, n))
    # per-step update scratch (full measurement size; partial steps use leading blocks)
    Ho = np.empty((m, n))
    Ro = np.empty((m, m))
    zo = np.empty(m)
    y = np.empty(m)
    Kc = np.empty((n, m))
    Sinv = np.empty((m, m))
    A = np.empty((n, m))
    WH = np.empty((n, m))
    KR = np.empty((n, m))
    S = np.empty((m, m))
    L = np.empty((m, m))
    # steady-state cache, one entry per phase
    cK = np.empty((p, n, m))
    cSinv = np.empty((p, m, m))
    cLogdet = np.empty(p)
    cPprior = np.empty((p, n, n))
    cPpost = np.empty((p, n, n))
    for k in range(p):
        _fill2(cPprior[k], np.nan)
        _fill2(cPpost[k], np.nan)
    cRoVar = np.empty((p, max(nr, 1)))
    ro_tmp = np.empty(max(nr, 1))
    n_conv = 0
    steady = False
    n_steady = 0
    loglik = 0.0

    i = -1
    while i + 1 < n_steps:
        i += 1
        if steady and p == 1 and m == 1 and not update_first and not math.isnan(Z[i, 0]):
            # the common case (time-invariant, scalar z) in a tight loop until a missing z
            i_end, ll = _steady_scalar_run(
                i,
                rowptr[0],
                cols[0],
                vals[0],
                cK[0, :, 0],
                cSinv[0, 0, 0],
                cLogdet[0],
                H[0],
                B,
                U,
                has_u,
                Z,
                x,
                xt,
                store_x,
                xs,
                xps,
                has_ro,
                Rr,
                ro_m,
            )
            loglik += ll
            n_steady += i_end - i
            if store_P:
                for k in range(i, i_end):
                    _cp2(Ps[k], cPpost[0])
                    _cp2(Pps[k], cPprior[0])
            if has_ro:
                for k in range(i, i_end):
                    for r in range(nr):
                        ro_v[k, r] = cRoVar[0, r]
            i = i_end - 1
            continue
        ph = (i + i_offset) % p
        # observed components of this step (np.int64(0), not the literal 0: numba's type
        # inference would otherwise also compile _update_step for Literal[int](0), seconds cold)
        mo = np.int64(0)
        for c in range(m):
            if not math.isnan(Z[i, c]):
                mo += 1
        full = mo == m

        if steady and not full:
            # leave the steady state: carry the frozen covariance of the last step
            steady = False
            n_conv = 0
            last = (i - 1 + i_offset) % p
            if update_first:
                _cp2(P, cPprior[last])
            else:
                _cp2(P, cPpost[last])

        if steady:
            # general steady state (vector z, periodic model or update first): cached gains
            n_steady += 1
            for c in range(m):
                zo[c] = Z[i, c]
            for half in range(2):
                if (half == 0) == update_first:
                    loglik += _update_mean(x, cK[ph], H, zo, cSinv[ph], cLogdet[ph], y)
                    if store_x:
                        _cp1(xs[i], x)
                    if store_P:
                        _cp2(Ps[i], cPpost[ph])
                    if has_ro:
                        _readout_mean(Rr, x, ro_m, i)
                        for r in range(nr):
                            ro_v[i, r] = cRoVar[ph, r]
                else:
                    _predict_mean(rowptr[ph], cols[ph], vals[ph], x, xt, B, U, i, has_u)
                    if store_x:
                        _cp1(xps[i], x)
                    if store_P:
                        _cp2(Pps[i], cPprior[ph])
            continue

        # ---- full recursion with three covariance buffers: P (carried in), P_a (between
        # the two halves of the step), P_b (carried out); filterpy's order, predict first
        # unless update_first.
        for half in range(2):
            src = P if half == 0 else P_a
            dst = P_a if half == 0 else P_b
            if (half == 0) == update_first:
                status, ll = _update_step(
                    src,
                    dst,
                    x,
                    Z[i],
                    mo,
                    H,
                    R,
                    Ho,
                    Ro,
                    zo,
                    y,
                    Kc,
                    Sinv,
                    A,
                    tmp,
                    WH,
                    KR,
                    S,
                    L,
                    cLogdet,
                    ph,
                )
                if status:
                    return i, loglik, n_steady
                loglik += ll
                if store_x:
                    _cp1(xs[i], x)
                if store_P:
                    _cp2(Ps[i], dst)
                if has_ro:
                    _readout(Rr, x, dst, ro_m, ro_v, i, tmp)
            else:
                _predict_mean(rowptr[ph], cols[ph], vals[ph], x, xt, B, U, i, has_u)
                _F_P_Ft(rowptr[ph], cols[ph], vals[ph], src, Q[ph], alpha_sq, tmp, dst)
                if store_x:
                    _cp1(xps[i], x)
                if store_P:
                    _cp2(Pps[i], dst)

        # ---- steady-state bookkeeping (P_b is carried to the next step)
        if steady_state:
            if full:
                if p == 1:
                    # time-invariant: compare with the covariance this step started from
                    same = _converged(P_b, P, steady_tol)
                else:
                    c_out = cPprior[ph] if update_first else cPpost[ph]
                    same = _converged(P_b, c_out, steady_tol)
                if p > 1 or same:
                    if update_first:
                        _cp2(cPprior[ph], P_b)
                        _cp2(cPpost[ph], P_a)
                    else:
                        _cp2(cPpost[ph], P_b)
                        _cp2(cPprior[ph], P_a)
                    _cp2(cK[ph], Kc)
                    _cp2(cSinv[ph], Sinv)
                    if nr > 0:
                        _readout_var(Rr, cPpost[ph], ro_tmp)
                        # an element loop, not a slice assignment: the slice's shape check
                        # compiles numba's string-formatting error path (seconds on a cold cache)
                        for a in range(nr):
                            cRoVar[ph, a] = ro_tmp[a]
                n_conv = n_conv + 1 if same else 0
                if n_conv >= p:
                    steady = True
            else:
                n_conv = 0
                if p > 1:
                    # a partial or missing step invalidates the cache of its phase
                    _fill2(cPpost[ph], np.nan)
                    _fill2(cPprior[ph], np.nan)
        P, P_b = P_b, P

    _cp1(x_last, x)
    if steady:
        last = (n_steps - 1 + i_offset) % p
        if update_first:
            _cp2(P_last, cPprior[last])
        else:
            _cp2(P_last, cPpost[last])
    else:
        _cp2(P_last, P)
    return -1, loglik, n_steady


#: A Cholesky pivot below this fraction of its diagonal entry means the
#: predicted covariance is singular to working precision (a state that is a
#: linear combination of the others to 12 digits); the smoother then uses the
#: scaled pseudo-inverse instead of the factor.
PIVOT_RTOL = 1e-12

#: Pseudo-inverse cut-off: eigenvalues of the correlation-scaled predicted
#: covariance below this fraction of the largest are treated as zero.
PINV_RCOND = 1e-12

#: An eigenvalue below -PSD_RTOL times the largest makes the correlation-scaled
#: predicted covariance indefinite (not a rounding artefact): an error.
PSD_RTOL = 1e-8


@njit(cache=True)
def _chol_solve_sym(Pp, Bm, X, L):
    """X = Pp^-1 Bm for symmetric PD Pp (n, n), Bm (n, k); False if Pp is not PD
    (a pivot <= PIVOT_RTOL times its diagonal entry counts as not PD)."""
    n = Pp.shape[0]
    _fill2(L, 0.0)
    for j in range(n):
        d = Pp[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > PIVOT_RTOL * Pp[j, j]:
            return False
        L[j, j] = math.sqrt(d)
        for i in range(j + 1, n):
            s = Pp[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    kcols = Bm.shape[1]
    for c in range(kcols):
        for i in range(n):  # forward: L w = b
            s = Bm[i, c]
            for k in range(i):
                s -= L[i, k] * X[k, c]
            X[i, c] = s / L[i, i]
        for i in range(n - 1, -1, -1):  # backward: L' x = w
            s = X[i, c]
            for k in range(i + 1, n):
                s -= L[k, i] * X[k, c]
            X[i, c] = s / L[i, i]
    return True


@njit(cache=True)
def _pinv_solve_sym(Pp, Bm, X):
    """X = G Bm with G a generalised inverse of the symmetric PSD Pp (singular allowed);
    False when Pp is indefinite beyond rounding (PSD_RTOL).

    ``G = S C^+ S`` where ``S = diag(Pp)^-1/2`` over the states with a positive
    predicted variance and ``C = S Pp S`` their correlation matrix; ``C^+`` is its
    eigen pseudo-inverse with cut-off PINV_RCOND. Scaling first makes the cut-off
    independent of the states' units (an angle in rad next to a drift in rad/s).
    States with zero predicted variance (known exactly: a fixed mean, an
    integrated state with no noise yet) get no gain. ``Pp G Pp = Pp``, and the
    RTS gain ``P F' G`` is the same for every generalised inverse on the
    directions the smoother uses (range(F P) lies in range(Pp)).
    """
    n = Pp.shape[0]
    kcols = Bm.shape[1]
    _fill2(X, 0.0)
    idx = np.empty(n, dtype=np.int64)
    dmax = 0.0
    for j in range(n):
        dmax = max(dmax, Pp[j, j])
    na = 0
    for j in range(n):
        if Pp[j, j] < -PSD_RTOL * dmax:
            return False  # a negative variance: not a covariance
        if Pp[j, j] > 0.0:
            idx[na] = j
            na += 1
    if na == 0:
        return True
    sc = np.empty(na)
    for a in range(na):
        sc[a] = 1.0 / math.sqrt(Pp[idx[a], idx[a]])
    C = np.empty((na, na))
    for a in range(na):
        for b in range(na):
            C[a, b] = Pp[idx[a], idx[b]] * sc[a] * sc[b]
    _sym(C)
    w, V = np.linalg.eigh(C)
    wmax = 0.0
    wmin = 0.0
    for e in range(na):
        wmax = max(wmax, w[e])
        wmin = min(wmin, w[e])
    if not wmax > 0.0:
        return True
    if wmin < -PSD_RTOL * wmax:
        return False  # indefinite, not merely singular: a broken covariance
    for e in range(na):
        if not w[e] > PINV_RCOND * wmax:
            continue
        for c in range(kcols):
            t = 0.0
            for a in range(na):
                t += V[a, e] * sc[a] * Bm[idx[a], c]
            t /= w[e]
            for a in range(na):
                X[idx[a], c] += sc[a] * V[a, e] * t
    return True


@njit(cache=True)
def smoother_kernel(
    rowptr,
    cols,
    vals,
    F,
    Q,
    Xs,
    Ps,
    Rr,
    keep_x,
    full,
    xs,
    Pss,
    Ks,
    Pps,
    ro_m,
    ro_v,
    i_offset,
    has_next,
    x_next,
    P_next,
    n_singular,
):
    """RTS backward pass over Xs, Ps (filtered). With has_next, the step after the last one
    is (x_next, P_next), already smoothed (a later segment); i_offset is the global index of
    step 0 (for the phase of periodic models). x_next / P_next receive the smoothed mean and
    covariance of step 0 on return. A singular predicted covariance (ARIMA companions with a
    known mean or integrated states, a rank-deficient Q) takes the pseudo-inverse gain
    (:func:`_pinv_solve_sym`); n_singular[0] is increased by the number of such steps."""
    n_steps, n = Xs.shape
    p = rowptr.shape[0]
    has_ro = ro_m.shape[0] > 0
    if n_steps == 0:
        return -1
    xn = np.empty(n)  # smoothed mean of step k+1
    Pn = np.empty((n, n))  # smoothed covariance of step k+1
    if has_next:
        _cp1(xn, x_next)
        _cp2(Pn, P_next)
        k_start = n_steps - 1
    else:
        _cp1(xn, Xs[n_steps - 1])
        _cp2(Pn, Ps[n_steps - 1])
        k_start = n_steps - 2
        # copies by the element-loop helpers, not slice assignments: a slice assignment
        # compiles numba's shape-check error path with its string formatting (seconds cold)
        if keep_x:
            _cp1(xs[n_steps - 1], xn)
        if full:
            _cp2(Pss[n_steps - 1], Pn)
            _fill2(Ks[n_steps - 1], 0.0)
            _cp2(Pps[n_steps - 1], Ps[n_steps - 1])
        if has_ro:
            _readout(Rr, xn, Pn, ro_m, ro_v, n_steps - 1, Pn)
    Pp = np.empty((n, n))
    K = np.empty((n, n))
    FP = np.empty((n, n))
    Kt = np.empty((n, n))
    L = np.empty((n, n))
    tmp = np.empty((n, n))
    D = np.empty((n, n))
    Fx = np.empty(n)
    xk = np.empty(n)
    Pnw = np.empty((n, n))
    ro_cache = np.empty(max(Rr.shape[0], 1))
    have_gain = False
    # backward steady state: once the gain is reused and the smoothed covariance repeats
    # (to 1e-15 per element, as in the filter), it is frozen until the gain changes
    p_frozen = False
    for k in range(k_start, -1, -1):
        ph = (k + 1 + i_offset) % p
        Pk = Ps[k]
        # reuse the gain when the filtered covariance repeats (steady state), same F
        reuse = have_gain and p == 1
        if reuse:
            for a in range(n):
                for b in range(n):
                    if Pk[a, b] != Ps[k + 1, a, b]:
                        reuse = False
                        break
                if not reuse:
                    break
        if not reuse:
            p_frozen = False
            _F_P_Ft(rowptr[ph], cols[ph], vals[ph], Pk, Q[ph], 1.0, tmp, Pp)
            # K = P F' Pp^-1  <=>  Pp K' = F P
            for i in range(n):
                for b in range(n):
                    FP[i, b] = 0.0
                for t in range(rowptr[ph, i], rowptr[ph, i + 1]):
                    j = cols[ph, t]
                    v = vals[ph, t]
                    for b in range(n):
                        FP[i, b] += v * Pk[j, b]
            if not _chol_solve_sym(Pp, FP, Kt, L):
                for a in range(n):
                    for b in range(n):
                        if not math.isfinite(Pp[a, b]):
                            return k
                if not _pinv_solve_sym(Pp, FP, Kt):
                    return k
                n_singular[0] += 1
            for a in range(n):
                for b in range(n):
                    K[a, b] = Kt[b, a]
            have_gain = True
        # x_k = x_f + K (x_{k+1} - F x_f)
        _F_x(rowptr[ph], cols[ph], vals[ph], Xs[k], Fx)
        _cp1(xk, Xs[k])
        for a in range(n):
            s = 0.0
            for b in range(n):
                s += K[a, b] * (xn[b] - Fx[b])
            xk[a] += s
        if not p_frozen:
            # P_k = P_f + K (P_{k+1} - Pp) K'
            for a in range(n):
                for b in range(n):
                    D[a, b] = Pn[a, b] - Pp[a, b]
            for a in range(n):
                for b in range(n):
                    s = 0.0
                    for c in range(n):
                        s += K[a, c] * D[c, b]
                    tmp[a, b] = s
            for a in range(n):
                for b in range(a, n):
                    s = 0.0
                    for c in range(n):
                        s += tmp[a, c] * K[b, c]
                    Pnw[a, b] = Pk[a, b] + s
                    Pnw[b, a] = Pnw[a, b]
            if reuse and _converged(Pnw, Pn, 1e-15):
                p_frozen = True
                if has_ro:
                    _readout_var(Rr, Pnw, ro_cache)
            Pn, Pnw = Pnw, Pn
        _cp1(xn, xk)
        if keep_x:
            _cp1(xs[k], xk)
        if full:
            _cp2(Pss[k], Pn)
            _cp2(Ks[k], K)
            _cp2(Pps[k], Pp)
        if has_ro:
            if p_frozen:
                _readout_mean(Rr, xn, ro_m, k)
                for r in range(Rr.shape[0]):
                    ro_v[k, r] = ro_cache[r]
            else:
                _readout(Rr, xn, Pn, ro_m, ro_v, k, tmp)
    _cp1(x_next, xn)
    _cp2(P_next, Pn)
    return -1


# ---------------------------------------------------------------------- the first-run notice
# The stream the command line asked to be told on, once, that the kernels are being compiled.
# A list so that the notice is consumed by the first kernel call of the process.
_notice_stream: list[TextIO] = []


def announce_compilation(stream: TextIO | None) -> None:
    """Write one line on ``stream`` before the first kernel call compiles the kernels.

    On the first run after an install numba compiles the kernels (tens of seconds on two
    cores); later runs load them from numba's on-disk cache (``__pycache__`` or
    ``$NUMBA_CACHE_DIR``). The line is written only when that cache has no filter kernel yet,
    and only when a kernel is about to run: a command that stops on bad input first prints its
    one-line error alone. ``None`` cancels a pending notice.
    """
    _notice_stream[:] = [] if stream is None else [stream]


def cache_is_cold(kernel: Any) -> bool:
    """Whether numba's on-disk cache holds nothing yet for the dispatcher ``kernel`` (False
    when this numba has another cache layout: nothing is known)."""
    try:
        index = kernel._cache._cache_file._index_path  # numba private
    except AttributeError:
        return False
    return not os.path.exists(index)


def before_kernel_call(kernel: Any = None) -> None:
    """Called before each kernel call: writes the pending notice if the cache is cold, and
    waits for the kernels being compiled in the background (:mod:`driftkf._background_compile`).

    ``kernel`` is the dispatcher about to run (default :func:`filter_kernel`): its on-disk
    cache is the one tested, so a path that compiles other kernels (the event filter of
    :mod:`._events`) says so on its own first run. A run that compiles in the background
    says so too, whether or not the background process has finished by then.
    """
    if _notice_stream:
        stream = _notice_stream.pop()
        kernel = filter_kernel if kernel is None else kernel
        if _background_compile.running() or cache_is_cold(kernel):
            print(
                "driftkf: compiling numerical kernels (first run only, ~10-20 s)...",
                file=stream,
                flush=True,
            )
    _background_compile.wait()

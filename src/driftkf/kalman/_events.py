"""The Kalman filter and RTS smoother at the rate of the information (private).

In log correction most grid steps carry no measurement: in attitude mode the reference
arrives at ~10 Hz against a 400 Hz gyro, in still mode only still samples are measured. Between
two *events* (steps with at least one finite measurement row, plus the first and last step)
``k`` steps apart the filter only predicts, so one predict with

    F_k = F^k,    Q_k = sum_{i<k} F^i Q F^i'

is exact (:func:`~driftkf.statespace.step_power`, binary doubling; reference jitter gives a few
distinct ``k``).
The update at an event is a sequence of scalar updates of its finite rows (``R`` diagonal:
the same as the joint update), in the expanded Joseph form of :mod:`._kernels`.

The RTS smoother runs over the events only, and the readout ``h' x`` / ``h' P h`` of every
grid step is interpolated exactly from them, without an ``n x n`` matrix per step. A step
``j = e + i`` (``0 < i < k``) inside the gap after event ``e`` (the next event ``e' = e + k``)
only predicts, so with ``g_i = (F^i)' h``, ``q_i = h' Q_i h`` and ``c_{k,i} = F^{k-i} Q_i h``
(:func:`gap_tables`: they depend on ``i`` and ``k`` only, not on the event, so they are
tabulated once per log; every gap is at most :data:`MAX_GAP` steps, a longer one being cut
by empty events):

- filter: mean ``g_i' x_f(e)``, variance ``g_i' P_f(e) g_i + q_i``;
- smoother: with ``u = P_p(e')^- (x_s(e') - x_p(e'))`` and
  ``D = P_p(e')^- (P_s(e') - P_p(e')) P_p(e')^-`` at the next event (``^-`` a generalised
  inverse where ``P_p`` is singular, as the per-step smoother), the RTS recursion through the
  gap gives ``x_s(j) = x_f(j) + P_f(j) (F^{k-i})' u`` and
  ``P_s(j) = P_f(j) + P_f(j) (F^{k-i})' D F^{k-i} P_f(j)``; the readout needs only
  ``v = F^{k-i} P_f(j) h = M g_i + c_{k,i}`` with ``M = F^k P_f(e)``: mean
  ``g_i' x_f(e) + v' u``, variance ``g_i' P_f(e) g_i + q_i + v' D v``. The events
  themselves are smoothed with the same ``u``, ``D`` and ``M``: ``x_s(e) = x_f(e) + M' u``,
  ``P_s(e) = P_f(e) + M' D M`` (the RTS gain ``J_e = P_f(e) F^k' P_p(e')^-1 = M'
  P_p(e')^-1``).

These are the per-step recursions of :func:`driftkf.kalman.batch_filter` and
:func:`driftkf.kalman.rts_smoother` rearranged, not approximations: the results agree to
rounding (tested to 1e-9 relative in ``tests/test_kalman_events.py``). The filter keeps
``x_f`` and ``P_f`` of the events only; per grid step the readout costs ``O(n^2)``.

References
----------
H. E. Rauch, F. Tung, C. T. Striebel, "Maximum likelihood estimates of linear dynamic
systems", AIAA Journal 3(8), 1965 (the smoother).
G. J. Bierman, "Fixed interval smoothing with discrete measurements", Int. J. Control
18(1), 1973 (the smoother in the adjoint form ``x_s = x_f + P_f b`` used between events).
A. Gelb (ed.), *Applied Optimal Estimation*, MIT Press 1974, ch. 4-5 (sequential scalar
updates with a diagonal ``R``; multi-step prediction).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..statespace import power_table
from . import _kernels
from ._kernels import (
    PINV_RCOND,
    PSD_RTOL,
    _chol_solve_sym,
    _F_P_Ft,
    _F_x,
    _update_cov_scalar,
)

__all__ = [
    "sparse_csr",
    "event_steps",
    "step_powers",
    "step_counts",
    "gap_tables",
    "generalised_inverse_factors",
    "predicted_covariances",
    "MAX_GAP",
    "NEEDS_GINV",
    "event_forward",
    "event_smoother",
    "event_readout",
    "compile_kernels",
    "kernel_array",
    "event_end_state",
]


# ------------------------------------------------------------------ F^k and Q_k

#: Longest gap between two events, in grid steps: a longer one gets an empty event (it
#: only predicts) every ``MAX_GAP`` steps. It bounds the gap tables (:func:`gap_tables`:
#: ``MAX_GAP`` powers of ``F``, and at most ``MAX_GAP - 1`` rows per distinct step count);
#: at 400 Hz it is one more event per 1.28 s of a long outage.
MAX_GAP = 512

#: What :func:`event_smoother` returns when an event's predicted covariance is singular and
#: no generalised inverses were given.
NEEDS_GINV = -2


def sparse_csr(F: np.ndarray):
    """Each ``F[phase]`` in CSR form: (rowptr (p, n+1), cols (p, w), vals (p, w)), zero padded.

    Applying ``F`` as its non-zero entries makes ``F P F'`` cost ``2 nnz(F) n`` instead of
    ``2 n^3`` (companion and block-diagonal drift models are mostly zeros).
    """
    p, n, _ = F.shape
    w = max([int(np.count_nonzero(F[k])) for k in range(p)] + [1])
    rowptr = np.zeros((p, n + 1), dtype=np.int64)
    cols = np.zeros((p, w), dtype=np.int64)
    vals = np.zeros((p, w))
    for k in range(p):
        r, c = np.nonzero(F[k])  # row-major order: grouped by row
        cols[k, : r.size], vals[k, : r.size] = c, F[k][r, c]
        rowptr[k, 1:] = np.cumsum(np.bincount(r, minlength=n))
    return rowptr, cols, vals


def event_steps(Z: np.ndarray, max_gap: int | None = None) -> np.ndarray:
    """Grid steps with at least one finite measurement row, plus the first and the last.

    Parameters
    ----------
    Z : ndarray, shape (n_steps, m)
        Measurements per grid step, NaN where missing.
    max_gap : int, optional
        Also every ``max_gap``-th step (an empty event: it only predicts), so that no two
        events are more than ``max_gap`` steps apart.

    Returns
    -------
    ndarray of int64, shape (n_events,)
        Sorted, unique.
    """
    mark = np.isfinite(Z).any(axis=1)
    if mark.size:
        mark[0] = mark[-1] = True
        if max_gap is not None:
            mark[::max_gap] = True
    return np.flatnonzero(mark).astype(np.int64)


def step_counts(events: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct step counts between events and the index of each event's count.

    The first event is ``events[0] + 1`` steps after the prior (``x0``, ``P0`` is the state
    before step 0's predict, as in :func:`driftkf.kalman.batch_filter`).

    Returns
    -------
    counts : ndarray of int64, shape (n_distinct,)
        Sorted.
    kidx : ndarray of int64, shape (n_events,)
    """
    ks = np.diff(np.concatenate([[-1], np.asarray(events, dtype=np.int64)]))
    counts, kidx = np.unique(ks, return_inverse=True)
    return counts.astype(np.int64), kidx.astype(np.int64).reshape(-1)


def step_powers(F1: np.ndarray, Q1: np.ndarray, events: np.ndarray):
    """The predict of each event from the one before: distinct step counts and their powers.

    Returns
    -------
    kidx : ndarray of int64, shape (n_events,)
        Index of each event's step count (:func:`step_counts`) in ``Fk`` / ``Qk``.
    Fk, Qk : ndarray, shape (n_distinct, n, n)
        :func:`~driftkf.statespace.step_power` of each distinct step count.
    """
    counts, kidx = step_counts(events)
    Fk, Qk = power_table(F1, Q1, counts)
    return kidx, Fk, Qk


def gap_tables(F1: np.ndarray, Q1: np.ndarray, h: np.ndarray, counts: np.ndarray, smooth: bool):
    """The readout of the predict-only steps inside a gap, as tables (module notes).

    Parameters
    ----------
    F1, Q1 : ndarray, shape (n, n)
        One step's transition and process noise.
    h : ndarray, shape (n,)
        Readout row.
    counts : ndarray of int64
        The distinct step counts between events (:func:`step_counts`; at most
        :data:`MAX_GAP` each).
    smooth : bool
        Also the smoother's table ``c``.

    Returns
    -------
    G : ndarray, shape (k_max, n)
        ``G[i] = (F^i)' h``, ``i < k_max`` (the longest count).
    qv : ndarray, shape (k_max,)
        ``qv[i] = h' Q_i h``.
    ctab : ndarray, shape (rows, n)
        ``F^{k-i} Q_i h`` for ``i = 1 .. k-1``, the rows of count ``counts[u]`` from
        ``coff[u]`` on (no rows without ``smooth``).
    coff : ndarray of int64, shape (n_distinct,)
    """
    n = F1.shape[0]
    k_max = max(1, int(np.max(counts, initial=1)))
    Fp = np.empty((k_max, n, n))  # F^i
    Fp[0] = np.eye(n)
    for i in range(1, k_max):
        Fp[i] = F1 @ Fp[i - 1]
    G = np.ascontiguousarray(np.einsum("iab,a->ib", Fp, h))
    # h' Q_i h = sum_{l<i} g_l' Q g_l, and Q_i h = sum_{l<i} F^l Q g_l
    qv = np.zeros(k_max)
    np.cumsum(np.einsum("ia,ab,ib->i", G, Q1, G)[:-1], out=qv[1:])
    coff = np.zeros(counts.size, dtype=np.int64)
    if not smooth:
        return G, qv, np.empty((0, n)), coff
    s = np.zeros((k_max, n))
    np.cumsum(np.einsum("lab,bc,lc->la", Fp, Q1, G)[:-1], axis=0, out=s[1:])
    blocks, rows = [], 0
    for u, k in enumerate(counts):
        coff[u] = rows
        if k > 1:
            i = np.arange(1, k)
            blocks.append(np.einsum("iab,ib->ia", Fp[k - i], s[i]))  # F^{k-i} Q_i h
            rows += int(k) - 1
    ctab = np.concatenate(blocks) if blocks else np.empty((0, n))
    return G, qv, ctab, coff


def generalised_inverse_factors(P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Generalised inverses of a stack of predicted covariances, for the smoother's gain, as
    factors ``W`` with ``G = W W'``.

    The rule of the per-step smoother (:func:`driftkf.kalman._kernels._pinv_solve_sym`):
    ``G = S C^+ S`` with ``S = diag(P)^-1/2`` over the states with a positive variance (zero
    elsewhere: a state known exactly gets no gain) and ``C^+`` the eigen pseudo-inverse of
    the correlation matrix ``C = S P S`` of those states, with cut-off ``PINV_RCOND`` times
    its largest eigenvalue; ``W = S V diag(w^-1/2)`` over the eigenpairs ``(w, V)`` kept.
    The smoother applies ``G`` as ``W (W' B)``, projecting on the eigenvectors first as the
    per-step kernel does: ``G`` formed explicitly has entries up to ``1 / PINV_RCOND``
    times those of ``P^-1``'s well-conditioned part, and a product with it loses as many
    digits (500 times the per-step recursion's error on a 19-state ARIMA model of a real
    log). The matrices with the same states of positive variance (usually all of them) go
    through one batched ``eigh``.

    Parameters
    ----------
    P : ndarray, shape (m, n, n)
        Symmetric matrices.

    Returns
    -------
    W : ndarray, shape (m, n, n)
        Zero columns for the eigenvalues cut off, zero rows for the states known exactly.
    valid : ndarray of bool, shape (m,)
        False where ``P`` is not finite or is indefinite beyond rounding (an eigenvalue of
        ``C``, or a variance, below ``-PSD_RTOL`` times the largest): not a covariance.
    """
    P = np.asarray(P, dtype=np.float64)
    n = P.shape[-1]
    W = np.zeros_like(P)
    valid = np.isfinite(P).all(axis=(1, 2))
    diag = np.diagonal(P, axis1=1, axis2=2)
    dmax = np.maximum(np.where(valid[:, None], diag, 0.0).max(axis=1, initial=0.0), 0.0)
    valid &= ~(diag < -PSD_RTOL * dmax[:, None]).any(axis=1)
    active = valid[:, None] & (diag > 0.0)
    patterns, which = np.unique(active, axis=0, return_inverse=True)
    for p, live in enumerate(patterns):
        rows = np.flatnonzero((which.reshape(-1) == p) & valid)
        if rows.size == 0 or not live.any():
            continue  # nothing has a variance: no gain
        Pa = P[np.ix_(rows, live, live)]
        scale = 1.0 / np.sqrt(np.diagonal(Pa, axis1=1, axis2=2))
        C = scale[:, :, None] * Pa * scale[:, None, :]
        w, V = np.linalg.eigh(0.5 * (C + np.swapaxes(C, 1, 2)))
        wmax = w[:, -1]  # ascending
        ok = wmax > 0.0
        valid[rows[ok & (w[:, 0] < -PSD_RTOL * wmax)]] = False
        keep = (w > PINV_RCOND * wmax[:, None]) & ok[:, None]
        root = np.sqrt(np.divide(1.0, w, out=np.zeros_like(w), where=keep))
        # the live states' rows, their eigenvectors' columns (the first live.sum() of n)
        Wa = np.zeros((rows.size, int(live.sum()), n))
        Wa[:, :, : w.shape[1]] = scale[:, :, None] * V * root[:, None, :]
        W[np.ix_(rows, live, np.arange(n))] = Wa
    W[~valid] = 0.0
    return W, valid


@njit(cache=True)
def predicted_covariances(rowptr, cols, vals, Qk, kidx, Pf, out):
    """``out[e] = F^k P_f(e - 1) F^k' + Q_k`` for every event after the first: the matrices
    :func:`event_smoother` inverts, by the same arithmetic (its generalised inverses must
    be those of its own matrices: they are ill-conditioned by definition). Compiled only
    when a log needs them."""
    n = Pf.shape[1]
    tmp = np.empty((n, n))
    for e in range(1, Pf.shape[0]):
        q = kidx[e]
        _F_P_Ft(rowptr[q], cols[q], vals[q], Pf[e - 1], Qk[q], 1.0, tmp, out[e])


def kernel_array(a):
    """``a`` as a writable C-contiguous float64 copy: numba compiles a kernel once per array
    layout and again for read-only views (``np.diag``), and :func:`compile_kernels` compiles
    the C-contiguous writable one."""
    return np.array(a, dtype=np.float64, order="C")


# ------------------------------------------------------------------ sparse helpers


@njit(cache=True)
def _F_M(rowptr, cols, vals, M, out):
    """out = F M with F in CSR form."""
    n = M.shape[0]
    for i in range(n):
        for b in range(n):
            out[i, b] = 0.0
        for t in range(rowptr[i], rowptr[i + 1]):
            j = cols[t]
            v = vals[t]
            for b in range(n):
                out[i, b] += v * M[j, b]


@njit(cache=True)
def _quad(h, P):
    """h' P h."""
    n = h.shape[0]
    v = 0.0
    for a in range(n):
        t = 0.0
        for b in range(n):
            t += P[a, b] * h[b]
        v += h[a] * t
    return v


@njit(cache=True)
def _dot(a, b):
    s = 0.0
    for i in range(a.shape[0]):
        s += a[i] * b[i]
    return s


# ------------------------------------------------------------------ the forward pass


@njit(cache=True)
def _update_event(x, P, z, Hm, r, Pn, kvec, avec, Sinv):
    """Sequential scalar updates of (x, P) with the finite entries of ``z``; False when an
    innovation variance is not positive."""
    n = x.shape[0]
    for c in range(z.shape[0]):
        zc = z[c]
        if math.isnan(zc):
            continue
        h = Hm[c]
        y = zc
        for a in range(n):
            y -= h[a] * x[a]
        if math.isnan(_update_cov_scalar(P, h, r[c], Pn, kvec, Sinv, avec)):
            return False
        for a in range(n):
            x[a] += kvec[a] * y
            for b in range(n):
                P[a, b] = Pn[a, b]
    return True


@njit(cache=True)
def event_forward(
    rowptr,
    cols,
    vals,
    Qk,
    kidx,
    Z,
    Hm,
    r,
    x0,
    P0,
    rec,
    xs_keep,
    Ps_keep,
    events,
    G,
    qv,
    ro_m,
    ro_v,
):
    """Kalman filter over the events only.

    Event ``e`` is predicted from the one before with ``F^k`` (``rowptr[u], cols[u],
    vals[u]``: the CSR form of ``Fk[u]``, ``u = kidx[e]``) and ``Qk[u]``, then updated with
    the finite entries of ``Z[e]`` one row at a time (``Hm`` rows, variances ``r``). The
    filtered state (and covariance, when ``Ps_keep`` has rows) of event ``e`` goes to row
    ``rec[e]`` of ``xs_keep`` when ``rec[e] >= 0``. When ``ro_m`` has entries, the filtered
    readout ``h' x`` / ``h' P h`` of every grid step from ``events[0]`` to ``events[-1]`` is
    written to ``ro_m`` / ``ro_v`` (``G``, ``qv``: :func:`gap_tables`, ``h = G[0]``).

    Returns
    -------
    int
        -1 on success, else the event where an innovation variance was not positive.
    """
    n = x0.shape[0]
    n_ev = kidx.shape[0]
    x = x0.copy()
    P = P0.copy()
    xn = np.empty(n)
    tmp = np.empty((n, n))
    Pn = np.empty((n, n))
    kvec = np.empty(n)
    avec = np.empty(n)
    Sinv = np.empty((1, 1))
    readout = ro_m.shape[0] > 0
    keep_P = Ps_keep.shape[0] > 0
    for e in range(n_ev):
        u = kidx[e]
        _F_x(rowptr[u], cols[u], vals[u], x, xn)
        for a in range(n):
            x[a] = xn[a]
        _F_P_Ft(rowptr[u], cols[u], vals[u], P, Qk[u], 1.0, tmp, Pn)
        for a in range(n):
            for b in range(n):
                P[a, b] = Pn[a, b]
        if not _update_event(x, P, Z[e], Hm, r, Pn, kvec, avec, Sinv):
            return e
        if rec[e] >= 0:
            for a in range(n):
                xs_keep[rec[e], a] = x[a]
            if keep_P:
                for a in range(n):
                    for b in range(n):
                        Ps_keep[rec[e], a, b] = P[a, b]
        if readout:
            j = events[e]
            ro_m[j] = _dot(G[0], x)
            ro_v[j] = _quad(G[0], P)
            if e + 1 < n_ev:  # the predict-only steps up to the next event
                for i in range(1, events[e + 1] - j):
                    g = G[i]
                    ro_m[j + i] = _dot(g, x)
                    ro_v[j + i] = _quad(g, P) + qv[i]
    return -1


# ------------------------------------------------------------------ the smoother


@njit(cache=True)
def _adjoint(Pp, d, Dm, W, u, D, L, X, Xt, col, colx):
    """u = G d and D = G Dm G with G the inverse of Pp by Cholesky when Pp is positive
    definite, else ``G = W W'`` (``W`` its generalised inverse's factor,
    :func:`generalised_inverse_factors`, applied as ``W (W' B)``) when ``W`` has rows.
    Returns False when Pp is not positive definite and no ``W`` is given."""
    n = Pp.shape[0]
    if _chol_solve_sym(Pp, Dm, X, L):
        for a in range(n):
            col[a, 0] = d[a]
        _chol_solve_sym(Pp, col, colx, L)
        for a in range(n):
            u[a] = colx[a, 0]
        for a in range(n):  # X' = Dm G
            for b in range(n):
                Xt[a, b] = X[b, a]
        _chol_solve_sym(Pp, Xt, D, L)
    elif W.shape[0] > 0:
        # the Cholesky factor failed: L is free to hold the projections W' B
        for a in range(n):
            col[a, 0] = d[a]
        _apply_factored(W, col, L, colx)
        for a in range(n):
            u[a] = colx[a, 0]
        _apply_factored(W, Dm, L, X)  # X = G Dm
        for a in range(n):  # X' = Dm G
            for b in range(n):
                Xt[a, b] = X[b, a]
        _apply_factored(W, Xt, L, D)  # D = G Dm G
    else:
        return False
    for a in range(n):  # symmetric up to rounding
        for b in range(a + 1, n):
            v = 0.5 * (D[a, b] + D[b, a])
            D[a, b] = v
            D[b, a] = v
    return True


@njit(cache=True)
def _apply_factored(W, B, Y, out):
    """out = W (W' B), through Y = W' B: the projection on the kept eigenvectors first."""
    n, k = B.shape
    for a in range(n):
        for b in range(k):
            t = 0.0
            for c in range(n):
                t += W[c, a] * B[c, b]
            Y[a, b] = t
    for a in range(n):
        for b in range(k):
            t = 0.0
            for c in range(n):
                t += W[a, c] * Y[c, b]
            out[a, b] = t


@njit(cache=True)
def event_smoother(rowptr, cols, vals, Qk, kidx, events, xf, Pf, G, qv, ctab, coff, Wg, sm, sv):
    """RTS smoother over the events and the smoothed readout of every grid step.

    ``xf`` / ``Pf``: the filtered states and covariances of every event
    (:func:`event_forward` with ``rec = arange(n_events)``); ``G``, ``qv``, ``ctab``,
    ``coff``: :func:`gap_tables` (``h = G[0]``); the other arguments as for
    :func:`event_forward`. Writes ``h' x_s`` and ``h' P_s h`` of every grid step from
    ``events[0]`` to ``events[-1]`` to ``sm`` / ``sv``. The gain at an event whose
    predicted covariance is not positive definite takes its generalised inverse from the
    factor ``Wg[e]`` (:func:`generalised_inverse_factors`); with an empty ``Wg`` the
    smoother stops there. Computing those in numpy only when needed keeps LAPACK's
    eigensolver out of the compiled kernel: compiling it cost a second on every first run.

    Returns
    -------
    int
        -1 on success, :data:`NEEDS_GINV` when an event needs ``Wg`` and none was given.
    """
    n_ev, n = xf.shape
    if n_ev == 0:
        return -1
    h = G[0]
    xs = xf[n_ev - 1].copy()
    Ps = Pf[n_ev - 1].copy()
    sm[events[n_ev - 1]] = _dot(h, xs)
    sv[events[n_ev - 1]] = _quad(h, Ps)
    xp = np.empty(n)
    Pp = np.empty((n, n))
    M = np.empty((n, n))
    d = np.empty(n)
    Dm = np.empty((n, n))
    u = np.empty(n)
    D = np.empty((n, n))
    L = np.empty((n, n))
    X = np.empty((n, n))
    Xt = np.empty((n, n))
    col = np.empty((n, 1))
    colx = np.empty((n, 1))
    tmp = np.empty((n, n))
    v = np.empty(n)
    Mu = np.empty(n)
    no_factor = np.empty((0, n))
    for e in range(n_ev - 2, -1, -1):
        q = kidx[e + 1]
        # the prediction of event e + 1 from event e, and its smoothed correction
        _F_x(rowptr[q], cols[q], vals[q], xf[e], xp)
        _F_P_Ft(rowptr[q], cols[q], vals[q], Pf[e], Qk[q], 1.0, tmp, Pp)
        for a in range(n):
            d[a] = xs[a] - xp[a]
            for c in range(n):
                Dm[a, c] = Ps[a, c] - Pp[a, c]
        We = Wg[e + 1] if Wg.shape[0] > 0 else no_factor
        if not _adjoint(Pp, d, Dm, We, u, D, L, X, Xt, col, colx):
            return NEEDS_GINV
        _F_M(rowptr[q], cols[q], vals[q], Pf[e], M)  # M = F^k P_f(e)
        # the gap: step j = e + i has v = F^{k-i} P_f(j) h = M g_i + c_{k,i}
        j0 = events[e]
        base = coff[q] - 1
        for i in range(1, events[e + 1] - j0):
            g = G[i]
            c_ki = ctab[base + i]
            for a in range(n):
                t = c_ki[a]
                for c in range(n):
                    t += M[a, c] * g[c]
                v[a] = t
            sm[j0 + i] = _dot(g, xf[e]) + _dot(v, u)
            sv[j0 + i] = _quad(g, Pf[e]) + qv[i] + _quad(v, D)
        # event e: x_s = x_f + M' u, P_s = P_f + M' D M
        for a in range(n):
            s = 0.0
            for c in range(n):
                s += M[c, a] * u[c]
            Mu[a] = s
        for a in range(n):  # tmp = D M
            for c in range(n):
                s = 0.0
                for t in range(n):
                    s += D[a, t] * M[t, c]
                tmp[a, c] = s
        for a in range(n):
            xs[a] = xf[e, a] + Mu[a]
            for c in range(a, n):
                s = 0.0
                for t in range(n):
                    s += M[t, a] * tmp[t, c]
                v_ac = Pf[e, a, c] + s
                Ps[a, c] = v_ac
                Ps[c, a] = v_ac
        sm[j0] = _dot(h, xs)
        sv[j0] = _quad(h, Ps)
    return -1


# ------------------------------------------------------------------ the driver


def event_readout(F1, Q1, H, r, x0, P0, Z, h, smooth):
    """Filtered or smoothed ``h' x`` and ``h' P h`` at every step of a time-invariant model.

    The same numbers as :func:`driftkf.kalman.batch_filter` (and
    :func:`driftkf.kalman.rts_smoother`) with ``store="readout"`` on every step, computed
    from the events only (module notes).

    Parameters
    ----------
    F1, Q1 : ndarray, shape (n, n)
        Transition and process noise of one step.
    H : ndarray, shape (m, n)
    r : ndarray, shape (m,)
        Measurement variances (``R`` is diagonal).
    x0 : ndarray, shape (n,)
        State before step 0's predict.
    P0 : ndarray, shape (n, n)
    Z : ndarray, shape (n_steps, m)
        Measurements, NaN where missing.
    h : ndarray, shape (n,)
        Readout row.
    smooth : bool

    Returns
    -------
    mean, var : ndarray, shape (n_steps,)
    status : tuple (str, int) or None
        ``("filter", grid step)`` where an innovation variance was not positive,
        ``("smoother", grid step)`` where a predicted covariance was not finite or was
        indefinite, else None.
    """
    n_steps, m = Z.shape
    n = F1.shape[0]
    mean = np.empty(n_steps)
    var = np.empty(n_steps)
    if n_steps == 0:
        return mean, var, None
    F1 = np.ascontiguousarray(F1, dtype=np.float64)
    Q1 = np.ascontiguousarray(Q1, dtype=np.float64)
    h = np.ascontiguousarray(h, dtype=np.float64)
    events = event_steps(Z, MAX_GAP)
    counts, kidx = step_counts(events)  # once: the powers and the gap tables share them
    Fk, Qk = power_table(F1, Q1, counts)
    rowptr, cols, vals = sparse_csr(Fk)
    G, qv, ctab, coff = gap_tables(F1, Q1, h, counts, smooth)
    Ze = np.ascontiguousarray(Z[events])
    n_keep = events.size if smooth else 0
    xs_keep = np.empty((n_keep, n))
    Ps_keep = np.empty((n_keep, n, n))
    rec = np.arange(events.size, dtype=np.int64) if smooth else np.full(events.size, -1)
    _kernels.before_kernel_call(event_forward)
    status = event_forward(
        rowptr,
        cols,
        vals,
        Qk,
        kidx,
        Ze,
        kernel_array(H),
        kernel_array(r),
        kernel_array(x0),
        kernel_array(P0),
        rec,
        xs_keep,
        Ps_keep,
        events,
        G,
        qv,
        np.empty(0) if smooth else mean,
        np.empty(0) if smooth else var,
    )
    if status >= 0:
        return mean, var, ("filter", int(events[status]))
    if smooth:
        smoother_args = (rowptr, cols, vals, Qk, kidx, events, xs_keep, Ps_keep, G, qv, ctab, coff)
        status = event_smoother(*smoother_args, np.empty((0, n, n)), mean, var)
        if status == NEEDS_GINV:  # a singular predicted covariance: again, with the inverses
            Pp = np.zeros_like(Ps_keep)
            predicted_covariances(rowptr, cols, vals, Qk, kidx, Ps_keep, Pp)
            Wg, valid = generalised_inverse_factors(Pp)
            if not valid.all():  # the last one: where the backward pass would stop
                return mean, var, ("smoother", int(events[np.flatnonzero(~valid)[-1]]))
            event_smoother(*smoother_args, Wg, mean, var)
    return mean, var, None


def event_end_state(F1, Q1, H, r, x0, P0, Z):
    """Filtered state and covariance after the last row of ``Z`` (the forward pass only).

    Parameters as for :func:`event_readout`; every row is an event (a NaN row only
    predicts).

    Returns
    -------
    x : ndarray, shape (n,)
    P : ndarray, shape (n, n)
    failed : int or None
        The step where an innovation variance was not positive, else None.
    """
    n_steps = Z.shape[0]
    n = F1.shape[0]
    F1 = np.ascontiguousarray(F1, dtype=np.float64)
    Q1 = np.ascontiguousarray(Q1, dtype=np.float64)
    events = np.arange(n_steps, dtype=np.int64)
    kidx, Fk, Qk = step_powers(F1, Q1, events)
    rowptr, cols, vals = sparse_csr(Fk)
    rec = np.full(n_steps, -1, dtype=np.int64)
    rec[-1] = 0
    x = np.empty((1, n))
    P = np.empty((1, n, n))
    no_readout = np.empty(0)
    _kernels.before_kernel_call(event_forward)
    status = event_forward(
        rowptr,
        cols,
        vals,
        Qk,
        kidx,
        np.ascontiguousarray(Z, dtype=np.float64),
        kernel_array(H),
        kernel_array(r),
        kernel_array(x0),
        kernel_array(P0),
        rec,
        x,
        P,
        events,
        np.empty((0, n)),  # no readout: no gap tables
        np.empty(0),
        no_readout,
        no_readout,
    )
    return x[0], P[0], (int(status) if status >= 0 else None)


def compile_kernels(smooth: bool = True) -> None:
    """Run the event filter (and the smoother) once on a two-state toy model: numba compiles
    (or loads) them for the argument types :func:`event_readout` builds, whatever its inputs
    (:mod:`driftkf._background_compile`)."""
    F = np.array([[1.0, 1e-3], [0.0, 0.99]])
    Z = np.full((12, 2), np.nan)
    Z[::3, 0] = 0.0
    Z[:4, 1] = 0.0
    H, r, h = np.eye(2), np.full(2, 1e-4), np.array([0.0, 1.0])
    event_readout(F, np.diag([1e-8, 1e-6]), H, r, np.zeros(2), np.eye(2), Z, h, smooth)

"""The Kalman filter and fixed-interval smoother at the rate of the information (private).

In log correction most grid steps carry no measurement: in attitude mode the reference
arrives at ~10 Hz against a 400 Hz gyro, in still mode only still samples are measured. Between
two *events* (steps with at least one finite measurement row, plus the first and last step)
``k`` steps apart the filter only predicts, so one predict with

    F_k = F^k,    Q_k = sum_{i<k} F^i Q F^i'

is exact (:func:`~driftkf.statespace.step_power`, binary doubling; reference jitter gives a few
distinct ``k``).
The update at an event is a sequence of scalar updates of its finite rows (``R`` diagonal:
the same as the joint update), in the expanded Joseph form of :mod:`._kernels`.

The smoother runs over the events only, and the readout ``h' x`` / ``h' P h`` of every
grid step is interpolated exactly from them, without an ``n x n`` matrix per step. A step
``j = e + i`` (``0 < i < k``) inside the gap after event ``e`` (the next event ``e' = e + k``)
only predicts, so with ``g_i = (F^i)' h``, ``q_i = h' Q_i h`` and ``c_{k,i} = F^{k-i} Q_i h``
(:func:`gap_tables`: they depend on ``i`` and ``k`` only, not on the event, so they are
tabulated once per log; every gap is at most :data:`MAX_GAP` steps, a longer one being cut
by empty events):

- filter: mean ``g_i' x_f(e)``, variance ``g_i' P_f(e) g_i + q_i``;
- smoother, in the modified Bryson-Frazier form (no covariance is inverted): backward from
  the last event, the adjoint after event ``e``'s updates is ``lam+(e) = F^k' lam~(e')``,
  ``Lam+(e) = F^k' Lam~(e') F^k`` (zero after the last event), and undoing ``e``'s scalar
  updates (:func:`_undo_update`, the last one first) gives the adjoint before them,
  ``lam~(e)``, ``Lam~(e)``. The event: ``x_s(e) = x_f(e) - P_f(e) lam+(e)``,
  ``P_s(e) = P_f(e) - P_f(e) Lam+(e) P_f(e)``. Inside the gap the adjoint is
  ``(F^{k-i})' lam~(e')``, so the readout needs only ``v = F^{k-i} P_f(j) h = M g_i +
  c_{k,i}`` with ``M = F^k P_f(e)``: mean ``g_i' x_f(e) - v' lam~(e')``, variance
  ``g_i' P_f(e) g_i + q_i - v' Lam~(e') v``.

These are the per-step recursions of :func:`driftkf.kalman.batch_filter` and of a
fixed-interval smoother rearranged, not approximations: the results agree to rounding with
:func:`driftkf.kalman.batch_filter` and :func:`driftkf.kalman.rts_smoother` where the RTS
gain is well-conditioned, and with a per-step Bryson-Frazier smoother everywhere (tested to
1e-9 relative in ``tests/test_kalman_events.py``). The RTS form inverts the predicted
covariance, which companion models with a rank-one ``Q`` make nearly singular; the
Bryson-Frazier form needs only the gains the filter computed. Where the powers ``F^k``
themselves lose digits (:func:`power_table_error`), every step is made an event
(:func:`event_plan`).
The filter keeps ``x_f``, ``P_f`` and the updates' gains of the events only; per grid step
the readout costs ``O(n^2)``.

References
----------
H. E. Rauch, F. Tung, C. T. Striebel, "Maximum likelihood estimates of linear dynamic
systems", AIAA Journal 3(8), 1965 (the per-step path's smoother).
G. J. Bierman, "Fixed interval smoothing with discrete measurements", Int. J. Control
18(1), 1973 (the modified Bryson-Frazier smoother: the adjoint form used here).
A. Gelb (ed.), *Applied Optimal Estimation*, MIT Press 1974, ch. 4-5 (sequential scalar
updates with a diagonal ``R``; multi-step prediction).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import scipy.linalg
from numba import njit

from ..statespace import power_table
from . import _kernels
from ._kernels import _F_P_Ft, _F_x, _update_cov_scalar

__all__ = [
    "sparse_csr",
    "event_steps",
    "EventPlan",
    "event_plan",
    "power_table_error",
    "POWER_RTOL",
    "step_counts",
    "gap_tables",
    "MAX_GAP",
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


#: Largest :func:`power_table_error` the event path accepts. The filter's relative error
#: follows the powers' (6.7e-10 against 7.9e-10 on an AR(12) model whose roots all have
#: radius 0.8; under 1e-13 on the near-normal models of the tests), so this keeps the event
#: path within the 1e-9 of the per-step recursion with a margin of 100.
POWER_RTOL = 1e-11


def power_table_error(
    F1: np.ndarray, Q1: np.ndarray, counts: np.ndarray, Fk: np.ndarray, Qk: np.ndarray
) -> float:
    """How far the doubled powers ``(F^k, Q_k)`` of ``counts`` are from ``k`` single steps.

    The largest entry of the difference, relative to the largest entry of the power, over
    every count, after a diagonal similarity that balances ``F`` (LAPACK's ``gebal``: the
    states' units do not matter). Small (1e-15) where ``F`` is close to normal; a strongly
    non-normal ``F`` (a companion matrix whose roots cluster near the unit circle) has
    powers with entries far larger than the power of its largest root, whose rounding the
    doubling and the step-by-step product make differently: then the event path loses
    digits the per-step recursion keeps. One product per step up to ``max(counts)``.

    Parameters
    ----------
    F1, Q1 : ndarray, shape (n, n)
    counts : ndarray of int64, shape (n_distinct,)
        Sorted step counts (:func:`step_counts`).
    Fk, Qk : ndarray, shape (n_distinct, n, n)
        :func:`~driftkf.statespace.power_table` of ``counts``.

    Returns
    -------
    float
    """
    _, (d, _) = scipy.linalg.matrix_balance(F1, permute=False, separate=True)
    Fb, Qb = F1 * (d[None, :] / d[:, None]), Q1 / np.outer(d, d)
    Fkb, Qkb = Fk * (d[None, None, :] / d[None, :, None]), Qk / np.outer(d, d)[None]
    worst = 0.0
    P, S = np.eye(F1.shape[0]), np.zeros_like(Fb)
    step = 0
    for u, k in enumerate(np.asarray(counts, dtype=np.int64)):
        while step < k:
            P, S, step = Fb @ P, Fb @ S @ Fb.T + Qb, step + 1
        for got, want in ((Fkb[u], P), (Qkb[u], S)):
            size = np.abs(want).max()
            if size > 0.0:
                worst = max(worst, float(np.abs(got - want).max() / size))
    return worst


class EventPlan(NamedTuple):
    """The events of a log and the predicts between them (:func:`event_plan`)."""

    #: Sorted grid steps of the events.
    events: np.ndarray
    #: The distinct step counts between events (:func:`step_counts`).
    counts: np.ndarray
    #: Index of each event's count in ``counts``, ``Fk``, ``Qk``.
    kidx: np.ndarray
    #: :func:`~driftkf.statespace.power_table` of ``counts``, shape (n_distinct, n, n).
    Fk: np.ndarray
    Qk: np.ndarray


def event_plan(F1: np.ndarray, Q1: np.ndarray, events: np.ndarray) -> EventPlan:
    """The predict of each event from the one before: step counts and their powers.

    Where the doubled powers lose digits (:func:`power_table_error` above
    :data:`POWER_RTOL`: a strongly non-normal ``F``), every step from 0 to the last event is
    made an event instead: the filter then predicts one step at a time, as the per-step
    recursion does, and its results are that recursion's. The check costs one product per
    step up to the longest count (at most :data:`MAX_GAP`).

    Parameters
    ----------
    F1, Q1 : ndarray, shape (n, n)
    events : ndarray of int64
        Sorted grid steps with a measurement (:func:`event_steps`).

    Returns
    -------
    EventPlan
    """
    events = np.asarray(events, dtype=np.int64)
    counts, kidx = step_counts(events)
    Fk, Qk = power_table(F1, Q1, counts)
    if events.size == 0:
        return EventPlan(events, counts, kidx, Fk, Qk)
    if counts[-1] <= MAX_GAP:
        error = power_table_error(F1, Q1, counts, Fk, Qk)
    else:  # longer gaps (validation's): every count up to MAX_GAP stands for them, as a
        # non-normal F's powers grow, and lose their digits, in its first steps (within 60
        # steps on the AR(12) models of the tests)
        probe = np.arange(1, MAX_GAP + 1)
        error = power_table_error(F1, Q1, probe, *power_table(F1, Q1, probe))
    if error > POWER_RTOL:
        events = np.arange(events[-1] + 1, dtype=np.int64)
        counts, kidx = step_counts(events)
        Fk, Qk = power_table(F1, Q1, counts)
    return EventPlan(events, counts, kidx, Fk, Qk)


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
def _update_event(x, P, z, Hm, r, Pn, kvec, avec, Sinv, Kr, sr):
    """Sequential scalar updates of (x, P) with the finite entries of ``z``; False when an
    innovation variance is not positive. Row ``c``'s gain goes to ``Kr[c]`` and its
    ``(nu / S, 1 / S)`` (innovation over its variance, inverse variance) to ``sr[c]``: what
    the smoother needs to undo the update."""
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
            Kr[c, a] = kvec[a]
            for b in range(n):
                P[a, b] = Pn[a, b]
        sr[c, 0] = y * Sinv[0, 0]
        sr[c, 1] = Sinv[0, 0]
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
    K_keep,
    s_keep,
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
    filtered state (and covariance, when ``Ps_keep`` has rows, with its updates' gains and
    innovations in ``K_keep`` (.., m, n) and ``s_keep`` (.., m, 2), :func:`_update_event`)
    of event ``e`` goes to row ``rec[e]`` of ``xs_keep`` when ``rec[e] >= 0``. When ``ro_m``
    has entries, the filtered readout ``h' x`` / ``h' P h`` of every grid step from
    ``events[0]`` to ``events[-1]`` is written to ``ro_m`` / ``ro_v`` (``G``, ``qv``:
    :func:`gap_tables`, ``h = G[0]``).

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
    m = Hm.shape[0]
    K_scratch = np.empty((m, n))
    s_scratch = np.empty((m, 2))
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
        if keep_P and rec[e] >= 0:
            Kr, sr = K_keep[rec[e]], s_keep[rec[e]]
        else:
            Kr, sr = K_scratch, s_scratch
        if not _update_event(x, P, Z[e], Hm, r, Pn, kvec, avec, Sinv, Kr, sr):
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
def _undo_update(lam, Lam, h, K, nu_s, s_inv, t):
    """The adjoint before one scalar update from the one after it (Bierman 1973):
    ``lam <- A' lam - h nu / S`` and ``Lam <- A' Lam A + h h' / S`` with ``A = I - K h'``,
    ``Lam`` rank-two corrected in ``O(n^2)`` (``t``: scratch)."""
    n = lam.shape[0]
    kl = _dot(K, lam)
    for a in range(n):
        lam[a] -= h[a] * (kl + nu_s)
    for a in range(n):  # t = Lam K
        v = 0.0
        for b in range(n):
            v += Lam[a, b] * K[b]
        t[a] = v
    w = _dot(K, t) + s_inv
    for a in range(n):  # A' Lam A = Lam - h t' - t h' + (K' Lam K) h h'
        for b in range(a, n):
            v = Lam[a, b] - h[a] * t[b] - t[a] * h[b] + w * h[a] * h[b]
            Lam[a, b] = v
            Lam[b, a] = v


@njit(cache=True)
def event_smoother(
    rowptr,
    cols,
    vals,
    rowptr_t,
    cols_t,
    vals_t,
    kidx,
    events,
    Z,
    Hm,
    xf,
    Pf,
    K_keep,
    s_keep,
    G,
    qv,
    ctab,
    coff,
    sm,
    sv,
):
    """Fixed-interval smoother over the events (the modified Bryson-Frazier form: no
    covariance is inverted) and the smoothed readout of every grid step.

    ``xf``, ``Pf``, ``K_keep``, ``s_keep``: the filtered states and covariances of every event
    and its updates' gains and innovations (:func:`event_forward` with ``rec =
    arange(n_events)``); ``rowptr_t``, ``cols_t``, ``vals_t``: the CSR form of each
    ``(F^k)'``; ``G``, ``qv``, ``ctab``, ``coff``: :func:`gap_tables` (``h = G[0]``); the
    other arguments as for :func:`event_forward`. Writes ``h' x_s`` and ``h' P_s h`` of every
    grid step from ``events[0]`` to ``events[-1]`` to ``sm`` / ``sv``.

    Returns
    -------
    int
        -1 on success, else the event whose smoothed variance is not finite.
    """
    n_ev, n = xf.shape
    m = Hm.shape[0]
    h = G[0]
    lam = np.zeros(n)  # the adjoint after event e's updates: lam+ (module notes)
    Lam = np.zeros((n, n))
    lam_n = np.zeros(n)  # ... and before event e + 1's: lam~
    Lam_n = np.zeros((n, n))
    zero = np.zeros((n, n))
    M = np.empty((n, n))
    tmp = np.empty((n, n))
    a_ = np.empty(n)
    v = np.empty(n)
    for e in range(n_ev - 1, -1, -1):
        j0 = events[e]
        if e + 1 < n_ev:
            q = kidx[e + 1]
            _F_x(rowptr_t[q], cols_t[q], vals_t[q], lam_n, lam)  # lam+ = F^k' lam~
            _F_P_Ft(rowptr_t[q], cols_t[q], vals_t[q], Lam_n, zero, 1.0, tmp, Lam)
            if events[e + 1] - j0 > 1:
                # the gap: step j = e + i has v = F^{k-i} P_f(j) h = M g_i + c_{k,i}
                _F_M(rowptr[q], cols[q], vals[q], Pf[e], M)  # M = F^k P_f(e)
                base = coff[q] - 1
                for i in range(1, events[e + 1] - j0):
                    g = G[i]
                    c_ki = ctab[base + i]
                    for a in range(n):
                        t = c_ki[a]
                        for c in range(n):
                            t += M[a, c] * g[c]
                        v[a] = t
                    sm[j0 + i] = _dot(g, xf[e]) - _dot(v, lam_n)
                    sv[j0 + i] = _quad(g, Pf[e]) + qv[i] - _quad(v, Lam_n)
        # event e: x_s = x_f - P_f lam+, P_s = P_f - P_f Lam+ P_f
        for a in range(n):
            t = 0.0
            for c in range(n):
                t += Pf[e, a, c] * h[c]
            a_[a] = t
        sm[j0] = _dot(h, xf[e]) - _dot(a_, lam)
        sv[j0] = _dot(h, a_) - _quad(a_, Lam)
        if not math.isfinite(sv[j0]):
            return e
        # lam~ of event e: its scalar updates undone, the last first
        for a in range(n):
            lam_n[a] = lam[a]
            for c in range(n):
                Lam_n[a, c] = Lam[a, c]
        for c in range(m - 1, -1, -1):
            if not math.isnan(Z[e, c]):
                _undo_update(lam_n, Lam_n, Hm[c], K_keep[e, c], s_keep[e, c, 0], s_keep[e, c, 1], v)
    return -1


# ------------------------------------------------------------------ the driver


def event_readout(F1, Q1, H, r, x0, P0, Z, h, smooth, plan=None):
    """Filtered or smoothed ``h' x`` and ``h' P h`` at every step of a time-invariant model.

    The same numbers as :func:`driftkf.kalman.batch_filter` (and a fixed-interval
    smoother: :func:`driftkf.kalman.rts_smoother` to rounding, where its gains are
    well-conditioned) with ``store="readout"`` on every step, computed from the events only
    (module notes).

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
    plan : EventPlan, optional
        :func:`event_plan` of ``event_steps(Z, MAX_GAP)``, when the caller has it.

    Returns
    -------
    mean, var : ndarray, shape (n_steps,)
    status : tuple (str, int) or None
        ``("filter", grid step)`` where an innovation variance was not positive,
        ``("smoother", grid step)`` where a smoothed variance was not finite, else None.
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
    if plan is None:
        plan = event_plan(F1, Q1, event_steps(Z, MAX_GAP))
    events, counts, kidx, Fk, Qk = plan  # the powers and the gap tables share the counts
    rowptr, cols, vals = sparse_csr(Fk)
    G, qv, ctab, coff = gap_tables(F1, Q1, h, counts, smooth)
    Ze = np.ascontiguousarray(Z[events])
    n_keep = events.size if smooth else 0
    xs_keep = np.empty((n_keep, n))
    Ps_keep = np.empty((n_keep, n, n))
    K_keep = np.empty((n_keep, m, n))
    s_keep = np.empty((n_keep, m, 2))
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
        K_keep,
        s_keep,
        events,
        G,
        qv,
        np.empty(0) if smooth else mean,
        np.empty(0) if smooth else var,
    )
    if status >= 0:
        return mean, var, ("filter", int(events[status]))
    if smooth:
        rowptr_t, cols_t, vals_t = sparse_csr(np.ascontiguousarray(np.swapaxes(Fk, 1, 2)))
        status = event_smoother(
            rowptr,
            cols,
            vals,
            rowptr_t,
            cols_t,
            vals_t,
            kidx,
            events,
            Ze,
            kernel_array(H),
            xs_keep,
            Ps_keep,
            K_keep,
            s_keep,
            G,
            qv,
            ctab,
            coff,
            mean,
            var,
        )
        if status >= 0:
            return mean, var, ("smoother", int(events[status]))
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
    _, _, kidx, Fk, Qk = event_plan(F1, Q1, events)  # one-step predicts: exact powers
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
        np.empty((1, Z.shape[1], n)),  # the last update's gains land here, unused: no smoother
        np.empty((1, Z.shape[1], 2)),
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

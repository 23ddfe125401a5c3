"""Drift models as extra states of someone else's filterpy filter.

:func:`augment` takes a filterpy ``KalmanFilter``, ``ExtendedKalmanFilter``
or ``UnscentedKalmanFilter`` (the *host*) and one drift model per gyro axis,
and returns a new filter of the same kind whose state is ``[host; drift_0;
drift_1; ...]`` (filterpy fixes the dimension at construction, so the host
itself is left untouched), plus an :class:`AugmentIndex` saying where each
block lives.

The coupling itself is :func:`augment_matrices`: host matrices (a
:class:`~driftkf.kalman.LinearModel`) and drift models in, the augmented
:class:`~driftkf.kalman.LinearModel` and the index out. :func:`augment` reads
the host out of the filterpy filter and writes the result into a new one; log
correction (:mod:`driftkf.correction`) builds its filters with it directly.

Two couplings, both used by real estimators (equations in
``docs/state_space.md``):

measurement coupling
    The gyro is a measurement: row ``r`` of ``z`` reads the true rate plus
    the drift, ``z_r = H_host[r] x_host + H_d x_d + v``. So
    ``H_new[r, block] = H_d`` and the drift's white part adds to the noise:
    ``R_new[r, r] += R_d``.
input coupling
    The gyro drives the host states: ``angle += dt * (gyro - drift)``. So
    ``F_new[s, block] = -dt * H_d`` for each driven host state ``s`` (``dt``
    the host's step), and the drift's white part becomes process noise of
    the driven states: ``Q_new[s, s'] += dt^2 R_d``.

P and Q are block diagonal apart from the white-noise terms above; the
host's own F, H, Q, R, P, x, B and other settings (``alpha``, ``inv``,
user-added attributes) are kept.

known inputs
    A drift model with an input matrix ``B`` (e.g. the thermal curve of
    :func:`driftkf.models.thermal_state_space`, whose input is the polynomial
    basis of the measured temperature) adds columns to the filter's ``B``:
    ``B_new = [[B_host, 0], [0, B_drift]]`` and ``u = [u_host; u_drift]``, so
    ``kf.predict(u=...)`` (KalmanFilter, ExtendedKalmanFilter) and
    :func:`driftkf.kalman.batch_filter`'s ``us`` drive it.
    :attr:`AugmentIndex.inputs` says where each drift's input sits in ``u``.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter, KalmanFilter, UnscentedKalmanFilter

from ._checks import positive
from ._errors import InputError, StepError
from .kalman import LinearModel
from .statespace import HoldSchedule, StateSpace, step_ratio

__all__ = ["augment", "augment_matrices", "AugmentIndex"]

#: A coupling argument: an int (one drift model), or one entry per drift model (an int, a
#: sequence of ints, or None).
Coupling = int | Sequence[int | Sequence[int] | None] | None


@dataclass
class AugmentIndex:
    """Where each block of an augmented filter lives.

    Attributes
    ----------
    host : slice
        The host's states (``slice(0, n_host)``).
    drifts : list of slice
        One slice per drift model, in the order given.
    names : list of str
        One name per state: ``host.<i>`` (or the host's names) then
        ``drift<j>.<model state name>``.
    n_states : int
        Total number of states.
    dt : float
        The filter step every block was converted to (seconds).
    models : list of StateSpace or HoldSchedule
        The drift models at the filter step.
    measurement_rows, input_states : list of list of int
        The couplings of each drift model (empty lists where not coupled).
    periodic : tuple (Fs, Qs) or None
        When a drift model is held between its steps (``step_method="hold"``):
        the augmented ``F`` and ``Q`` of every filter step in one period,
        shape ``(period, n, n)``; step ``i`` uses index ``i % period``. The
        filter's own ``F``/``Q`` are then those of step 0. ``None`` otherwise.
    inputs : list of slice or None
        Where each drift model's known input sits in the filter's ``u`` (None
        for a drift without ``B``); the host's own inputs come first.
    dim_u : int
        Length of ``u`` of the augmented filter.
    """

    host: slice
    drifts: list
    names: list
    n_states: int
    dt: float
    models: list
    measurement_rows: list
    input_states: list
    periodic: tuple | None = None
    inputs: list = field(default_factory=list)
    dim_u: int = 0
    _H_drift: list = field(default_factory=list, repr=False)

    def readout(self, i: int = 0) -> np.ndarray:
        """Row ``r`` of shape ``(n_states,)`` with ``r @ x`` = drift ``i`` (rad/s).

        Pass it as ``readout=`` to :func:`driftkf.kalman.batch_filter`.
        """
        r = np.zeros(self.n_states)
        r[self.drifts[i]] = self._H_drift[i]
        return r

    def readouts(self) -> np.ndarray:
        """Matrix of shape ``(n_drifts, n_states)``: one :meth:`readout` row per drift."""
        return np.vstack([self.readout(i) for i in range(len(self.drifts))])

    def step_matrices(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """``(F, Q)`` of the augmented model at filter step ``i``.

        Only needed with held drift models (:attr:`periodic`); otherwise the
        filter's own ``F`` and ``Q`` for every step.
        """
        if self.periodic is None:
            raise StepError("no drift model is held: the filter's own F and Q apply to every step")
        Fs, Qs = self.periodic
        j = int(i) % Fs.shape[0]
        return Fs[j], Qs[j]


def augment(
    kf: Any,
    drift: Any,
    *,
    measurement_rows: Coupling = None,
    input_states: Coupling = None,
    dt: float | None = None,
    step_method: str = "exact",
    add_white: bool = True,
    host_names: Sequence[str] | None = None,
) -> tuple[Any, AugmentIndex]:
    """A copy of filterpy filter ``kf`` with drift states added.

    The matrices come from :func:`augment_matrices` (the host's F, Q, H, R, x, P, B
    and the drift models); this function reads them from ``kf`` and puts the result
    into a new filterpy filter of the same kind.

    Parameters
    ----------
    kf : filterpy.kalman.KalmanFilter, ExtendedKalmanFilter or UnscentedKalmanFilter
        The host filter; it is not modified.
    drift : DriftModel, StateSpace, or list of them
        One drift model per coupled gyro axis. A fitted
        :class:`~driftkf.DriftModel` is turned into its ``state_space()``.
    measurement_rows : int, or sequence with one entry per drift model, optional
        Rows of ``z`` the drift adds to (each entry an int, a sequence of
        ints, or None). A bare int is accepted for a single drift model.
    input_states : int, or sequence with one entry per drift model, optional
        Host states driven by the gyro the drift is subtracted from
        (``state += dt * (gyro - drift)``); same format as ``measurement_rows``.
    dt : float
        The host filter's step in seconds. Required for ``KalmanFilter`` and
        ``ExtendedKalmanFilter`` (they do not store one); for the UKF it
        defaults to the filter's own ``dt`` and must agree with it.
    step_method : {"exact", "hold"}
        How a drift model whose step differs from ``dt`` is converted (see
        :meth:`StateSpace.to_step`). With ``"hold"`` a model ``k`` times
        slower than the filter is held between its steps and the index map's
        :attr:`AugmentIndex.periodic` gives the per-step matrices
        (KalmanFilter and ExtendedKalmanFilter only).
    add_white : bool
        Add the drift models' white part ``R`` to the coupled rows of ``R``
        (measurement coupling) and ``dt^2 R`` to the driven states' ``Q``
        (input coupling). Set False when the host already accounts for the
        gyro's white noise.
    host_names : list of str, optional
        Names of the host states for :attr:`AugmentIndex.names`.

    Returns
    -------
    new_kf : same filterpy type as ``kf``
        The augmented filter. For EKF and UKF it is a subclass that wraps the
        host-sized functions you pass (``HJacobian``/``Hx`` to ``update`` and
        ``predict_update``; ``fx``/``hx`` stored or passed to ``predict`` /
        ``update``), so your code keeps calling it as before. Assigning a
        host-sized matrix to the EKF's ``F`` replaces the host block only.
    index : AugmentIndex

    Raises
    ------
    InputError
        Unknown filter type, a drift that is not a model, couplings of the
        wrong length or out of range, a drift coupled to nothing, a ``dt`` that is not a
        positive finite number of seconds (a StepError before issue 14).
    StepError
        ``dt`` missing, or a drift model that cannot be brought to ``dt``.
    """
    kind = _filter_kind(kf)
    dim_x, dim_z = _dims(kf, kind)
    dt = _host_dt(kf, kind, dt)
    model, index = augment_matrices(
        _host_model(kf, kind, dim_x, dim_z),
        drift,
        dt=dt,
        measurement_rows=measurement_rows,
        input_states=input_states,
        step_method=step_method,
        add_white=add_white,
        host_names=host_names,
    )
    if kind == "ukf" and index.periodic is not None:
        raise StepError(
            "held drift models (step_method='hold') are supported for KalmanFilter and "
            "ExtendedKalmanFilter only; give the UKF a drift model at its own step"
        )
    if kind == "ukf" and any(s is not None for s in index.inputs):
        raise InputError(
            "drift models with a known input (B) are supported for KalmanFilter and "
            "ExtendedKalmanFilter only"
        )
    if kind == "kf":
        return _augment_kf(kf, model), index
    if kind == "ekf":
        return _augment_ekf(kf, model, dim_x), index
    return _augment_ukf(kf, model, dim_x, dt), index


def augment_matrices(
    host: LinearModel,
    drift: Any,
    *,
    dt: float,
    measurement_rows: Coupling = None,
    input_states: Coupling = None,
    step_method: str = "exact",
    step_rtol: float = 1e-9,
    add_white: bool = True,
    host_names: Sequence[str] | None = None,
) -> tuple[LinearModel, AugmentIndex]:
    """The matrices of a host filter with drift states added: ``[host; drift_0; ...]``.

    The one place where host and drift are coupled: :func:`augment` calls it for
    filterpy filters, and log correction (:mod:`driftkf.correction`) builds its
    still-segment and attitude-reference filters with it. Equations in
    ``docs/state_space.md``; in short, with ``H_d``, ``R_d`` a drift's read-out row and
    white part at the filter step ``dt``:

    - measurement row ``r``: ``H[r, drift] = H_d``, ``R[r, r] += R_d``;
    - input-driven host state ``s``: ``F[s, drift] = -dt H_d``, ``Q[s, s] += dt^2 R_d``;
    - F, Q, P0 block diagonal otherwise, ``x0`` stacked, ``B = [[B_host, 0], [0, B_d]]``.

    Parameters
    ----------
    host : LinearModel
        The host's F, Q (time-invariant), H (``dim_z`` rows; zeros where the host has
        no linear measurement, as an EKF), R, x0, P0 and B (or None). A host with no
        states (``n = 0``) and only measurement rows gives the drift models alone,
        measured by those rows.
    drift : DriftModel, StateSpace, HoldSchedule, or list of them
        One drift model per coupled axis; a :class:`~driftkf.statespace.HoldSchedule`
        is taken as already at the filter step.
    dt : float
        The host's step in seconds.
    measurement_rows, input_states, add_white, host_names
        As for :func:`augment`.
    step_method : {"exact", "hold"}
        As for :func:`augment`.
    step_rtol : float
        Relative tolerance within which a drift model's step counts as the filter
        step ``dt`` and is used as it is (the correction uses its timestamp-jitter
        tolerance here, for models it has brought to the log step itself).

    Returns
    -------
    model : LinearModel
        The augmented matrices; ``F``/``Q`` are periodic (shape ``(p, n, n)``) when a
        drift model is held between its steps.
    index : AugmentIndex

    Raises
    ------
    InputError
        A drift that is not a model, couplings of the wrong length or out of range, a
        drift coupled to nothing, a periodic host, wrong host names.
    StepError
        ``dt`` not positive, or a drift model that cannot be brought to ``dt``.
    """
    models = _as_state_spaces(drift)
    n_d = len(models)
    meas = _per_drift(measurement_rows, n_d, "measurement_rows")
    inp = _per_drift(input_states, n_d, "input_states")
    dim_x, dim_z = host.n_states, host.H.shape[0]
    if host.period != 1:
        raise InputError(f"the host must be time-invariant, got a period of {host.period}")
    _check_couplings(meas, inp, dim_x, dim_z)
    dt = positive("dt", dt, unit="s")
    stepped = [_to_filter_step(m, dt, step_method, step_rtol) for m in models]

    sizes = [m.n_states for m in stepped]
    starts = np.concatenate([[dim_x], dim_x + np.cumsum(sizes)]).astype(int)
    n = int(starts[-1])
    blocks = [slice(int(starts[j]), int(starts[j + 1])) for j in range(n_d)]

    C_meas, C_in, R_add, Q_add = _coupling(stepped, blocks, meas, inp, dim_x, dim_z, dt, add_white)
    names = _state_names(host_names, dim_x, stepped)
    Fs, Qs = _transition(host, stepped, C_in, Q_add)

    u_host = 0 if host.B is None else host.B.shape[1]
    B_d, inputs = _drift_inputs(stepped, n - dim_x, u_host)
    H = np.hstack([host.H, np.zeros((dim_z, n - dim_x))]) + C_meas
    model = LinearModel(
        F=Fs,
        Q=Qs,
        H=H,
        R=host.R + R_add,
        x0=np.concatenate([host.x0, *(m.x0 for m in stepped)]),
        P0=_block_diag([host.P0, *(m.P0 for m in stepped)]),
        B=_full_B(host.B, B_d, dim_x, n),
        alpha_sq=host.alpha_sq,
    )
    index = AugmentIndex(
        host=slice(0, dim_x),
        drifts=blocks,
        names=names,
        n_states=n,
        dt=dt,
        models=stepped,
        measurement_rows=meas,
        input_states=inp,
        periodic=(Fs, Qs) if Fs.shape[0] > 1 else None,
        inputs=inputs,
        dim_u=u_host + B_d.shape[1],
        _H_drift=[m.H for m in stepped],
    )
    return model, index


def _coupling(stepped, blocks, meas, inp, dim_x, dim_z, dt, add_white):
    """The coupling terms, drift columns only: ``C_meas`` (dim_z, n) added to ``H``,
    ``C_in`` (dim_x, n) to the host rows of ``F``, and the white parts ``R_add``, ``Q_add``."""
    n = blocks[-1].stop
    C_meas = np.zeros((dim_z, n))
    C_in = np.zeros((dim_x, n))
    R_add = np.zeros((dim_z, dim_z))
    Q_add = np.zeros((n, n))
    for j, m in enumerate(stepped):
        for r in meas[j]:
            C_meas[r, blocks[j]] += m.H
        for s in inp[j]:
            C_in[s, blocks[j]] += -dt * m.H
        if add_white:
            if meas[j]:
                R_add[np.ix_(meas[j], meas[j])] += m.R
            if inp[j]:
                Q_add[np.ix_(inp[j], inp[j])] += dt * dt * m.R
    return C_meas, C_in, R_add, Q_add


def _state_names(host_names, dim_x, stepped):
    names = list(host_names) if host_names is not None else [f"host.{i}" for i in range(dim_x)]
    if len(names) != dim_x:
        raise InputError(f"{len(names)} host_names for {dim_x} host states")
    for j, m in enumerate(stepped):
        names += [f"drift{j}.{nm}" for nm in m.names]
    return names


def _transition(host, stepped, C_in, Q_add):
    """Augmented ``(Fs, Qs)`` of shape ``(p, n, n)``: ``p`` the common period of the held
    drift models (1 when none is held); step ``i`` uses index ``i % p``."""
    dim_x = host.n_states
    period = math.lcm(*(m.k for m in stepped if isinstance(m, HoldSchedule)))
    n = Q_add.shape[0]
    Fs = np.empty((period, n, n))
    Qs = np.empty((period, n, n))
    for i in range(period):
        drift_FQ = [_step_FQ(m, i) for m in stepped]
        Fs[i] = _block_diag([host.F[0], *(f for f, _ in drift_FQ)])
        Fs[i, :dim_x] += C_in
        Qs[i] = _block_diag([host.Q[0], *(q for _, q in drift_FQ)]) + Q_add
    return Fs, Qs


def _block_diag(blocks):
    """The block-diagonal matrix of square blocks: scipy's ``block_diag`` without its
    array-API dispatch, which costs more than the rest of an augmentation."""
    n = sum(b.shape[0] for b in blocks)
    out = np.zeros((n, n))
    i = 0
    for b in blocks:
        k = b.shape[0]
        out[i : i + k, i : i + k] = b
        i += k
    return out


# ---------------------------------------------------------------- checks


def _filter_kind(kf):
    if isinstance(kf, UnscentedKalmanFilter):
        return "ukf"
    if isinstance(kf, ExtendedKalmanFilter):
        return "ekf"
    if isinstance(kf, KalmanFilter):
        return "kf"
    raise InputError(
        f"augment needs a filterpy KalmanFilter, ExtendedKalmanFilter or "
        f"UnscentedKalmanFilter, got {type(kf).__name__}"
    )


def _as_state_spaces(drift):
    items = list(drift) if isinstance(drift, (list, tuple)) else [drift]
    if not items:
        raise InputError("augment needs at least one drift model")
    out = []
    for j, d in enumerate(items):
        if isinstance(d, (StateSpace, HoldSchedule)):
            out.append(d)
        elif hasattr(d, "state_space") and callable(d.state_space):
            ss = d.state_space()
            if not isinstance(ss, StateSpace):
                raise InputError(
                    f"drift {j}: state_space() returned {type(ss).__name__}, not a StateSpace"
                )
            out.append(ss)
        else:
            raise InputError(
                f"drift {j} is a {type(d).__name__}: give a DriftModel or a StateSpace"
            )
    return out


def _per_drift(spec, n_d, what):
    """Normalize a coupling argument to one list of ints per drift model."""
    if spec is None:
        return [[] for _ in range(n_d)]
    if isinstance(spec, (int, np.integer)):
        if n_d != 1:
            raise InputError(
                f"{what}: a single int is only accepted with one drift model, "
                f"got {n_d} models; give one entry per model"
            )
        return [[int(spec)]]
    spec = list(spec)
    if len(spec) != n_d:
        raise InputError(f"{what} needs one entry per drift model ({n_d}), got {len(spec)}")
    out = []
    for e in spec:
        if e is None:
            out.append([])
        elif isinstance(e, (int, np.integer)):
            out.append([int(e)])
        else:
            out.append([int(v) for v in e])
    return out


def _check_couplings(meas, inp, dim_x, dim_z):
    for j, (rows, states) in enumerate(zip(meas, inp, strict=True)):
        if not rows and not states:
            raise InputError(
                f"drift model {j} is coupled to nothing: give measurement_rows or "
                f"input_states for it"
            )
        _check_range(rows, dim_z, f"measurement_rows for drift {j}", "measurement rows")
        _check_range(states, dim_x, f"input_states for drift {j}", "host states")


def _check_range(idx, size, what, kind):
    for v in idx:
        if not 0 <= v < size:
            raise InputError(f"{what}: {v} is out of range (the host has {size} {kind})")
    if len(set(idx)) != len(idx):
        raise InputError(f"{what}: repeated index in {idx}")


def _dims(kf, kind):
    if kind == "ukf":
        return int(kf._dim_x), int(kf._dim_z)
    return int(kf.dim_x), int(kf.dim_z)


def _host_dt(kf, kind, dt):
    if kind == "ukf":
        own = float(kf._dt)
        if dt is not None and step_ratio(float(dt), own) != 1:
            raise StepError(f"dt={dt} s disagrees with the UKF's own step {own} s")
        return own
    if dt is None:
        raise StepError(
            "augment needs the host filter's step: pass dt= in seconds "
            "(filterpy's KalmanFilter does not store one)"
        )
    return positive("dt", dt, unit="s")


def _to_filter_step(model, dt, step_method, rtol):
    """``model`` at the filter step ``dt``: as it is when its step is ``dt`` to ``rtol``."""
    if step_ratio(dt, model.dt, rtol=rtol) == 1:
        return model
    if isinstance(model, HoldSchedule):
        raise StepError(f"a drift model held at a filter step of {model.dt} s cannot run at {dt} s")
    return model.to_step(dt, method=step_method)


def _step_FQ(m, i):
    if isinstance(m, HoldSchedule):
        return m.step_matrices(i)
    return m.F, m.Q


def _host_model(kf, kind, dim_x, dim_z):
    """The host filter's matrices as a :class:`LinearModel` (checked against its size).

    A UKF's F is the identity (its ``fx`` is wrapped instead) and a filter without a
    linear ``H`` (EKF, UKF) gets zeros: only the drift columns are added to them.
    """
    F, Q = _host_FQ(kf, kind, dim_x)
    H = np.zeros((dim_z, dim_x))
    if hasattr(kf, "H") and not callable(kf.H):
        H = np.asarray(kf.H, dtype=np.float64).reshape(dim_z, dim_x)
    return LinearModel(
        F=F,
        Q=Q,
        H=H,
        R=_host_R(kf, dim_z),
        x0=np.asarray(kf.x, dtype=np.float64).reshape(-1),
        P0=np.asarray(kf.P, dtype=np.float64),
        B=_host_B(kf, kind, dim_x),
    )


def _host_FQ(kf, kind, dim_x):
    Q = np.asarray(kf.Q, dtype=np.float64)
    if Q.shape != (dim_x, dim_x):
        raise InputError(f"the host's Q must be a ({dim_x}, {dim_x}) matrix, got shape {Q.shape}")
    if kind == "ukf":
        return np.eye(dim_x), Q
    F = np.asarray(kf.F, dtype=np.float64)
    if F.shape != (dim_x, dim_x):
        raise InputError(f"the host's F must be ({dim_x}, {dim_x}), got shape {F.shape}")
    return F, Q


def _host_R(kf, dim_z):
    R = np.asarray(kf.R, dtype=np.float64)
    if R.ndim == 0 and dim_z == 1:
        R = R.reshape(1, 1)
    if R.shape != (dim_z, dim_z):
        raise InputError(f"the host's R must be ({dim_z}, {dim_z}), got shape {R.shape}")
    return R


def _shaped_like(x, x_host):
    """The augmented state ``x`` (n,) as a column when the host keeps a column ``x``."""
    return x.reshape(-1, 1) if np.ndim(x_host) == 2 else x.copy()


def _copy_extra(src, dst, skip):
    """Carry over the host's own settings that do not depend on the state size."""
    for name, value in vars(src).items():
        if name not in skip:
            try:
                setattr(dst, name, copy.deepcopy(value))
            except Exception:  # e.g. an attribute holding a module or a lock: share it
                setattr(dst, name, value)


# ---------------------------------------------------------------- KalmanFilter

_KF_SIZED = {
    "dim_x",
    "dim_z",
    "dim_u",
    "x",
    "P",
    "Q",
    "B",
    "F",
    "H",
    "R",
    "M",
    "z",
    "K",
    "y",
    "S",
    "SI",
    "_I",
    "x_prior",
    "P_prior",
    "x_post",
    "P_post",
    "_log_likelihood",
    "_likelihood",
    "_mahalanobis",
}


def _input_like_x(u, x, B):
    """``u`` shaped as filterpy's ``x = F x + B u`` needs it to keep ``x``'s shape.

    filterpy broadcasts silently: with a column ``x`` (n, 1), a 1-D ``u``
    gives ``B @ u`` of shape (n,) and ``x`` becomes (n, n). A ``u`` of
    ``dim_u`` values is made a column for a column ``x`` and flat for a flat
    one; any other size is refused.
    """
    if u is None or B is None or (np.isscalar(u) and u == 0):
        return u
    u = np.asarray(u, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64)
    dim_u = B.shape[1] if B.ndim == 2 else 1
    if u.size != dim_u:
        raise InputError(f"predict: u has {u.size} values, B takes {dim_u} inputs")
    return u.reshape(-1, 1) if np.ndim(x) == 2 else u.reshape(-1)


def _guarded_predict(predict, default=None):
    """Wrap a filterpy predict(u=...) so that ``u`` cannot change the shape of ``x``."""

    def guarded(self, u=default, *args, **kwargs):
        shape = np.shape(self.x)
        B = kwargs.get("B", args[0] if args else None)
        out = predict(self, _input_like_x(u, self.x, self.B if B is None else B), *args, **kwargs)
        if np.shape(self.x) != shape:  # any other way filterpy could broadcast x
            raise InputError(
                f"predict changed the state's shape from {shape} to "
                f"{np.shape(self.x)}: check the shapes of u, B and F"
            )
        return out

    guarded.__doc__ = predict.__doc__
    return guarded


def _host_B(kf, kind, dim_x):
    """The host's B as (dim_x, n_u), or None when it has none (KF ``None``, EKF scalar 0)."""
    if kind == "ukf" or kf.B is None:
        return None
    B = np.asarray(kf.B, dtype=np.float64)
    if B.ndim == 0:
        return np.full((dim_x, 1), float(B)) if float(B) != 0.0 else None
    return B.reshape(dim_x, -1)


def _drift_inputs(stepped, n_drift, u_host):
    """Block-diagonal B of the drift states (n_drift, m) and each drift's slice of ``u``."""
    m = sum(s.B.shape[1] for s in stepped if s.B is not None)
    B = np.zeros((n_drift, m))
    slices, r, c = [], 0, 0
    for s in stepped:
        if s.B is not None:
            B[r : r + s.n_states, c : c + s.B.shape[1]] = s.B
            slices.append(slice(u_host + c, u_host + c + s.B.shape[1]))
            c += s.B.shape[1]
        else:
            slices.append(None)
        r += s.n_states
    return B, slices


def _full_B(B_host, B_d, dim_x, n):
    """``[[B_host, 0], [0, B_drift]]``, or None when neither has an input."""
    u_host = 0 if B_host is None else B_host.shape[1]
    if u_host == 0 and B_d.shape[1] == 0:
        return None
    B = np.zeros((n, u_host + B_d.shape[1]))
    if u_host:
        B[:dim_x, :u_host] = B_host
    B[dim_x:, u_host:] = B_d
    return B


def _augment_kf(kf, model):
    class AugmentedKF(KalmanFilter):
        """KalmanFilter with drift states; ``predict(u=...)`` takes ``u`` as (dim_u,) or
        (dim_u, 1) and never lets filterpy broadcast ``x`` to a matrix."""

        predict = _guarded_predict(KalmanFilter.predict)

    n, dim_x, dim_z = model.n_states, kf.dim_x, kf.dim_z
    B = model.B
    new = AugmentedKF(dim_x=n, dim_z=dim_z, dim_u=kf.dim_u if B is None else B.shape[1])
    _copy_extra(kf, new, _KF_SIZED)
    _fill_linear(new, kf, model)
    new.B = B
    M = np.asarray(kf.M, dtype=np.float64).reshape(dim_x, dim_z)
    new.M = np.vstack([M, np.zeros((n - dim_x, dim_z))])
    return new


def _fill_linear(new, kf, model):
    """x, P, F, Q, H, R and the saved priors/posteriors of a KF or EKF."""
    n, dim_z = model.n_states, model.H.shape[0]
    new.x = _shaped_like(model.x0, kf.x)
    new.P = model.P0.copy()
    new.F = model.F[0].copy()
    new.Q = model.Q[0].copy()
    new.R = model.R.copy()
    if hasattr(kf, "H") and not callable(kf.H):
        new.H = model.H.copy()
    new._I = np.eye(n)
    new.K = np.zeros((n, dim_z))
    new.x_prior, new.P_prior = new.x.copy(), new.P.copy()
    new.x_post, new.P_post = new.x.copy(), new.P.copy()


# ---------------------------------------------------------------- EKF


def _drift_columns(H, dim_x):
    """``H`` with the host's columns zeroed: what the drift states add to the measurement."""
    C = H.copy()
    C[:, :dim_x] = 0.0
    return C


def _augment_ekf(kf, model, dim_x):
    class AugmentedEKF(ExtendedKalmanFilter):
        """ExtendedKalmanFilter with drift states; takes the host's HJacobian/Hx."""

        _n_host = dim_x
        _C_meas = _drift_columns(model.H, dim_x)

        def _wrap(self, HJacobian, Hx):
            return _wrap_HJacobian(HJacobian, self._n_host, self._C_meas), _wrap_Hx(
                Hx, self._n_host, self._C_meas
            )

        def update(self, z, HJacobian, Hx, R=None, args=(), hx_args=(), residual=np.subtract):
            HJ, H = self._wrap(HJacobian, Hx)
            return super().update(z, HJ, H, R=R, args=args, hx_args=hx_args, residual=residual)

        predict_x = _guarded_predict(ExtendedKalmanFilter.predict_x, 0)

        def predict_update(self, z, HJacobian, Hx, args=(), hx_args=(), u=0):
            HJ, H = self._wrap(HJacobian, Hx)
            return super().predict_update(
                z, HJ, H, args=args, hx_args=hx_args, u=_input_like_x(u, self.x, self.B)
            )

        def __setattr__(self, name, value):
            # A host-sized Jacobian assigned to F replaces the host block only.
            if name == "F" and "F" in self.__dict__:
                value = np.asarray(value, dtype=np.float64)
                if value.shape == (self._n_host, self._n_host):
                    full = self.__dict__["F"].copy()
                    full[: self._n_host, : self._n_host] = value
                    value = full
            object.__setattr__(self, name, value)

    n, dim_z = model.n_states, kf.dim_z
    B = model.B
    new = AugmentedEKF(dim_x=n, dim_z=dim_z, dim_u=kf.dim_u if B is None else B.shape[1])
    _copy_extra(kf, new, _KF_SIZED)
    _fill_linear(new, kf, model)
    # filterpy's EKF takes a scalar 0 for "no input"
    new.B = 0 if B is None else B
    return new


def _host_part(x, n_host):
    x = np.asarray(x)
    return x[:n_host]


def _wrap_HJacobian(HJacobian, n_host, C_meas):
    def HJacobian_augmented(x, *args):
        Hh = np.atleast_2d(np.asarray(HJacobian(_host_part(x, n_host), *args), dtype=np.float64))
        H = C_meas.copy()
        H[:, :n_host] += Hh.reshape(C_meas.shape[0], n_host)
        return H

    return HJacobian_augmented


def _wrap_Hx(Hx, n_host, C_meas):
    def Hx_augmented(x, *args, **kwargs):
        zh = np.asarray(Hx(_host_part(x, n_host), *args, **kwargs), dtype=np.float64)
        add = C_meas @ np.asarray(x, dtype=np.float64).reshape(-1)
        return zh + add.reshape(zh.shape) if zh.size == add.size else zh + add

    return Hx_augmented


# ---------------------------------------------------------------- UKF

_UKF_SIZED = {
    "x",
    "P",
    "x_prior",
    "P_prior",
    "x_post",
    "P_post",
    "Q",
    "R",
    "_dim_x",
    "_dim_z",
    "points_fn",
    "_dt",
    "_num_sigmas",
    "hx",
    "fx",
    "x_mean",
    "z_mean",
    "msqrt",
    "Wm",
    "Wc",
    "residual_x",
    "residual_z",
    "state_add",
    "sigmas_f",
    "sigmas_h",
    "K",
    "y",
    "z",
    "S",
    "SI",
    "_log_likelihood",
    "_likelihood",
    "_mahalanobis",
}


def _augment_ukf(kf, model, dim_x, dt):
    n = model.n_states
    F_drift = model.F[0][dim_x:, dim_x:].copy()
    C_in_drift = model.F[0][:dim_x, dim_x:].copy()
    C_meas = _drift_columns(model.H, dim_x)

    def wrap_fx(fx):
        def fx_augmented(x, step, **fx_args):
            if step_ratio(float(step), dt) != 1:
                raise StepError(
                    f"the augmented UKF's drift states are built for dt = {dt} s, "
                    f"predict was called with dt = {step} s"
                )
            x = np.asarray(x, dtype=np.float64)
            xh = np.asarray(fx(x[:dim_x], step, **fx_args), dtype=np.float64).reshape(dim_x)
            xd = x[dim_x:]
            return np.concatenate([xh + C_in_drift @ xd, F_drift @ xd])

        return fx_augmented

    def wrap_hx(hx):
        def hx_augmented(x, **hx_args):
            x = np.asarray(x, dtype=np.float64)
            zh = np.asarray(hx(x[:dim_x], **hx_args), dtype=np.float64).reshape(-1)
            return zh + C_meas @ x

        return hx_augmented

    def wrap_binary(f):
        if f is np.subtract or f is np.add:
            return f

        def augmented(a, b):
            a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
            head = np.asarray(f(a[:dim_x], b[:dim_x]), dtype=np.float64).reshape(dim_x)
            tail = a[dim_x:] - b[dim_x:] if f_is_sub[f] else a[dim_x:] + b[dim_x:]
            return np.concatenate([head, tail])

        return augmented

    f_is_sub = {kf.residual_x: True, kf.state_add: False}
    x_mean = kf.x_mean
    if x_mean is not None:
        host_mean = x_mean

        def x_mean(sigmas, Wm):
            sigmas = np.asarray(sigmas, dtype=np.float64)
            head = np.asarray(host_mean(sigmas[:, :dim_x], Wm), dtype=np.float64).reshape(dim_x)
            return np.concatenate([head, Wm @ sigmas[:, dim_x:]])

    points = copy.copy(kf.points_fn)
    points.n = n
    if getattr(points, "subtract", np.subtract) is not np.subtract:
        f_is_sub[points.subtract] = True
        points.subtract = wrap_binary(points.subtract)
    points._compute_weights()

    class AugmentedUKF(UnscentedKalmanFilter):
        """UnscentedKalmanFilter with drift states; takes the host's fx/hx."""

        def predict(self, dt=None, UT=None, fx=None, **fx_args):
            return super().predict(dt=dt, UT=UT, fx=None if fx is None else wrap_fx(fx), **fx_args)

        def update(self, z, R=None, UT=None, hx=None, **hx_args):
            return super().update(z, R=R, UT=UT, hx=None if hx is None else wrap_hx(hx), **hx_args)

    new = AugmentedUKF(
        dim_x=n,
        dim_z=kf._dim_z,
        dt=dt,
        hx=wrap_hx(kf.hx),
        fx=wrap_fx(kf.fx),
        points=points,
        sqrt_fn=kf.msqrt,
        x_mean_fn=x_mean,
        z_mean_fn=kf.z_mean,
        residual_x=wrap_binary(kf.residual_x),
        residual_z=kf.residual_z,
        state_add=wrap_binary(kf.state_add),
    )
    _copy_extra(kf, new, _UKF_SIZED)
    new.x = model.x0.copy()
    new.P = model.P0.copy()
    new.Q = model.Q[0].copy()
    new.R = model.R.copy()
    new.x_prior, new.P_prior = new.x.copy(), new.P.copy()
    new.x_post, new.P_post = new.x.copy(), new.P.copy()
    return new

"""Linear Gaussian state-space form of a drift model.

A drift model at step ``dt`` becomes::

    x[k+1] = F x[k] (+ B u[k]) + w[k],      w[k] ~ N(0, Q)
    b[k]   = H x[k] (+ v[k]),    v[k] ~ N(0, R)

where ``b`` is the drift in rad/s that adds to the gyro output and ``R`` is
the variance of any white part of the drift model itself (e.g. a
:class:`WhiteNoise` term; it is 0 for a pure ARIMA model). Vectors have
shape ``(n,)`` and ``H`` has shape ``(n,)`` too: it is one row that reads the
drift out of the state. An optional input matrix ``B`` (n, m) takes a known
exogenous input ``u[k]`` (m,) such as the polynomial basis of the measured
temperature (:func:`driftkf.models.thermal_state_space`); filterpy's
``KalmanFilter.predict(u)`` and :func:`driftkf.kalman.batch_filter`'s ``us``
apply it.

Step conversion (:meth:`StateSpace.to_step`)
--------------------------------------------
A model knows its step ``dt``. Converting it to another step ``dt_new``:

- ``dt_new = k dt`` with ``k`` a positive integer: exact, ``F_k = F^k`` and
  ``Q_k = sum_{i<k} F^i Q F^i'`` (the state sampled every k-th model step).
- any ``dt_new`` when the model has a continuous form ``(A, Qc)``
  (Gauss-Markov / AR(1) with phi > 0, random walk, rate ramp): exact,
  ``F = expm(A dt_new)`` and ``Q = int_0^dt_new e^{As} Qc e^{A's} ds`` (Van Loan).
- ``dt_new = dt / k`` without a continuous form: only with ``method="hold"``,
  which returns a :class:`HoldSchedule` (the drift is held constant between
  model steps and moves on every k-th filter step).
- anything else raises :class:`~driftkf.StepError`.

The white part ``R`` follows the angle-random-walk convention of gyro data:
each sample is the mean of a white rate noise over its step, so its variance
scales as ``1/dt`` (``R_new = R dt / dt_new``; a k-step sample has ``R/k``).
The correlated states are point samples of a slow process, which is what
``F^k`` describes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from ._checks import positive
from ._errors import ModelError, StepError

__all__ = [
    "StateSpace",
    "HoldSchedule",
    "block_diag",
    "discretize",
    "continuous_ar1",
    "continuous_random_walk",
    "step_ratio",
    "step_power",
    "power_table",
]


@dataclass
class StateSpace:
    """Discrete-time state-space model of a drift process.

    Parameters
    ----------
    F : ndarray, shape (n, n)
        State transition over one step ``dt``.
    Q : ndarray, shape (n, n)
        Covariance of the process noise over one step.
    H : ndarray, shape (n,)
        Read-out row: drift = ``H @ x``.
    x0 : ndarray, shape (n,)
        Initial state mean.
    P0 : ndarray, shape (n, n)
        Initial state covariance.
    dt : float
        Step in seconds.
    names : list of str
        One name per state.
    R : float
        Variance (rad/s)^2 of the white part of the drift model at step ``dt``.
    continuous : tuple (A, Qc) or None
        Continuous-time equivalent ``dx = A x dt + dW``, ``E[dW dW'] = Qc dt``,
        where the model has one (Gauss-Markov, random walk, rate ramp). It
        allows exact conversion to any step; without it only integer
        multiples of ``dt`` are exact.
    B : ndarray, shape (n, m) or None
        Input matrix of a known input ``u`` (m,): ``x[k+1] = F x[k] + B u[k] + w``.
        Converting to ``k`` steps assumes ``u`` held over them
        (``B_k = sum_{i<k} F^i B``); a model with ``B`` has no hold schedule.
    """

    F: np.ndarray
    Q: np.ndarray
    H: np.ndarray
    x0: np.ndarray
    P0: np.ndarray
    dt: float
    names: list[str] = field(default_factory=list)
    R: float = 0.0
    continuous: tuple[np.ndarray, np.ndarray] | None = None
    B: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.F = np.atleast_2d(np.asarray(self.F, dtype=np.float64))
        n = self.F.shape[0]
        if self.F.size == 0:
            n = 0
            self.F = np.zeros((0, 0))
        self.Q = np.asarray(self.Q, dtype=np.float64).reshape(n, n)
        self.H = np.asarray(self.H, dtype=np.float64).reshape(n)
        self.x0 = np.asarray(self.x0, dtype=np.float64).reshape(n)
        self.P0 = np.asarray(self.P0, dtype=np.float64).reshape(n, n)
        if self.F.shape != (n, n):
            raise ModelError(f"F must be square, got shape {self.F.shape}")
        self.dt = float(self.dt)
        if not self.dt > 0:
            raise ModelError(f"state-space step dt must be positive, got {self.dt}")
        self.R = float(self.R)
        if not self.names:
            self.names = [f"x{i}" for i in range(n)]
        if len(self.names) != n:
            raise ModelError(f"{len(self.names)} state names for {n} states")
        if self.continuous is not None:
            A, Qc = self.continuous
            self.continuous = (
                np.asarray(A, dtype=np.float64).reshape(n, n),
                np.asarray(Qc, dtype=np.float64).reshape(n, n),
            )
        if self.B is not None:
            B = np.asarray(self.B, dtype=np.float64)
            if B.ndim == 1:
                B = B.reshape(n, -1) if n and B.size % n == 0 else B
            if B.ndim != 2 or B.shape[0] != n:
                raise ModelError(f"B must have shape ({n}, m), got {B.shape}")
            self.B = B

    @property
    def n_inputs(self) -> int:
        """Length of the known input ``u`` (0 without ``B``)."""
        return 0 if self.B is None else self.B.shape[1]

    @property
    def n_states(self) -> int:
        """Number of states ``n``."""
        return self.F.shape[0]

    def forecast(self, steps: int, x: ArrayLike | None = None) -> np.ndarray:
        """Drift predicted 1..``steps`` steps ahead of state ``x`` (default ``x0``).

        Returns
        -------
        ndarray, shape (steps,)
            ``H F^k x`` for k = 1..steps.
        """
        x = self.x0 if x is None else np.asarray(x, dtype=np.float64).reshape(self.n_states)
        out = np.empty(int(steps))
        for k in range(int(steps)):
            x = self.F @ x
            out[k] = self.H @ x
        return out

    def to_step(self, dt: float, method: str = "exact") -> StateSpace | HoldSchedule:
        """The same model at step ``dt`` seconds.

        Parameters
        ----------
        dt : float
            The new step in seconds (> 0).
        method : {"exact", "hold"}
            ``"exact"`` (default): an integer multiple ``dt = k * self.dt`` gives
            ``F^k`` and the accumulated ``Q_k = sum_{i<k} F^i Q F^i'``; any other
            ``dt`` needs the continuous form (``self.continuous``) and is
            computed with the Van Loan matrix exponential.
            ``"hold"``: the step ``dt = self.dt / k`` (k a positive integer) of
            a filter running faster than the model; returns a
            :class:`HoldSchedule` where the drift is held between model steps.
            A ``dt`` that is an integer multiple of the model step is converted
            exactly even with ``"hold"``.

        Returns
        -------
        StateSpace or HoldSchedule
            A :class:`StateSpace` at step ``dt`` (``x0``, ``P0``, names and the
            continuous form unchanged; ``R`` scaled by ``self.dt / dt``, the
            variance of a ``dt`` mean of the white part), or for ``"hold"`` a
            :class:`HoldSchedule` whose two per-filter-step models have step
            ``dt``.

        Raises
        ------
        InputError
            ``dt`` not a positive finite number (the package's one step check,
            :func:`driftkf._checks.positive`; a StepError before issue 14).
        StepError
            An unknown method, or a ``dt`` that is neither
            an integer multiple of ``self.dt`` nor reachable through a
            continuous form (nor, with ``"hold"``, an integer fraction).
        """
        if method not in ("exact", "hold"):
            raise StepError(f"unknown step conversion method {method!r}; use 'exact' or 'hold'")
        dt = positive("the new step", dt, unit="s")
        k = step_ratio(dt, self.dt)
        if k is not None:
            F, Q = step_power(self.F, self.Q, k)
            Q = 0.5 * (Q + Q.T)
            return self._with(F=F, Q=Q, dt=dt, B=_accumulate_input(self.F, self.B, k))
        k_fast = step_ratio(self.dt, dt)
        if self.B is not None:
            raise StepError(
                f"a model with a known input (B) converts only to integer multiples "
                f"of its step {self.dt} s, not to {dt} s"
            )
        if method == "hold":
            if k_fast is None:
                raise StepError(
                    f"cannot hold a model of step {self.dt} s at a filter step of {dt} s: "
                    f"the model step must be an integer multiple of the filter step"
                )
            return HoldSchedule(self, k_fast)
        if self.continuous is not None:
            F, Q = discretize(self.continuous[0], self.continuous[1], dt)
            return self._with(F=F, Q=Q, dt=dt)
        hint = (
            f" (the filter runs {k_fast}x faster than the model: use method='hold')"
            if k_fast is not None
            else ""
        )
        raise StepError(
            f"cannot convert a model of step {self.dt} s to {dt} s exactly: {dt / self.dt:.6g} is "
            f"not an integer and the model has no continuous-time form{hint}"
        )

    def _with(self, F, Q, dt, B=None):
        return StateSpace(
            F=F,
            Q=Q,
            H=self.H.copy(),
            x0=self.x0.copy(),
            P0=self.P0.copy(),
            dt=dt,
            names=list(self.names),
            R=self.R * self.dt / dt,
            continuous=self.continuous,
            B=B,
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (lists of floats)."""
        d = {
            "F": self.F.tolist(),
            "Q": self.Q.tolist(),
            "H": self.H.tolist(),
            "x0": self.x0.tolist(),
            "P0": self.P0.tolist(),
            "dt": self.dt,
            "names": list(self.names),
            "R": self.R,
        }
        if self.continuous is not None:
            d["continuous"] = {"A": self.continuous[0].tolist(), "Qc": self.continuous[1].tolist()}
        if self.B is not None:
            d["B"] = self.B.tolist()
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> StateSpace:
        """The model of a :meth:`to_dict` dict."""
        cont = d.get("continuous")
        return cls(
            d["F"],
            d["Q"],
            d["H"],
            d["x0"],
            d["P0"],
            d["dt"],
            list(d["names"]),
            d.get("R", 0.0),
            None if cont is None else (cont["A"], cont["Qc"]),
            d.get("B"),
        )


def block_diag(*models: StateSpace, prefixes: list[str] | None = None) -> StateSpace:
    """Sum of independent drift models: block-diagonal F, Q, P0; H side by side.

    The drift of the result is the sum of the drifts of the parts, and the
    white parts add (``R`` is the sum). All parts must have the same ``dt``.
    Known inputs stack: ``B`` is block diagonal over the parts that have one,
    so ``u`` is the concatenation of their inputs in order (no ``B`` if none has one).

    Parameters
    ----------
    *models : StateSpace
    prefixes : sequence of str, optional
        Prepended to each part's state names (``"gm0."`` ...).
    """
    if not models:
        raise ModelError("block_diag needs at least one model")
    dts = {m.dt for m in models}
    if len(dts) != 1:
        raise ModelError(
            f"cannot add models with different steps {sorted(dts)} s; convert them first"
        )
    if prefixes is None:
        prefixes = [f"p{i}." if len(models) > 1 else "" for i in range(len(models))]
    names = [p + nm for p, m in zip(prefixes, models, strict=True) for nm in m.names]
    cont = None
    forms = [m.continuous for m in models if m.continuous is not None]
    if len(forms) == len(models):
        cont = (
            scipy.linalg.block_diag(*(A for A, _ in forms)),
            scipy.linalg.block_diag(*(Qc for _, Qc in forms)),
        )
    return StateSpace(
        F=scipy.linalg.block_diag(*(m.F for m in models)),
        Q=scipy.linalg.block_diag(*(m.Q for m in models)),
        H=np.concatenate([m.H for m in models]),
        x0=np.concatenate([m.x0 for m in models]),
        P0=scipy.linalg.block_diag(*(m.P0 for m in models)),
        dt=models[0].dt,
        names=names,
        R=sum(m.R for m in models),
        continuous=cont,
        B=_stack_inputs(models),
    )


def _stack_inputs(models):
    if all(m.B is None for m in models):
        return None
    B = np.zeros((sum(m.n_states for m in models), sum(m.n_inputs for m in models)))
    r = c = 0
    for m in models:
        if m.B is not None:
            B[r : r + m.n_states, c : c + m.n_inputs] = m.B
            c += m.n_inputs
        r += m.n_states
    return B


def _accumulate_input(F, B, k):
    """``sum_{i<k} F^i B``: the input matrix of ``k`` steps with ``u`` held over them."""
    if B is None:
        return None
    out, FiB = np.zeros_like(B), B.copy()
    for _ in range(int(k)):
        out += FiB
        FiB = F @ FiB
    return out


def step_ratio(dt_big: float, dt_small: float, rtol: float = 1e-9) -> int | None:
    """The integer ``k >= 1`` with ``dt_big = k * dt_small`` (to ``rtol``), else None."""
    r = float(dt_big) / float(dt_small)
    k = round(r)
    if k >= 1 and abs(r - k) <= rtol * r:
        return int(k)
    return None


def step_power(F: np.ndarray, Q: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """``(F^k, Q_k)`` with ``Q_k = sum_{i<k} F^i Q F^i'``: ``k`` predict-only steps as one.

    Binary doubling, ``log2(k)`` products: ``(F_2m, Q_2m) = (F_m F_m, F_m Q_m F_m' + Q_m)``
    and one more step ``(F F_m, F Q_m F' + Q)``. ``k = 1`` returns ``F`` and ``Q`` exactly.

    Parameters
    ----------
    F, Q : ndarray, shape (n, n)
        One step's transition and process-noise covariance.
    k : int
        Number of steps (>= 0; 0 gives the identity and zero).

    Returns
    -------
    Fk, Qk : ndarray, shape (n, n)
    """
    Fk, Qk = power_table(F, Q, np.array([k], dtype=np.int64))
    return Fk[0], Qk[0]


def power_table(F: np.ndarray, Q: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`step_power` of every step count in ``counts``, stacked: the doubling runs once
    for all of them (numpy's stacked products; a log has a few to a few hundred distinct
    counts, so a compiled version would cost more to compile than it saves).

    Returns
    -------
    Fk, Qk : ndarray, shape (len(counts), n, n)

    Raises
    ------
    StepError
        A negative step count.
    """
    n = F.shape[0]
    k = np.array(counts, dtype=np.int64).reshape(-1)
    if (k < 0).any():
        raise StepError("step counts must be >= 0")
    Fr = np.repeat(np.eye(n)[None], k.size, axis=0)
    Qr = np.zeros((k.size, n, n))
    Fb, Qb = np.array(F, dtype=np.float64), np.array(Q, dtype=np.float64)
    while k.any():
        odd = (k & 1).astype(bool)
        if odd.any():
            Qr[odd] = Fb @ Qr[odd] @ Fb.T + Qb
            Fr[odd] = Fb @ Fr[odd]
        k >>= 1
        if k.any():
            Qb = Fb @ Qb @ Fb.T + Qb
            Fb = Fb @ Fb
    return Fr, Qr


def discretize(A: ArrayLike, Qc: ArrayLike, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretization of ``dx = A x dt + dW``, ``E[dW dW'] = Qc dt`` (Van Loan).

    Returns
    -------
    F : ndarray, shape (n, n)
        ``expm(A dt)``.
    Q : ndarray, shape (n, n)
        ``int_0^dt expm(A s) Qc expm(A s)' ds``.

    References
    ----------
    C. F. Van Loan, "Computing integrals involving the matrix exponential",
    IEEE Trans. Automatic Control 23(3), 1978.
    """
    A = np.atleast_2d(np.asarray(A, dtype=np.float64))
    Qc = np.atleast_2d(np.asarray(Qc, dtype=np.float64))
    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A
    M[:n, n:] = Qc
    M[n:, n:] = A.T
    G = scipy.linalg.expm(M * float(dt))
    F = G[n:, n:].T
    Q = F @ G[:n, n:]
    return F, 0.5 * (Q + Q.T)


def continuous_ar1(phi: float, q: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Continuous form ``(A, Qc)`` of the AR(1) ``x[k+1] = phi x[k] + w``, ``var(w) = q``.

    For ``0 < phi < 1`` this is the Gauss-Markov process with time constant
    ``tau = -dt / ln(phi)``: ``A = -1/tau`` and ``Qc = 2 sigma^2 / tau`` with the
    stationary variance ``sigma^2 = q / (1 - phi^2)``. ``phi = 1`` is the random
    walk (``A = 0``, ``Qc = q / dt``). Discretizing the result at ``dt`` gives
    back ``(phi, q)``.

    Raises
    ------
    StepError
        ``phi <= 0`` (an AR(1) with a negative or zero root has no
        continuous-time equivalent), or ``q < 0`` / ``dt <= 0``.
    """
    phi, q, dt = float(phi), float(q), float(dt)
    if not phi > 0:
        raise StepError(f"an AR(1) with phi = {phi} <= 0 has no continuous-time form")
    if not q >= 0 or not dt > 0:
        raise StepError(f"need q >= 0 and dt > 0, got q = {q}, dt = {dt}")
    a = math.log(phi) / dt
    if abs(a * dt) < 1e-12:
        return continuous_random_walk(q, dt)
    # Q = Qc (phi^2 - 1) / (2a)  for  Q = int_0^dt e^{2as} Qc ds
    qc = 2.0 * a * q / math.expm1(2.0 * a * dt)
    return np.array([[a]]), np.array([[qc]])


def continuous_random_walk(q: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Continuous form ``(A, Qc) = ([[0]], [[q / dt]])`` of a random walk of step variance ``q``."""
    q, dt = float(q), float(dt)
    if not q >= 0 or not dt > 0:
        raise StepError(f"need q >= 0 and dt > 0, got q = {q}, dt = {dt}")
    return np.zeros((1, 1)), np.array([[q / dt]])


class HoldSchedule:
    """A drift model held constant between its steps, for a filter ``k`` times faster.

    The filter runs at ``dt = model.dt / k``. On most filter steps the drift
    states do not move (``F = I``, ``Q = 0``: :attr:`hold`); on every k-th step
    they take one model step (``F``, ``Q`` of the model: :attr:`move`). Filter
    step ``i`` (0-based; the predict from ``t = i dt`` to ``(i + 1) dt``) moves the
    drift when ``(i + 1 - phase) % k == 0``, i.e. the drift changes when the
    time crosses a multiple of the model step.

    A filter uses it in one of two ways:

    - step by step: ``F, Q = schedule.step_matrices(i)`` before each predict
      (with filterpy: ``kf.predict(F=..., Q=...)``);
    - as a periodic model: :meth:`periodic` returns ``(Fs, Qs)`` of shape
      ``(k, n, n)`` with step ``i`` using ``Fs[i % k]``, which
      :func:`driftkf.kalman.batch_filter` accepts directly.

    ``R`` of both models is the white part at the fast step (``model.R * k``).

    Attributes
    ----------
    model : StateSpace
        The model at its own step.
    k : int
        Filter steps per model step.
    dt : float
        The filter step ``model.dt / k``.
    hold, move : StateSpace
        The per-filter-step models (both with step ``dt``).
    phase : int
        Offset of the move steps (default 0).
    """

    def __init__(self, model: StateSpace, k: int, phase: int = 0) -> None:
        self.model = model
        self.k = int(k)
        if self.k < 1:
            raise StepError(f"hold factor must be a positive integer, got {k}")
        if model.B is not None:
            raise StepError(
                "a model with a known input (B) cannot be held between its steps; "
                "run the filter at the model step or an integer multiple of it"
            )
        self.phase = int(phase) % self.k
        self.dt = model.dt / self.k
        n = model.n_states
        r = model.R * self.k
        self.hold = StateSpace(
            np.eye(n), np.zeros((n, n)), model.H, model.x0, model.P0, self.dt, list(model.names), r
        )
        self.move = StateSpace(
            model.F, model.Q, model.H, model.x0, model.P0, self.dt, list(model.names), r
        )

    @property
    def n_states(self) -> int:
        """Number of states of the model."""
        return self.model.n_states

    @property
    def H(self) -> np.ndarray:
        """Read-out row of the model."""
        return self.model.H

    @property
    def R(self) -> float:
        """White part at the filter step (``model.R * k``)."""
        return self.hold.R

    @property
    def x0(self) -> np.ndarray:
        """Initial state mean of the model."""
        return self.model.x0

    @property
    def P0(self) -> np.ndarray:
        """Initial state covariance of the model."""
        return self.model.P0

    @property
    def B(self) -> None:
        """No known input: a model with ``B`` cannot be held."""
        return None

    @property
    def names(self) -> list[str]:
        """State names of the model."""
        return self.model.names

    def is_move_step(self, i: int) -> bool:
        """True when filter step ``i`` advances the drift by one model step."""
        return (int(i) + 1 - self.phase) % self.k == 0

    def step_matrices(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """``(F, Q)`` for filter step ``i``."""
        m = self.move if self.is_move_step(i) else self.hold
        return m.F, m.Q

    def periodic(self) -> tuple[np.ndarray, np.ndarray]:
        """``(Fs, Qs)``, each of shape ``(k, n, n)``: step ``i`` uses index ``i % k``."""
        Fs = np.empty((self.k, self.n_states, self.n_states))
        Qs = np.empty_like(Fs)
        for i in range(self.k):
            Fs[i], Qs[i] = self.step_matrices(i)
        return Fs, Qs

    def __repr__(self) -> str:
        return f"HoldSchedule(k={self.k}, dt={self.dt!r}, model_dt={self.model.dt!r})"

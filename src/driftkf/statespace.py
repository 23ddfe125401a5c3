"""Linear Gaussian state-space form of a drift model.

A drift model at step ``dt`` becomes::

    x[k+1] = F x[k] + w[k],      w[k] ~ N(0, Q)
    b[k]   = H x[k] (+ v[k]),    v[k] ~ N(0, R)

where ``b`` is the drift in rad/s that adds to the gyro output and ``R`` is
the variance of any white part of the drift model itself (e.g. a
:class:`WhiteNoise` term; it is 0 for a pure ARIMA model). Vectors have
shape ``(n,)`` and ``H`` has shape ``(n,)`` too: it is one row that reads the
drift out of the state.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from ._errors import ModelError

__all__ = ["StateSpace", "block_diag"]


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
    """

    F: np.ndarray
    Q: np.ndarray
    H: np.ndarray
    x0: np.ndarray
    P0: np.ndarray
    dt: float
    names: list = field(default_factory=list)
    R: float = 0.0
    continuous: tuple | None = None

    def __post_init__(self):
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
            self.continuous = (np.asarray(A, dtype=np.float64).reshape(n, n),
                               np.asarray(Qc, dtype=np.float64).reshape(n, n))

    @property
    def n_states(self):
        return self.F.shape[0]

    def forecast(self, steps, x=None):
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

    def to_dict(self):
        """JSON-ready dict (lists of floats)."""
        d = {"F": self.F.tolist(), "Q": self.Q.tolist(), "H": self.H.tolist(),
             "x0": self.x0.tolist(), "P0": self.P0.tolist(), "dt": self.dt,
             "names": list(self.names), "R": self.R}
        if self.continuous is not None:
            d["continuous"] = {"A": self.continuous[0].tolist(), "Qc": self.continuous[1].tolist()}
        return d

    @classmethod
    def from_dict(cls, d):
        cont = d.get("continuous")
        return cls(d["F"], d["Q"], d["H"], d["x0"], d["P0"], d["dt"], list(d["names"]),
                   d.get("R", 0.0), None if cont is None else (cont["A"], cont["Qc"]))


def block_diag(*models, prefixes=None):
    """Sum of independent drift models: block-diagonal F, Q, P0; H side by side.

    The drift of the result is the sum of the drifts of the parts, and the
    white parts add (``R`` is the sum). All parts must have the same ``dt``.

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
        raise ModelError(f"cannot add models with different steps {sorted(dts)} s; convert them first")
    if prefixes is None:
        prefixes = [f"p{i}." if len(models) > 1 else "" for i in range(len(models))]
    names = [p + nm for p, m in zip(prefixes, models) for nm in m.names]
    cont = None
    if all(m.continuous is not None for m in models):
        cont = (scipy.linalg.block_diag(*(m.continuous[0] for m in models)),
                scipy.linalg.block_diag(*(m.continuous[1] for m in models)))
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
    )

"""A small 3-axis attitude estimator on filterpy, and the example of plugging driftkf into it.

:class:`AttitudeEstimator` is an ordinary error-state attitude filter, the
kind found in autopilots, written without any knowledge of drift models:

- a *nominal* attitude ``R`` (body to NED) is propagated with the gyro;
- the filter state is the small navigation-frame attitude error ``psi``
  with ``R_true = Exp(psi) R``; the gyro is the input, so over one step
  ``T``  ``psi += -T Rbar (gyro error)`` where ``Rbar`` is the mean attitude
  over the step -- the ``angle += dt * (gyro - drift)`` input coupling, turned
  into the navigation frame;
- measurements: accelerometer tilt (``(R f_b)_xy / g = [psi_y, -psi_x]``)
  when the vehicle is not accelerating, and an attitude or heading
  reference (``Log(R_ref R^T) = psi``);
- after each update ``psi`` is folded into ``R`` and reset to zero.

Drift states come from :func:`driftkf.augment` with input coupling
(``input_states``): the estimator only rotates the coupling block of ``F``
by the current attitude each step, reading where it is from the
:class:`~driftkf.augment.AugmentIndex`. Any drift model -- a random-walk
bias, a fitted ARIMA, a Gauss-Markov sum -- plugs in the same way. See
``docs/attitude_plugin.md``.

References
----------
.. [1] J. Sola, "Quaternion kinematics for the error-state Kalman filter",
   arXiv:1711.02508, 2017 (error-state attitude filtering, reset).
.. [2] F. L. Markley, "Attitude error representations for Kalman filtering",
   J. Guidance, Control, and Dynamics 26(2), 2003.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
from filterpy.kalman import KalmanFilter
from filterpy.kalman import update as kf_update

from ._errors import InputError
from ._geometry import matrix_angle, matrix_to_rotvec, rotvec_to_matrix
from .augment import augment
from .simulation import integrate_rates

if TYPE_CHECKING:
    from .augment import AugmentIndex
    from .models import DriftModel
    from .statespace import StateSpace


__all__ = ["AttitudeEstimator", "AttitudeResult", "ImuBlocks", "imu_blocks", "rotation_error"]


def rotation_error(R_est: np.ndarray, R_true: np.ndarray) -> np.ndarray:
    """Angle in rad between stacks of rotation matrices ``(m, 3, 3)``."""
    return matrix_angle(R_est, R_true)


@dataclass
class ImuBlocks:
    """IMU data grouped into filter steps of ``average`` samples (precomputed, vectorised).

    Attributes
    ----------
    dt : float
        Filter step, s.
    delta : ndarray (m, 3, 3)
        Attitude change over each step from the raw gyro (body frame).
    mean_partial : ndarray (m, 3, 3)
        Mean over the step of the partial rotations from its start: the
        gyro error ``b`` turns the attitude by ``-T R mean_partial b``.
    accel_rel : ndarray (m, 3)
        Mean specific force over the step, rotated to the step's start frame.
    accel_ok : ndarray (m,) bool
        Every sample of the step is flagged usable for tilt.
    gyro_mean : ndarray (m, 3)
        Block means of the gyro (what a drift model at this step sees).
    end_index : ndarray (m,) int
        Sample index at the end of each step (the attitude after it).
    """

    dt: float
    delta: np.ndarray
    mean_partial: np.ndarray
    accel_rel: np.ndarray
    accel_ok: np.ndarray
    gyro_mean: np.ndarray
    end_index: np.ndarray


def imu_blocks(
    gyro: npt.ArrayLike,
    accel: npt.ArrayLike,
    fs: float,
    average: int,
    accel_ok: npt.ArrayLike | None = None,
) -> ImuBlocks:
    """Group gyro (rad/s) and accelerometer (m/s^2) samples into filter steps.

    Parameters
    ----------
    gyro, accel : ndarray (n, 3)
    fs : float
        Hz.
    average : int
        Samples per filter step (the step is ``average / fs``).
    accel_ok : ndarray (n,) bool, optional
        Samples whose accelerometer tilt is usable (default all).
    """
    gyro = np.asarray(gyro, dtype=np.float64)
    accel = np.asarray(accel, dtype=np.float64)
    n = gyro.shape[0]
    N = int(average)
    m = (n - 1) // N
    if m < 1:
        raise InputError(f"{n} samples do not fill one filter step of {N}")
    G = integrate_rates(gyro[: m * N + 1], fs).as_matrix()  # G[j]: attitude after j samples
    starts = np.arange(m) * N
    Gs_T = np.transpose(G[starts], (0, 2, 1))
    delta = Gs_T @ G[starts + N]
    # Partial rotations P_j = G[start]^T G[j] for every sample j of each block.
    Gb = G[: m * N].reshape(m, N, 3, 3)
    P = np.einsum("kji,knjl->knil", G[starts], Gb)
    mean_partial = P.mean(axis=1)
    a = accel[: m * N].reshape(m, N, 3)
    accel_rel = np.einsum("knij,knj->ki", P, a) / N
    ok = np.ones(n, bool) if accel_ok is None else np.asarray(accel_ok, bool)
    accel_ok_b = np.asarray(ok[: m * N].reshape(m, N).all(axis=1))
    return ImuBlocks(
        dt=N / fs,
        delta=delta,
        mean_partial=mean_partial,
        accel_rel=accel_rel,
        accel_ok=accel_ok_b,
        gyro_mean=gyro[: m * N].reshape(m, N, 3).mean(axis=1),
        end_index=starts + N,
    )


@dataclass
class AttitudeResult:
    """What :meth:`AttitudeEstimator.run` returns (one row per filter step).

    Attributes
    ----------
    R : ndarray (m, 3, 3)
        Estimated attitude (body to NED) at the end of each step.
    x : ndarray (m, n)
        Filter state after each update (attitude error part reset to 0).
    drift : ndarray (m, 3)
        Drift estimate per gyro axis (0 where no drift state), rad/s.
    drift_std : ndarray (m, 3)
        Its standard deviation.
    psi_std : ndarray (m, 3)
        Standard deviation of the attitude error states, rad.
    """

    R: np.ndarray
    x: np.ndarray
    drift: np.ndarray
    drift_std: np.ndarray
    psi_std: np.ndarray


def _checked_reference(
    reference: npt.ArrayLike | None, reference_valid: npt.ArrayLike | None, m: int
) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The reference of :meth:`AttitudeEstimator.run` as ``(m, 3, 3)`` floats and its use
    mask as ``(m, 3)`` bools (default: every axis where the matrix is finite), or
    ``(None, None)`` without a reference; InputError on any other shape."""
    if reference is None:
        return None, None
    ref = np.asarray(reference, dtype=np.float64)
    if ref.shape != (m, 3, 3):
        raise InputError(f"reference has shape {ref.shape}; the {m} filter steps need ({m}, 3, 3)")
    if reference_valid is None:
        # a rotation is measured whole or not at all: one non-finite entry voids the step
        finite = np.asarray(np.isfinite(ref).all(axis=(1, 2)))
        return ref, np.repeat(finite[:, None], 3, axis=1)
    valid = np.asarray(reference_valid)
    if valid.shape != (m, 3):
        raise InputError(
            f"reference_valid has shape {valid.shape}; the {m} filter steps need ({m}, 3)"
        )
    return ref, valid.astype(bool)


class AttitudeEstimator:
    """Error-state 3-axis attitude filter on filterpy (gyro input, tilt + reference updates).

    Parameters
    ----------
    dt : float
        Filter step, s.
    gyro_noise_density : float or (3,)
        Angle random walk of the gyro, rad/s/sqrt(Hz): process noise ``N^2 dt`` per step.
    tilt_sigma : float
        Standard deviation of one tilt measurement (rad), e.g. accelerometer
        noise / g / sqrt(samples per step).
    reference_sigma : float or (3,)
        Standard deviation of the attitude/heading reference per axis, rad.
    angle_sigma0 : float
        Initial attitude uncertainty, rad.

    Attributes
    ----------
    kf : filterpy.kalman.KalmanFilter
        ``dim_x = 3`` (``psi``), ``dim_z = 5`` (tilt x, tilt y, reference x, y, z).
        Replace it with an augmented copy through :meth:`with_drift`.
    index : driftkf.augment.AugmentIndex or None
    """

    #: Rows of z: tilt (2) then reference (3).
    H_HOST = np.array(
        [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    )

    def __init__(
        self,
        dt: float,
        *,
        gyro_noise_density: float,
        tilt_sigma: float,
        reference_sigma: float,
        angle_sigma0: float = 0.05,
    ) -> None:
        self.dt = float(dt)
        nd = np.broadcast_to(np.asarray(gyro_noise_density, dtype=np.float64), (3,))
        rs = np.broadcast_to(np.asarray(reference_sigma, dtype=np.float64), (3,))
        kf = KalmanFilter(dim_x=3, dim_z=5)
        kf.x = np.zeros(3)
        kf.F = np.eye(3)
        kf.Q = np.diag(nd**2 * self.dt)
        kf.H = self.H_HOST.copy()
        kf.R = np.diag(np.r_[tilt_sigma**2, tilt_sigma**2, rs**2])
        kf.P = np.eye(3) * angle_sigma0**2
        self.kf = kf
        self.index: AugmentIndex | None = None
        self.drift_axes: list[int] = []

    def with_drift(
        self,
        drift: Sequence[DriftModel | StateSpace],
        axes: Sequence[int] = (0, 1, 2),
        **augment_kw: Any,
    ) -> AttitudeEstimator:
        """A copy with drift states for the gyro ``axes``, added by :func:`driftkf.augment`.

        ``drift`` holds one model per axis (a fitted DriftModel or a
        StateSpace at any step ``augment`` can convert to ``dt``). The
        estimator itself never looks inside them.
        """
        axes = [int(a) for a in axes]
        if len(drift) != len(axes):
            raise InputError(f"{len(drift)} drift models for {len(axes)} axes")
        new = object.__new__(type(self))
        new.__dict__.update(self.__dict__)
        new.kf, new.index = augment(
            self.kf,
            list(drift),
            input_states=[[a] for a in axes],
            dt=self.dt,
            host_names=["psi_x", "psi_y", "psi_z"],
            **augment_kw,
        )
        new.drift_axes = axes
        return new

    def run(
        self,
        blocks: ImuBlocks,
        R0: npt.ArrayLike,
        *,
        reference: np.ndarray | None = None,
        reference_valid: np.ndarray | None = None,
        gravity: float = 9.80665,
    ) -> AttitudeResult:
        """Filter a whole recording.

        Parameters
        ----------
        blocks : ImuBlocks
            The IMU data at the filter step (:func:`imu_blocks`).
        R0 : ndarray (3, 3)
            Initial attitude (e.g. from a still alignment).
        reference : ndarray (m, 3, 3), optional
            Attitude reference at the end of each step.
        reference_valid : ndarray (m, 3) bool, optional
            Which navigation axes of the reference to use at each step
            (z alone: a heading reference). Default: every axis of the steps
            whose reference is finite (a NaN matrix is a step without one).

        Returns
        -------
        AttitudeResult

        Notes
        -----
        The filter's state and covariance after the last step stay in ``self.kf``: a
        recording cut in chunks and run chunk after chunk (each from the previous chunk's
        last attitude) gives the numbers of one run over the whole.

        Raises
        ------
        InputError
            The blocks' step is not the estimator's, or ``reference`` is not
            ``(m, 3, 3)`` or ``reference_valid`` not ``(m, 3)`` for the ``m``
            steps of ``blocks``.
        """
        if abs(blocks.dt - self.dt) > 1e-9 * self.dt:
            raise InputError(
                f"IMU blocks have step {blocks.dt} s; the estimator runs at {self.dt} s"
            )
        kf = self.kf
        m = blocks.delta.shape[0]
        reference, reference_valid = _checked_reference(reference, reference_valid, m)
        n = kf.dim_x
        F = kf.F.copy()
        cols = np.zeros(n, bool)
        readouts = np.zeros((3, n))
        if self.index is not None:
            for j, ax in enumerate(self.drift_axes):
                cols[self.index.drifts[j]] = True
                readouts[ax] = self.index.readout(j)
        coupling0 = F[:3, cols].copy()
        H_full, R_full = kf.H, kf.R
        x, P = kf.x.reshape(n).copy(), kf.P.copy()
        Rn = np.asarray(R0, dtype=np.float64).copy()
        out_R = np.empty((m, 3, 3))
        out_x = np.empty((m, n))
        out_std = np.empty((m, 3))
        out_psi = np.empty((m, 3))
        rows = np.zeros(5, bool)
        for k in range(m):
            # Predict: rotate the input coupling by the mean attitude over the step.
            F[:3, cols] = (Rn @ blocks.mean_partial[k]) @ coupling0
            kf.x, kf.P, kf.F = x, P, F
            kf.predict()
            x, P = kf.x, kf.P
            f_n = Rn @ blocks.accel_rel[k]
            Rn = Rn @ blocks.delta[k]
            rows[:] = False
            z = np.empty(5)
            if blocks.accel_ok[k]:
                rows[:2] = True
                z[:2] = f_n[:2] / gravity
            if reference is not None and reference_valid is not None:
                valid = reference_valid[k]
                if valid.any():
                    rows[2:] = valid
                    z[2:] = matrix_to_rotvec(reference[k] @ Rn.T)
            if rows.any():
                x, P = kf_update(x, P, z[rows], R_full[np.ix_(rows, rows)], H_full[rows])
            # Reset: fold the attitude error into the nominal attitude.
            Rn = rotvec_to_matrix(x[:3]) @ Rn
            if k % 1000 == 999:  # keep R orthonormal against rounding over long runs
                u, _, vt = np.linalg.svd(Rn)
                Rn = u @ vt
            x = x.copy()
            x[:3] = 0.0
            out_R[k] = Rn
            out_x[k] = x
            out_psi[k] = np.sqrt(np.diag(P)[:3])
            out_std[k] = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", readouts, P, readouts), 0.0))
        # The final state stays in the filter (the next chunk of a recording continues from
        # it); its model goes back to the unrotated coupling that the next run rotates.
        F[:3, cols] = coupling0
        kf.x, kf.P, kf.F = x, P, F
        return AttitudeResult(
            R=out_R, x=out_x, drift=out_x @ readouts.T, drift_std=out_std, psi_std=out_psi
        )

    def drift_forecast(self, states: np.ndarray, steps: int) -> np.ndarray:
        """Drift per axis predicted ``steps`` filter steps after each row of ``states``.

        Uses the drift blocks of the augmented ``F`` (the host rows are not
        involved): ``readout @ F_d^steps x``. Returns ``(m, 3)``.
        """
        out = np.zeros((states.shape[0], 3))
        if self.index is None:
            return out
        Fd = self.kf.F.copy()
        Fd[:3, :] = 0.0
        Fk = np.linalg.matrix_power(Fd, int(steps))
        for j, ax in enumerate(self.drift_axes):
            out[:, ax] = states @ (self.index.readout(j) @ Fk)
        return out

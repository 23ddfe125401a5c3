"""The two Kalman-filter set-ups of log correction, built by ``augment_matrices``.

Both are the drift model's state space at the log step (:func:`drift_at_log_step`) coupled
to a host by the same function that couples a drift into a filterpy filter
(:func:`driftkf.augment`), so the correction runs the augmentation the docs describe:

Still-segment mode (measurement coupling)
    A host with no states and one measurement row: on still samples the gyro measures
    the drift, ``z = H x + v``, ``v ~ N(0, r)`` with ``r`` the gyro's white-noise
    variance at the log step plus the model's white part (``R[0, 0] += R_d``). Outside
    still segments the gyro also measures the vehicle's motion, so those steps are
    predict-only (NaN measurement).

Attitude-reference mode (input coupling)
    One host state per axis, ``a = -(integral of the drift)``, driven by the gyro:
    ``a[k+1] = a[k] - dt * H x[k] + w`` (``input_states=0``: ``F[0, drift] = -dt H``,
    ``Q[0, 0] += dt^2 R_d``), measured where a reference attitude sample falls:
    ``z = a + v``. ``z`` is the integrated reference body rotation minus the integrated
    gyro (:mod:`driftkf.correction._attitude_ref`), so the known input is folded into the
    measurement and the model stays time-invariant. A second host measurement row with
    no host column is the gyro itself on still samples (``measurement_rows=1``:
    ``z = H x + v``), so the still periods of a flight log anchor the drift as in the
    still mode.

Both run through :func:`driftkf.kalman.filter_readout`, which returns only the filtered
(or smoothed) drift ``H x`` and its variance per step, never the full state history, so
an hour at 400 Hz stays small in memory.
"""

from __future__ import annotations

import math

import numpy as np

from .._errors import ModelError, StepError
from ..augment import AugmentIndex, augment_matrices
from ..kalman import LinearModel
from ..statespace import HoldSchedule, StateSpace, step_ratio
from ._robust import finite_or_nan

__all__ = [
    "drift_at_log_step",
    "step_report",
    "still_filter_model",
    "attitude_filter_model",
    "attitude_axis_filter",
    "attitude_axis_model",
    "reference_slots",
]

#: The host angle's initial variance (rad^2) in attitude mode: diffuse, so the
#: first reference sample sets it.
HOST_P0 = 1.0

#: The attitude mode integrates the gyro between reference samples; below this
#: rate (Hz) the logged gyro is a sparse snapshot (telemetry at 1-4 Hz) whose
#: integral says nothing about the motion in between, so ``auto`` does not
#: use it (and an explicit reference gets a warning).
ATTITUDE_MIN_GYRO_HZ = 10.0

#: Variance floor (rad/s)^2 of the still-mode measurement noise, so a model
#: with no white part still has a well-posed update.
_R_FLOOR = 1e-14

#: Relative tolerance of the step match. Two steps that agree to this are the
#: same step measured through different timestamp jitter (a model fitted on one
#: 25 Hz log and a 25 Hz log whose median interval is 0.0399885 s instead of
#: 0.04 s): the model is used at the log step as it is (or as the nearest
#: integer multiple / fraction). 1 % of a step changes a first-order model's
#: correlation time by 1 %, far less than a fit on minutes of still data
#: resolves; a model with a continuous form is still converted exactly.
STEP_RTOL = 1e-2


def _same_step(a, b, rtol=1e-9):
    return math.isclose(a, b, rel_tol=rtol, abs_tol=0.0)


def drift_at_log_step(ss: StateSpace, dt_log: float) -> tuple[StateSpace | HoldSchedule, str]:
    """A drift model brought to the log's step ``dt_log`` (seconds), and how, in words.

    - same step: used as is;
    - otherwise :meth:`StateSpace.to_step`: exact for an integer multiple of
      the model step or any step when the model has a continuous form
      (Gauss-Markov, random walk, rate ramp);
    - a log ``k`` times faster than a model without a continuous form: the
      drift is held between model steps (``to_step(dt, method="hold")``, a
      :class:`~driftkf.statespace.HoldSchedule`);
    - a ratio within :data:`STEP_RTOL` of an integer ``k`` (timestamp
      jitter): the model is taken as ``k`` log steps per model step (``k = 1``:
      as it is), and the description says so;
    - anything else: :class:`StepError`, never a silent same-rate assumption.

    The result is at ``dt_log`` to :data:`STEP_RTOL`: pass that as ``step_rtol`` to
    :func:`driftkf.augment.augment_matrices` (the filter builders here do).
    """
    dt_log = float(dt_log)
    if _same_step(ss.dt, dt_log):
        return ss, "none (same step)"
    try:
        conv = ss.to_step(dt_log)
        how = (
            "exact: integer multiple of the model step"
            if _is_multiple(dt_log, ss.dt)
            else "exact: continuous-time form discretised at the log step"
        )
        return conv, how
    except StepError as exc_exact:
        try:
            sched = ss.to_step(dt_log, method="hold")
        except StepError:
            near = _within_tolerance(ss, dt_log)
            if near is None:
                raise StepError(
                    f"model step {ss.dt:g} s and log step {dt_log:g} s cannot be "
                    f"reconciled (they differ by more than the {STEP_RTOL:.0%} "
                    f"timestamp-jitter tolerance from an integer ratio): "
                    f"{exc_exact}"
                ) from None
            return near
    return sched, f"hold: drift held over {_hold_factor(sched)} log steps per model step"


def _within_tolerance(ss, dt_log):
    """The model for a log step within STEP_RTOL of k model steps or 1/k of one, else None.

    The model is converted to the nearby exact step (``k * ss.dt`` or
    ``ss.dt / k``) and then run at ``dt_log``: the step error is the jitter.
    """
    jitter = f"within the {STEP_RTOL:.0%} step tolerance (timestamp jitter)"
    k = step_ratio(dt_log, ss.dt, rtol=STEP_RTOL)
    if k is not None:
        conv = ss if k == 1 else ss.to_step(k * ss.dt)
        how = (
            f"none: model step {ss.dt:.9g} s used at the log step {dt_log:.9g} s, {jitter}"
            if k == 1
            else f"exact: {k} model steps per log step, {jitter}"
        )
        return conv, how
    k_fast = step_ratio(ss.dt, dt_log, rtol=STEP_RTOL)
    if k_fast is None:
        return None
    sched = ss.to_step(ss.dt / k_fast, method="hold")
    return sched, f"hold: drift held over {_hold_factor(sched)} log steps per model step, {jitter}"


def _hold_factor(model):
    """Filter steps per model step of a held model (1 for one converted exactly)."""
    return model.k if isinstance(model, HoldSchedule) else 1


def _is_multiple(dt_big, dt_small):
    r = dt_big / dt_small
    return round(r) >= 1 and abs(r - round(r)) <= 1e-9 * r


def step_report(ss: StateSpace, dt_log: float, how: str, smoothed: bool) -> dict:
    """The ``step`` entry of a channel in ``summary.json``: model and log step, the
    conversion (:func:`drift_at_log_step`), the number of states, filter or smoother."""
    return {
        "model_step_s": ss.dt,
        "log_step_s": float(dt_log),
        "conversion": how,
        "states": int(ss.n_states),
        "estimate": "smoother" if smoothed else "filter",
    }


def still_filter_model(
    drift: StateSpace | HoldSchedule, dt_log: float, r_white: float
) -> tuple[LinearModel, AugmentIndex]:
    """The still-segment filter (measurement coupling) of a drift model at the log step.

    ``r_white`` (rad/s)^2 is the measurement noise of the logged gyro (e.g. its
    quantisation); the model's white part adds to it.
    """
    host = LinearModel(
        F=np.zeros((0, 0)),
        Q=np.zeros((0, 0)),
        H=np.zeros((1, 0)),
        R=np.array([[float(r_white)]]),
        x0=np.zeros(0),
        P0=np.zeros((0, 0)),
    )
    model, index = augment_matrices(host, drift, dt=dt_log, measurement_rows=0, step_rtol=STEP_RTOL)
    if not model.R[0, 0] > 0:
        raise ModelError("still-segment filter needs a positive measurement noise variance")
    return model, index


def attitude_filter_model(
    drift: StateSpace | HoldSchedule,
    dt_log: float,
    r_att: float,
    q_angle: float,
    r_still: float,
) -> tuple[LinearModel, AugmentIndex]:
    """The attitude-reference filter: host angle state + drift states (input coupling).

    Two measurement rows: the reference (``z = a + v``, variance ``r_att``)
    wherever a reference sample falls, and, on still samples, the gyro itself
    (``z = H x + v``, variance ``r_still``: the still-segment measurement).

    Parameters
    ----------
    drift : StateSpace or HoldSchedule
        The drift model at the log step (:func:`drift_at_log_step`).
    dt_log : float
        The log step (s).
    r_att : float
        Variance (rad^2) of the reference attitude's noise.
    q_angle : float
        Variance (rad^2) per step of the host angle from the gyro's white
        noise, ``dt**2 * r_white``; the model's white part adds to it.
    r_still : float
        Variance (rad/s)^2 of the gyro measurement on still samples (the
        model's white part adds to it).
    """
    host = LinearModel(
        F=np.ones((1, 1)),
        Q=np.array([[float(q_angle)]]),
        H=np.array([[1.0], [0.0]]),
        R=np.diag([float(r_att), float(r_still)]),
        x0=np.zeros(1),
        P0=np.array([[HOST_P0]]),
    )
    return augment_matrices(
        host,
        drift,
        dt=dt_log,
        measurement_rows=1,
        input_states=0,
        step_rtol=STEP_RTOL,
        host_names=["angle"],
    )


# ------------------------------------------------------------- shared by correction and validation


def _still_mask(times, segments):
    """Samples inside any of the (sorted, disjoint) segments."""
    return _in_segments(times, segments)


def _in_segments(times, segments):
    if not segments:
        return np.zeros(np.shape(times), bool)
    edges = np.asarray(segments, dtype=np.float64).ravel()
    # inside [a, b] <=> an odd number of edges <= t, or t equal to a segment's end
    k = np.searchsorted(edges, times, side="right")
    inside = (k % 2) == 1
    inside |= np.isin(times, edges[1::2])
    return inside


def _r_white(channel):
    """Measurement noise of the logged value itself: its quantisation (uniform, q^2/12)."""
    q = channel.quantisation
    return (q * q / 12.0 if q else 0.0) + _R_FLOOR


def _white_variance_on_still(values, mask):
    """White-noise variance of the still samples: var(first differences) / 2.

    First differences of white noise have twice its variance, while a slow
    drift barely changes from one sample to the next; only pairs of
    consecutive still samples are used.
    """
    both = mask[1:] & mask[:-1]
    d = np.diff(values)[both]
    d = d[np.isfinite(d)]  # a non-finite sample is missing, not noise
    return float(np.var(d) / 2.0) if d.size >= 2 else 0.0


def reference_slots(grid, times, t_ref):
    """Grid step of each reference sample: that of the first gyro sample at or after it
    (on the grid's repaired times, :mod:`driftkf.correction._timegrid`)."""
    t = grid.times if grid.times is not None else times
    return grid.slots[np.clip(np.searchsorted(t, t_ref), 0, t.size - 1)]


def attitude_axis_model(
    grid, channel, model, mask, r_att: float
) -> tuple[LinearModel, AugmentIndex, str]:
    """(filter model, index, step conversion) of the attitude-mode filter of one gyro axis
    (still samples ``mask``); ``index.models[0]`` is the drift model at the log step."""
    drift, how = drift_at_log_step(model.state_space(), grid.dt)
    r = _r_white(channel)
    r_still = r + (
        0.0 if drift.R > 0 else _white_variance_on_still(finite_or_nan(channel.values), mask)
    )
    lm, index = attitude_filter_model(drift, grid.dt, r_att, grid.dt * grid.dt * r, r_still)
    return lm, index, how


def attitude_axis_filter(grid, times, t_ref, z_ref, r_att, channel, model, segments):
    """The attitude-mode filter of one gyro axis: (filter model, index, step conversion,
    measurements per grid step).

    Each reference measurement ``z_ref`` (at ``t_ref``) measures the host angle at the
    gyro step it falls in (:func:`reference_slots`); on still samples the gyro itself
    measures the drift.
    """
    mask = _still_mask(grid.times if grid.times is not None else times, segments)
    lm, index, how = attitude_axis_model(grid, channel, model, mask, r_att)
    zs = np.full((grid.n_grid, 2), np.nan)
    zs[reference_slots(grid, times, t_ref), 0] = z_ref
    zs[grid.slots[mask], 1] = finite_or_nan(channel.values)[mask]
    return lm, index, how, zs

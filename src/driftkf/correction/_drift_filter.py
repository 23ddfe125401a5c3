"""The two Kalman-filter set-ups of log correction, and the run that reads the drift out.

Still-segment mode (measurement coupling)
    The drift model's states ``x`` and, on still samples, the gyro as a
    measurement of the drift: ``z = H x + v``, ``v ~ N(0, r)`` with ``r``
    the gyro's white-noise variance at the log step. Outside still segments
    the gyro also measures the vehicle's motion, so those steps are
    predict-only (NaN measurement).

Attitude-reference mode (input coupling)
    One host state per axis, ``a = -(integral of the drift)``, driven by the
    gyro: ``a[k+1] = a[k] - dt * H x[k] + w`` (the drift enters the host's
    row of F: the off-diagonal block of ``driftkf.augment``'s input
    coupling), measured where a reference attitude sample falls:
    ``z = a + v``. ``z`` is the integrated reference body rotation minus the
    integrated gyro (:mod:`driftkf.correction._attitude_ref`), so the known input is
    folded into the measurement and the model stays time-invariant.

Both run through :func:`run_readout`, which returns only the filtered drift
``H x`` and its variance per step (the readout), never the full state
history, so an hour at 400 Hz stays small in memory.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._errors import ModelError, StepError
from ..statespace import step_ratio
from ._robust import finite_or_nan

__all__ = [
    "StepPlan",
    "plan_step",
    "still_model",
    "attitude_model",
    "run_readout",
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


@dataclass
class StepPlan:
    """A drift model made ready to run at the log's step.

    ``F``/``Q`` are ``(n, n)``, or ``(k, n, n)`` for a model held between its
    steps (step ``i`` uses index ``i % k``). ``R`` is the model's white part
    at the log step. ``how`` says in words what was done.
    """

    F: np.ndarray
    Q: np.ndarray
    H: np.ndarray
    R: float
    x0: np.ndarray
    P0: np.ndarray
    dt: float
    model_dt: float
    how: str
    estimate: str = "filter"

    @property
    def n_states(self):
        return self.H.shape[0]

    def to_dict(self):
        return {
            "model_step_s": self.model_dt,
            "log_step_s": self.dt,
            "conversion": self.how,
            "states": int(self.n_states),
            "estimate": self.estimate,
        }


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


def plan_step(ss, dt_log):
    """Reconcile a drift model's step with the log's step ``dt_log`` (seconds).

    - same step: used as is;
    - otherwise :meth:`StateSpace.to_step`: exact for an integer multiple of
      the model step or any step when the model has a continuous form
      (Gauss-Markov, random walk, rate ramp);
    - a log ``k`` times faster than a model without a continuous form: the
      drift is held between model steps (``to_step(dt, method="hold")``);
    - a ratio within :data:`STEP_RTOL` of an integer ``k`` (timestamp
      jitter): the model is taken as ``k`` log steps per model step (``k = 1``:
      as it is), and the plan says so;
    - anything else: :class:`StepError`, never a silent same-rate assumption.
    """
    dt_log = float(dt_log)
    if _same_step(ss.dt, dt_log):
        return StepPlan(ss.F, ss.Q, ss.H, ss.R, ss.x0, ss.P0, dt_log, ss.dt, "none (same step)")
    to_step = getattr(ss, "to_step", None)
    if to_step is None:
        raise StepError(
            f"model step {ss.dt:g} s differs from the log step {dt_log:g} s and this "
            f"driftkf has no step conversion"
        )
    try:
        conv = to_step(dt_log)
        how = (
            "exact: integer multiple of the model step"
            if _is_multiple(dt_log, ss.dt)
            else "exact: continuous-time form discretised at the log step"
        )
        return StepPlan(conv.F, conv.Q, conv.H, conv.R, conv.x0, conv.P0, dt_log, ss.dt, how)
    except StepError as exc_exact:
        try:
            sched = to_step(dt_log, method="hold")
        except StepError:
            plan = _plan_within_tolerance(ss, dt_log)
            if plan is None:
                raise StepError(
                    f"model step {ss.dt:g} s and log step {dt_log:g} s cannot be "
                    f"reconciled (they differ by more than the {STEP_RTOL:.0%} "
                    f"timestamp-jitter tolerance from an integer ratio): "
                    f"{exc_exact}"
                ) from None
            return plan
    Fs, Qs = sched.periodic()
    return StepPlan(
        Fs,
        Qs,
        sched.move.H,
        sched.move.R,
        sched.model.x0,
        sched.model.P0,
        dt_log,
        ss.dt,
        f"hold: drift held over {sched.k} log steps per model step",
    )


def _plan_within_tolerance(ss, dt_log):
    """The plan for a log step within STEP_RTOL of k model steps or 1/k of one, else None.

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
        return StepPlan(conv.F, conv.Q, conv.H, conv.R, conv.x0, conv.P0, dt_log, ss.dt, how)
    k_fast = step_ratio(ss.dt, dt_log, rtol=STEP_RTOL)
    if k_fast is None:
        return None
    sched = ss.to_step(ss.dt / k_fast, method="hold")
    Fs, Qs = sched.periodic()
    return StepPlan(
        Fs,
        Qs,
        sched.move.H,
        sched.move.R,
        sched.model.x0,
        sched.model.P0,
        dt_log,
        ss.dt,
        f"hold: drift held over {sched.k} log steps per model step, {jitter}",
    )


def _is_multiple(dt_big, dt_small):
    r = dt_big / dt_small
    return round(r) >= 1 and abs(r - round(r)) <= 1e-9 * r


def still_model(plan, r_white):
    """Matrices of the still-segment filter (measurement coupling).

    ``r_white`` adds to the model's own white part ``plan.R`` (e.g. the
    quantisation noise of the logged values).
    """
    r = float(r_white) + float(plan.R)
    if not r > 0:
        raise ModelError("still-segment filter needs a positive measurement noise variance")
    return {
        "F": plan.F,
        "Q": plan.Q,
        "Hm": plan.H.copy(),
        "R": r,
        "x0": plan.x0,
        "P0": plan.P0,
        "readout": plan.H.copy(),
    }


def attitude_model(plan, r_att, q_angle, r_still):
    """Matrices of the attitude-reference filter: host angle state + drift states.

    Two measurement rows: the reference (``z = a + v``, variance ``r_att``)
    wherever a reference sample falls, and, on still samples, the gyro itself
    (``z = H x + v``, variance ``r_still``: the still-segment measurement),
    so the still periods of a flight log anchor the drift as in the still
    mode.

    Parameters
    ----------
    plan : StepPlan
    r_att : float
        Variance (rad^2) of the reference attitude's noise.
    q_angle : float
        Variance (rad^2) per step of the host angle from the gyro's white
        noise, ``dt**2 * r_white``; the model's white part adds to it.
    r_still : float
        Variance (rad/s)^2 of the gyro measurement on still samples (the
        model's white part adds to it).
    """
    n = plan.n_states
    dt = plan.dt
    Fd = plan.F if plan.F.ndim == 3 else plan.F[None]
    Qd = plan.Q if plan.Q.ndim == 3 else plan.Q[None]
    p = Fd.shape[0]
    F = np.zeros((p, n + 1, n + 1))
    F[:, 0, 0] = 1.0
    F[:, 0, 1:] = -dt * plan.H  # input coupling: angle -= dt * drift
    F[:, 1:, 1:] = Fd
    Q = np.zeros((p, n + 1, n + 1))
    Q[:, 0, 0] = float(q_angle) + dt * dt * float(plan.R)
    Q[:, 1:, 1:] = Qd
    Hm = np.zeros((2, n + 1))
    Hm[0, 0] = 1.0
    Hm[1, 1:] = plan.H
    R = np.diag([float(r_att), float(r_still) + float(plan.R)])
    x0 = np.concatenate([[0.0], plan.x0])
    P0 = np.zeros((n + 1, n + 1))
    P0[0, 0] = HOST_P0
    P0[1:, 1:] = plan.P0
    readout = np.concatenate([[0.0], plan.H])
    if p == 1:
        F, Q = F[0], Q[0]
    return {"F": F, "Q": Q, "Hm": Hm, "R": R, "x0": x0, "P0": P0, "readout": readout}


def run_readout(model, zs, *, smooth=True):
    """Filter (and smooth) measurements ``zs`` (NaN = missing) and read the drift out.

    Returns
    -------
    mean, var : ndarray, shape (n_steps,)
        Drift ``readout @ x`` and its variance: smoothed (given every
        measurement) when ``smooth`` and the smoother fits in memory, else
        filtered (given the past).
    smoothed : bool
    """
    from ._kalman_backend import filter_readout, smoother_fits

    smooth = bool(smooth) and smoother_fits(np.shape(zs)[0], model["x0"].shape[0])
    mean, var = filter_readout(
        model["F"],
        model["Q"],
        model["Hm"],
        model["R"],
        model["x0"],
        model["P0"],
        zs,
        model["readout"],
        smooth=smooth,
    )
    return mean, var, smooth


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


def attitude_axis_model(grid, channel, model, mask, r_att):
    """(plan, matrices) of the attitude-mode filter of one gyro axis (still samples ``mask``)."""
    plan = plan_step(model.state_space(), grid.dt)
    r = _r_white(channel)
    r_still = r + (
        0.0 if plan.R > 0 else _white_variance_on_still(finite_or_nan(channel.values), mask)
    )
    return plan, attitude_model(plan, r_att, grid.dt * grid.dt * r, r_still)


def attitude_axis_filter(grid, times, t_ref, z_ref, r_att, channel, model, segments):
    """The attitude-mode filter of one gyro axis: (plan, matrices, measurements per grid step).

    Each reference measurement ``z_ref`` (at ``t_ref``) measures the host angle at the
    gyro step it falls in (:func:`reference_slots`); on still samples the gyro itself
    measures the drift.
    """
    mask = _still_mask(grid.times if grid.times is not None else times, segments)
    plan, m = attitude_axis_model(grid, channel, model, mask, r_att)
    zs = np.full((grid.n_grid, 2), np.nan)
    zs[reference_slots(grid, times, t_ref), 0] = z_ref
    zs[grid.slots[mask], 1] = finite_or_nan(channel.values)[mask]
    return plan, m, zs

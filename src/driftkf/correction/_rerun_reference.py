"""Validation's filter states the slow, obvious way: one batch filter from the start per origin.

``driftkf validate`` keeps the state of one causal pass at every origin
(:func:`driftkf.correction._validation._causal_states`). What one writes without that design
runs :func:`driftkf.kalman.batch_filter` over every grid step from the log's start up to
each origin and takes its last state. That is the oracle of the one-pass design
(``tests/test_validation.py``) and the baseline of its speed (``benchmarks/bench_validate.py``);
it lives here, beside the code it checks, so that both import it as they import the
validation internals, and neither imports the other.
"""

from __future__ import annotations

import numpy as np

from ..augment import AugmentIndex
from ..kalman import LinearModel, batch_filter

__all__ = ["origin_slots", "states_rerun_to_each_origin"]


def origin_slots(grid, times: np.ndarray, origins: np.ndarray) -> np.ndarray:
    """Grid step of the last gyro sample at or before each origin time (s): ``(k,)`` ints.

    Parameters
    ----------
    grid : driftkf.correction._timegrid.TimeGrid
        The IMU's time grid (``slots``: the grid step of each sample).
    times : ndarray (n,)
        The IMU's sample times, s, increasing.
    origins : ndarray (k,)
        Origin times, s.
    """
    last = np.searchsorted(times, np.asarray(origins, dtype=np.float64), side="right") - 1
    return np.asarray(grid.slots[last])


def states_rerun_to_each_origin(
    model: LinearModel,
    index: AugmentIndex,
    zs: np.ndarray,
    slots: np.ndarray,
    *,
    steady_state: bool = False,
) -> np.ndarray:
    """Last state of ``batch_filter`` over grid steps ``0 .. s`` for every ``s`` in ``slots``.

    Parameters
    ----------
    model : LinearModel
        One axis' filter model, as :func:`._drift_filter.attitude_axis_filter` gives it.
    index : AugmentIndex
        Its index (the readout is that of the first drift block).
    zs : ndarray (n_grid, 2)
        The measurements per grid step (NaN: none), from the same call.
    slots : ndarray (k,) int
        Grid steps to stop after (:func:`origin_slots`).
    steady_state : bool
        Passed to ``batch_filter``: False runs the full covariance recursion, as the
        one causal pass does; True lets the reference switch to the steady-state gain.

    Returns
    -------
    ndarray (k, n)
        The filtered state after grid step ``s``, one row per slot.
    """
    return np.array(
        [
            batch_filter(
                zs[: int(s) + 1],
                F=model.F,
                H=model.H,
                Q=model.Q,
                R=model.R,
                x0=model.x0,
                P0=model.P0,
                store="readout",
                readout=index.readout(0),
                steady_state=steady_state,
            ).x_last
            for s in slots
        ]
    )

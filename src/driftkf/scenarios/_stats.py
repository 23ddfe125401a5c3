"""Pooled metrics over Monte-Carlo runs and paired bootstrap intervals (private).

Every run of a scenario gives, per estimator, sums of squared errors and
their counts (:func:`run_sums`). A metric is pooled over the runs (RMS over
every step of every run), and two estimators are compared on the *same*
runs by the ratio of their pooled RMS errors; its 95 % interval comes from a
bootstrap that resamples whole runs (the runs are independent; the steps
inside one run are not), with both estimators' sums of a resampled run
kept together (paired). "A beats B" means the upper bound of A/B is below 1.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .._bootstrap import block_bootstrap_indices

__all__ = ["METRICS", "run_sums", "pooled", "paired_ratio", "N_BOOT", "LEVEL"]

#: Metric name -> (sum of squares key, count key) of :func:`run_sums`.
METRICS = {
    "att_rmse_deg": ("att", "n"),
    "att_rmse_in_outage_deg": ("att_in", "n_in"),
    "att_rmse_outside_deg": ("att_out", "n_out"),
    "heading_rmse_deg": ("heading", "n"),
    "drift_rmse_degh": ("drift", "n_drift"),
    "drift_rmse_in_outage_degh": ("drift_in", "n_drift_in"),
    "drift_rmse_outside_degh": ("drift_out", "n_drift_out"),
    "forecast_rmse_degh": ("forecast", "n_forecast"),
}

#: Bootstrap resamples and confidence level of every interval.
N_BOOT = 4000
LEVEL = 0.95


def run_sums(err, heading, d_err, fc_err, mask, ends):
    """Sums of squares and counts of one run (errors in deg, deg/h; ``mask``: steps in outages)."""
    d_in, d_out = d_err[mask], d_err[~mask]
    return {
        "att": float(np.sum(err**2)),
        "n": int(err.size),
        "att_in": float(np.sum(err[mask] ** 2)),
        "n_in": int(mask.sum()),
        "att_out": float(np.sum(err[~mask] ** 2)),
        "n_out": int((~mask).sum()),
        "heading": float(np.sum(heading**2)),
        "drift": float(np.sum(d_err**2)),
        "n_drift": int(d_err.size),
        "drift_in": float(np.sum(d_in**2)),
        "n_drift_in": int(d_in.size),
        "drift_out": float(np.sum(d_out**2)),
        "n_drift_out": int(d_out.size),
        "forecast": float(np.sum(fc_err**2)),
        "n_forecast": int(fc_err.size),
        "att_max": float(err.max()) if err.size else float("nan"),
        "ends": [float(e) for e in ends],
    }


def _stack(sums, key):
    return np.array([s[key] for s in sums], dtype=np.float64)


def pooled(sums):
    """Every metric pooled over the runs' sums (RMS over all steps of all runs)."""
    out = {}
    for name, (sq, cnt) in METRICS.items():
        n = _stack(sums, cnt).sum()
        out[name] = float(math.sqrt(_stack(sums, sq).sum() / n)) if n > 0 else float("nan")
    out["att_max_deg"] = float(np.max(_stack(sums, "att_max")))
    ends = np.array([s["ends"] for s in sums], dtype=np.float64).reshape(len(sums), -1)
    # RMS over runs of the error at the end of each outage.
    out["outage_end_err_deg"] = [float(v) for v in np.sqrt(np.mean(ends**2, axis=0))]
    return out


def paired_ratio(
    sums_a: Sequence[dict[str, Any]],
    sums_b: Sequence[dict[str, Any]],
    metric: str = "att_rmse_deg",
    *,
    n_boot: int = N_BOOT,
    level: float = LEVEL,
    seed: int = 0,
) -> dict[str, Any]:
    """Ratio of pooled RMS errors A/B over the same runs, with a paired run bootstrap interval.

    Parameters
    ----------
    sums_a, sums_b : list of dict
        :func:`run_sums` of estimators A and B, run by run (the same runs).
    metric : str
        A key of :data:`METRICS`.

    Returns
    -------
    dict
        ``ratio``, ``ci_low``, ``ci_high`` (percentile interval at ``level``),
        ``runs``, ``metric``; NaN where the metric has no steps.
    """
    sq, cnt = METRICS[metric]
    a, b, n = _stack(sums_a, sq), _stack(sums_b, sq), _stack(sums_a, cnt)
    R = a.size
    if b.size != R or R == 0 or n.sum() == 0 or b.sum() <= 0:
        return {
            "metric": metric,
            "ratio": float("nan"),
            "ci_low": float("nan"),
            "ci_high": float("nan"),
            "runs": int(R),
        }
    ratio = math.sqrt(a.sum() / b.sum())
    # the runs are independent: the moving-block bootstrap with blocks of one run
    idx = block_bootstrap_indices(R, 1, n_boot, np.random.default_rng(seed))
    with np.errstate(divide="ignore", invalid="ignore"):
        boot = np.sqrt(a[idx].sum(axis=1) / b[idx].sum(axis=1))
    boot = boot[np.isfinite(boot)]
    lo, hi = np.quantile(boot, [(1 - level) / 2, (1 + level) / 2])
    return {
        "metric": metric,
        "ratio": float(ratio),
        "ci_low": float(lo),
        "ci_high": float(hi),
        "runs": int(R),
    }

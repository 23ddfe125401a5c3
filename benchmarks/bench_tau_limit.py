"""How well can any estimator recover a Gauss-Markov time constant from one record?

    python benchmarks/bench_tau_limit.py [--reps 2000] [--fs 10] [--seed 0]

Issue 11 asks in-flight identification to recover the Gauss-Markov ``tau`` within 30% in at
least 8 of 10 seeds on 30-minute simulated logs (tau 100 s and 300 s). This script measures
the best case: the drift itself observed perfectly at ``fs`` (no gyro white noise, no
reference error, no motion), ``tau`` estimated by least squares on the AR(1) form
``x[k+1] = phi x[k] + w`` (the maximum-likelihood estimate up to the first sample's term,
negligible over thousands of samples), ``tau = -dt / ln(phi)``. For each record length and
``tau`` it prints:

- the probability that one record gives ``tau`` within 30%;
- from it, the binomial probability that at least 8 of 10 independent seeds do;
- the spread of ``ln(tau_hat / tau)`` beside the Cramer-Rao bound ``sqrt(2 tau / T)`` (the
  Fisher information of a continuously observed Ornstein-Uhlenbeck process over ``T``).

In-flight identification sees the drift only through the integrated gyro against a noisy
attitude reference, so it can do no better than these numbers.
"""

from __future__ import annotations

import argparse
import math

import numpy as np
from scipy.signal import lfilter
from scipy.stats import binom


def simulate_gm(tau: float, seconds: float, fs: float, reps: int, rng) -> np.ndarray:
    """``reps`` stationary unit-variance Gauss-Markov records, shape (reps, n)."""
    dt = 1.0 / fs
    n = int(round(seconds * fs))
    phi = math.exp(-dt / tau)
    shocks = rng.standard_normal((reps, n)) * math.sqrt(1.0 - phi * phi)
    x = lfilter([1.0], [1.0, -phi], shocks, axis=1)
    start = rng.standard_normal(reps)  # stationary initial state, decaying into the record
    return x + start[:, None] * phi ** np.arange(1, n + 1)[None, :]


def tau_estimates(x: np.ndarray, fs: float) -> np.ndarray:
    """Least-squares AR(1) estimate of tau (s) of each row."""
    phi = np.sum(x[:, 1:] * x[:, :-1], axis=1) / np.sum(x[:, :-1] ** 2, axis=1)
    phi = np.clip(phi, 1e-12, 1.0 - 1e-12)
    return -1.0 / (fs * np.log(phi))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=2000, help="records per case")
    ap.add_argument("--fs", type=float, default=10.0, help="observation rate (Hz)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    print(f"perfectly observed Gauss-Markov drift at {args.fs:g} Hz, {args.reps} records per case")
    for seconds in (1800.0, 7200.0):
        for tau in (100.0, 300.0):
            est = tau_estimates(simulate_gm(tau, seconds, args.fs, args.reps, rng), args.fs)
            p = float(np.mean(np.abs(est / tau - 1.0) < 0.3))
            p8 = float(binom.sf(7, 10, p))
            spread = float(np.std(np.log(est / tau)))
            crb = math.sqrt(2.0 * tau / seconds)
            print(
                f"T {seconds / 60:5.0f} min  tau {tau:4.0f} s:  P(within 30%) {p:.3f}  "
                f"P(>= 8 of 10 seeds) {p8:.3f}  sd ln(tau_hat/tau) {spread:.3f}  "
                f"Cramer-Rao {crb:.3f}"
            )


if __name__ == "__main__":
    main()

"""Fit auto-order ARIMA and wavelet-AR on 1,000,000 samples; time statsmodels' ARIMA MLE beside.

Run from the repository root::

    PYTHONPATH=src python benchmarks/bench_models.py [--samples 1000000] [--slice 20000]

The data are the ADIS16405 gyro X recording (../shared/data/static, 10^6 samples
at 100 Hz) when present, else a seeded synthetic drift of the same length.
statsmodels' ARIMA maximum likelihood at the order driftkf chose takes tens of
seconds on 20,000 samples, so it is timed on a slice (``--slice``) and scaled
linearly to the full length (its cost is linear in n per likelihood
evaluation; the number of optimiser iterations is assumed the same), as the
ratio printed says. statsmodels' AutoReg OLS on the full differences is timed
too, as the reference of the pure-AR fit itself.
"""

import argparse
import pathlib
import sys
import time
import warnings

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "src"))

from driftkf import ARIMADrift, WaveletARDrift, load_series  # noqa: E402


def data(n):
    path = ROOT.parent / "shared" / "data" / "static" / "adis16405_run1.npz"
    if path.is_file():
        s = load_series(path, key="gyro", column=0)
        return s.values[:n], s.fs, f"{path.name} gyro X"
    rng = np.random.default_rng(1)
    y = 1e-3 + np.cumsum(rng.normal(0, 2e-6, n)) + rng.normal(0, 5e-5, n)
    return y, 100.0, "synthetic drift (seed 1)"


def best_of(fn, repeat):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=1_000_000)
    ap.add_argument("--slice", type=int, default=20_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    y, fs, source = data(args.samples)
    print(f"data: {source}, {y.size} samples at {fs:g} Hz")

    t_arima, m = best_of(lambda: ARIMADrift().fit(y, fs=fs), args.repeat)
    print(f"driftkf ARIMADrift(order='auto') fit: {t_arima:.2f} s  -> ARIMA{m.order_}")
    t_wav, _ = best_of(lambda: WaveletARDrift().fit(y, fs=fs), args.repeat)
    print(f"driftkf WaveletARDrift(db3, 4 levels, AR(3)) fit: {t_wav:.2f} s")
    t_wav_auto, w = best_of(lambda: WaveletARDrift(ar_order="auto").fit(y, fs=fs), args.repeat)
    print(f"driftkf WaveletARDrift(ar_order='auto') fit: {t_wav_auto:.2f} s  -> orders {w.orders_}")

    from statsmodels.tsa.ar_model import AutoReg
    from statsmodels.tsa.arima.model import ARIMA

    p, d, q = m.order_
    z = np.diff(y, n=d)
    z = z - z.mean()
    t_autoreg, _ = best_of(lambda: AutoReg(z, lags=p, trend="n").fit(), 1)
    n_sl = min(args.slice, y.size)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t_mle, _ = best_of(lambda: ARIMA(y[:n_sl], order=(p, d, q)).fit(), 1)
    t_mle_full = t_mle * y.size / n_sl
    print(f"statsmodels AutoReg OLS AR({p}) on the {z.size} differences: {t_autoreg:.2f} s")
    print(
        f"statsmodels ARIMA{(p, d, q)} MLE on {n_sl} samples: {t_mle:.2f} s "
        f"-> {t_mle_full:.0f} s scaled linearly to {y.size}"
    )
    print(f"ratio statsmodels ARIMA MLE (scaled) / driftkf auto ARIMA: {t_mle_full / t_arima:.0f}x")
    print(
        f"ratio statsmodels AutoReg (order given) / driftkf auto ARIMA (order searched, "
        f"d tested): {t_autoreg / t_arima:.2f}x"
    )
    print(
        f"target: each driftkf fit under 5 s on {y.size} samples: "
        f"{'met' if max(t_arima, t_wav) < 5 else 'NOT met'} (best of {args.repeat})"
    )


if __name__ == "__main__":
    main()

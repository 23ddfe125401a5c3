"""Allan analysis and GMWM fitting of 1,000,000 samples, against references in the same run.

Times, on one seeded 1,000,000-sample series at 100 Hz (white + random walk +
Gauss-Markov):

1. driftkf.allan_variance (octave taus, with EDF and intervals) + noise_coefficients,
   against allantools.oadev (if installed: ``pip install allantools``) and a naive
   numpy/scipy implementation (moving means by FFT convolution, per tau);
2. driftkf.wavelet_variance (classical Haar MODWT, 18 levels), timed alone;
3. driftkf.fit_gmwm of white + random walk + Gauss-Markov (WV included);
4. the whole "allan + GMWM fit" job, which must be under 2 s.

Prints each time, the agreement of the results and the speed ratios.
Run: ``PYTHONPATH=src python benchmarks/bench_allan.py``
"""

from __future__ import annotations

import math
import time

import numpy as np
import scipy.signal

from driftkf import allan_variance, fit_gmwm, noise_coefficients, wavelet_variance

N, FS = 1_000_000, 100.0


def series(seed=952):
    rng = np.random.default_rng(seed)
    phi = math.exp(-1.0 / (FS * 30.0))
    gm = scipy.signal.lfilter([1.0], [1.0, -phi], rng.normal(0, 2e-4 * math.sqrt(1 - phi**2), N))
    return 0.003 + rng.normal(0, 3e-3, N) + np.cumsum(rng.normal(0, 2e-7, N)) + gm


def best_of(f, repeat=3):
    times, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = f()
        times.append(time.perf_counter() - t)
    return min(times), out


def naive_oavar(y, m_list):
    """Overlapping AVAR from moving means (FFT convolution with a box), one pass per tau."""
    out = []
    for m in m_list:
        means = scipy.signal.fftconvolve(y, np.full(m, 1.0 / m), mode="valid")
        d = means[m:] - means[:-m]
        out.append(0.5 * np.mean(d * d))
    return np.array(out)


def main():
    y = series()
    print(f"series: {N} samples at {FS:g} Hz (white + random walk + Gauss-Markov)")

    def ours_allan():
        av = allan_variance(y, FS)
        return av, noise_coefficients(av)

    allan_variance(y[:1000], FS)  # warm-up (imports)
    t_ours, (av, coef) = best_of(ours_allan)
    print(f"\n1. Allan (octave, {av.m.size} taus, EDF + CI + IEEE 952 coefficients)")
    print(f"   driftkf.allan_variance + noise_coefficients: {t_ours * 1e3:8.1f} ms")
    t_naive, ref = best_of(lambda: naive_oavar(y, av.m), repeat=1)
    print(
        f"   naive (FFT moving means per tau):            {t_naive * 1e3:8.1f} ms   "
        f"ratio {t_naive / t_ours:6.1f}x   max rel diff {np.max(np.abs(av.avar / ref - 1)):.1e}"
    )
    try:
        import allantools
    except ImportError:
        print("   allantools: not installed (pip install allantools) -- skipped")
    else:

        def at():
            return allantools.oadev(y, rate=FS, data_type="freq", taus=av.taus)

        t_at, (taus_at, adev_at, _, _) = best_of(at, repeat=1)
        common = np.isin(av.taus, taus_at)
        diff = np.max(np.abs(av.adev[common] ** 2 / adev_at**2 - 1))
        print(
            f"   allantools.oadev {allantools.__version__}:                 {t_at * 1e3:8.1f} ms   "
            f"ratio {t_at / t_ours:6.1f}x   max rel diff {diff:.1e}"
        )

    print("\n2. Haar wavelet variance (classical, 18 levels)")
    t_wv, wv = best_of(lambda: wavelet_variance(y, FS))
    print(f"   driftkf.wavelet_variance:                    {t_wv * 1e3:8.1f} ms")
    # (no reference timed here: PyWavelets' stationary transform convolves with the
    # upsampled level-j filters, O(n 2^j), and takes tens of seconds at 18 levels; the
    # values themselves are checked against the published wv numbers in the tests)

    print("\n3. GMWM fit of white + random walk + Gauss-Markov (WV included)")
    t_fit, res = best_of(lambda: fit_gmwm(y, FS, "wn+rw+gm"))
    gm = res.terms[2]
    print(
        f"   driftkf.fit_gmwm:                            {t_fit * 1e3:8.1f} ms   "
        f"(GM tau = {gm.tau_:.1f} s, true 30 s; white sigma = "
        f"{math.sqrt(res.terms[0].sigma2_):.3g}, true 3e-3)"
    )

    total = t_ours + t_fit
    print(
        f"\n4. Allan analysis + GMWM fit of {N} samples: {total:.3f} s "
        f"({'under' if total < 2.0 else 'OVER'} the 2 s target)"
    )
    print(f"   IEEE 952: N = {coef['N'].value:.4g} rad/sqrt(s) (true {3e-3 / math.sqrt(FS):.4g})")


if __name__ == "__main__":
    main()

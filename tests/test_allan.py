"""Allan variance, Haar wavelet variance and IEEE 952 coefficients.

Golden values: the published maximal-overlap Allan variance (R package avar) and
classical Haar wavelet variance (R package wv) of the ADIS16405 recording.
"""

import math

import numpy as np
import pytest
import scipy.stats
from numpy.testing import assert_allclose

from driftkf import InputError, allan_variance, noise_coefficients, plot_allan, wavelet_variance
from driftkf.allan import (
    AllanVariance,
    _edf_overlapping_avar,
    biweight_tuning_constant,
    haar_modwt_coefficients,
)

DEG2 = (math.pi / 180.0) ** 2


@pytest.fixture(scope="module")
def adis(real_data):
    d = np.load(real_data / "static" / "adis16405_run1.npz")
    return d["gyro"], float(d["fs"])


def _reference(real_data, name):
    return np.genfromtxt(real_data / "reference" / name, delimiter=",", names=True)


# ---- golden tests --------------------------------------------------------------------------
@pytest.mark.real_data
@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_allan_variance_equals_published_avar(real_data, adis, axis):
    gyro, fs = adis
    ref = _reference(real_data, "adis16405_run1_allan_variance.csv")
    av = allan_variance(
        gyro[:, "xyz".index(axis)], fs, taus=ref["tau_s"], units="deg/s", convention="avar-r"
    )
    assert_allclose(av.taus, ref["tau_s"], rtol=1e-12)
    assert_allclose(av.avar, ref[f"avar_{axis}"] * DEG2, rtol=1e-9, atol=0)


@pytest.mark.real_data
@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_standard_convention_differs_from_avar_r_by_one_pair(real_data, adis, axis):
    # avar-r drops the last of the M = N - 2m + 1 pairs but divides by M: the standard
    # estimator is avar-r + (last pair)/(2 m^2 M); both stay within ~1/M of each other.
    gyro, fs = adis
    ref = _reference(real_data, "adis16405_run1_allan_variance.csv")
    av = allan_variance(gyro[:, "xyz".index(axis)], fs, taus=ref["tau_s"], units="deg/s")
    M = av.n_terms
    assert np.all(gyro.shape[0] - 2 * av.m + 1 == M)
    assert_allclose(av.avar, ref[f"avar_{axis}"] * DEG2, rtol=20.0 / M.min())
    assert not np.allclose(av.avar, ref[f"avar_{axis}"] * DEG2, rtol=1e-9, atol=0)


@pytest.mark.real_data
@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_wavelet_variance_equals_published_wv(real_data, adis, axis):
    gyro, fs = adis
    ref = _reference(real_data, "adis16405_run1_haar_wavelet_variance.csv")
    wv = wavelet_variance(gyro[:, "xyz".index(axis)], fs, units="deg/s")
    # the wv default: floor(log2(n)) - 1 levels, scale = filter width 2^j / fs
    assert wv.levels.size == ref.shape[0]
    assert_allclose(wv.scales, ref["scale_s"], rtol=1e-12)
    assert_allclose(wv.variance, ref[f"wv_{axis}"] * DEG2, rtol=1e-9, atol=0)


# ---- estimator definitions against independent computations --------------------------------
def _naive_oavar(y, m):
    """Mean over all overlapping pairs of adjacent m-sample means (direct loop)."""
    means = np.array([y[k : k + m].mean() for k in range(y.size - m + 1)])
    d = means[m:] - means[:-m]
    return 0.5 * np.mean(d * d)


@pytest.mark.parametrize("m", [1, 2, 3, 7, 16, 50])
def test_allan_variance_equals_direct_definition(m):
    y = np.random.default_rng(3).normal(size=300).cumsum() * 0.01 + np.random.default_rng(4).normal(
        size=300
    )
    av = allan_variance(y, 10.0, taus=[m / 10.0])
    assert_allclose(av.avar[0], _naive_oavar(y, m), rtol=1e-11)


def test_wavelet_coefficients_equal_explicit_haar_filter():
    y = np.random.default_rng(5).normal(size=257)
    for j in (1, 2, 3, 5):
        L = 2**j
        h = np.r_[np.full(L // 2, 1.0 / L), np.full(L // 2, -1.0 / L)]
        expected = np.convolve(y, h, mode="valid")
        assert_allclose(haar_modwt_coefficients(y, j), expected, rtol=1e-10, atol=1e-14)


def test_wavelet_variance_is_half_allan_variance_at_half_the_width():
    y = np.random.default_rng(6).normal(size=5000).cumsum() * 1e-3
    wv = wavelet_variance(y, 50.0, levels=8)
    av = allan_variance(y, 50.0, taus=2.0 ** (wv.levels - 1) / 50.0)
    assert_allclose(wv.variance, av.avar / 2.0, rtol=1e-10)


def test_white_noise_allan_variance_is_sigma2_over_m_within_its_interval():
    sigma, fs = 0.01, 200.0
    y = np.random.default_rng(7).normal(0, sigma, 2**18)
    av = allan_variance(y, fs, noise="white-fm", alpha=1e-4)
    theory = sigma**2 / av.m
    assert np.all((av.ci_low < theory) & (theory < av.ci_high))
    # and the chi-square interval is not vacuous: at m = 1 it is tight
    assert av.ci_high[0] / av.ci_low[0] < 1.05


def test_edf_formulas_by_hand():
    # Riley Table 5, white FM, N = 1001 phase points, m = 10:
    # (3 * 1000 / 20 - 2 * 999 / 1001) * 400 / 405 = 146.1521...
    assert_allclose(
        _edf_overlapping_avar("white-fm", 1001, 10),
        (150.0 - 1998.0 / 1001.0) * 400.0 / 405.0,
        rtol=1e-14,
    )
    # random-walk FM: (N - 2)/(m (N - 3)^2) ((N - 1)^2 - 3 m (N - 1) + 4 m^2), N = 101, m = 5
    assert_allclose(
        _edf_overlapping_avar("rw-fm", 101, 5),
        99.0 / (5 * 98.0**2) * (100.0**2 - 1500.0 + 100.0),
        rtol=1e-14,
    )


def test_octave_and_all_taus():
    y = np.random.default_rng(8).normal(size=1000)
    oct_ = allan_variance(y, 1.0)
    assert_allclose(oct_.m, 2 ** np.arange(9))  # 2^9 = 512 > 1000 / 2
    every = allan_variance(y, 1.0, taus="all")
    assert every.m[0] == 1 and every.m[-1] == 500
    assert_allclose(every.avar[every.m == 64], oct_.avar[oct_.m == 64], rtol=1e-13)


# ---- robust wavelet variance ---------------------------------------------------------------
def test_robust_wv_resists_outliers_and_agrees_on_clean_data():
    rng = np.random.default_rng(9)
    y = rng.normal(0, 1.0, 2**15)
    clean = wavelet_variance(y, 1.0, levels=6)
    robust_clean = wavelet_variance(y, 1.0, levels=6, robust=True)
    # consistent for Gaussian data: within a few standard errors (eff 0.6 widens them)
    assert_allclose(robust_clean.variance, clean.variance, rtol=0.06)
    bad = y.copy()
    idx = rng.choice(y.size, size=y.size // 100, replace=False)
    bad[idx] += rng.choice([-50.0, 50.0], size=idx.size)
    classical = wavelet_variance(bad, 1.0, levels=6)
    robust = wavelet_variance(bad, 1.0, levels=6, robust=True)
    assert classical.variance[0] > 10 * clean.variance[0]
    # 1 % outliers touch 2^j / 100 of the level-j coefficients; those are rejected, which
    # biases the estimate low as the contaminated fraction grows: 10 % on levels 1-2 ...
    assert_allclose(robust.variance[:2], clean.variance[:2], rtol=0.1)
    # ... and far closer to the clean value than the classical estimate while under a
    # fifth of the coefficients are touched (levels 1-4; at 5-6 a third and more are)
    r, c = robust.variance[:4], classical.variance[:4]
    assert np.all(
        np.abs(np.log(r / clean.variance[:4])) < 0.25 * np.abs(np.log(c / clean.variance[:4]))
    )


def test_robust_wv_efficiency_is_the_requested_one():
    # Monte Carlo: var(robust) / var(classical) of the level-1 estimate ~ 1 / eff.
    rng = np.random.default_rng(10)
    ests, cls = [], []
    for _ in range(300):
        y = rng.normal(size=1025)
        ests.append(wavelet_variance(y, 1.0, levels=1, robust=True, eff=0.6).variance[0])
        cls.append(wavelet_variance(y, 1.0, levels=1).variance[0])
    ratio = np.var(cls) / np.var(ests)
    # 300 replicates: the variance ratio has a relative sd of about 0.12
    assert 0.45 < ratio < 0.78
    assert 4.0 < biweight_tuning_constant(0.6) < 4.8


# ---- noise coefficients ------------------------------------------------------------------
def _exact_curve(taus, avar):
    n = 10**9
    big = np.full(taus.size, 1e9)
    return AllanVariance(
        taus,
        np.rint(taus * 100).astype(int),
        avar,
        big.astype(int),
        big,
        avar,
        avar,
        ["white-fm"] * taus.size,
        100.0,
        n,
        "standard",
        0.3173,
    )


def test_slope_method_reads_N_and_K_off_an_exact_curve():
    N, K = 1e-3, 1e-6
    taus = 2.0 ** np.arange(-6, 16)
    coef = noise_coefficients(_exact_curve(taus, N**2 / taus + K**2 * taus / 3))
    # the other term adds a little inside each region; 3 % covers it
    assert_allclose(coef["N"].value, N, rtol=0.03)
    assert_allclose(coef["K"].value, K, rtol=0.03)
    assert coef["N"].tau_range[1] < coef["K"].tau_range[0]
    assert coef["R"].value is None


def test_slope_method_Q_B_R_on_exact_curves():
    taus = 2.0 ** np.arange(-6, 12)
    Q, R = 1e-5, 1e-7
    coef = noise_coefficients(_exact_curve(taus, 3 * Q**2 / taus**2 + R**2 * taus**2 / 2))
    assert_allclose(coef["Q"].value, Q, rtol=0.03)
    assert_allclose(coef["R"].value, R, rtol=0.03)
    B = 2e-4
    flat = np.full(taus.size, (B * math.sqrt(2 * math.log(2) / math.pi)) ** 2)
    assert_allclose(noise_coefficients(_exact_curve(taus, flat))["B"].value, B, rtol=1e-12)


def test_noise_coefficients_on_simulated_white_plus_random_walk():
    rng = np.random.default_rng(11)
    fs, n = 100.0, 2**20
    N, K = 2e-3, 4e-5  # rad/sqrt(s), rad/s/sqrt(s)
    y = rng.normal(0, N * math.sqrt(fs), n) + np.cumsum(rng.normal(0, K / math.sqrt(fs), n))
    coef = noise_coefficients(allan_variance(y, fs))
    # N is read on ~15 octaves with huge EDF: 3 %. K on the last few octaves (EDF ~ 5-50): 35 %.
    assert_allclose(coef["N"].value, N, rtol=0.03)
    assert_allclose(coef["K"].value, K, rtol=0.35)


def test_plot_writes_png_and_refuses_existing(tmp_path):
    y = np.random.default_rng(12).normal(size=4096)
    av = allan_variance(y, 10.0)
    out = tmp_path / "a.png"
    plot_allan(av, out, coefficients=noise_coefficients(av))
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(FileExistsError):
        plot_allan(av, out)


# ---- bad input ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "y, kw, match",
    [
        ([1.0, np.nan, 2.0, 3.0, 4.0], {}, "NaN"),
        (np.ones(100), {}, "constant"),
        ([1.0, 2.0], {}, "at least"),
        (np.arange(100.0), {"taus": "decade"}, "taus"),
        (np.arange(100.0), {"taus": [0.015]}, "whole number"),
        (np.arange(100.0), {"taus": [60.0]}, "too long"),
        (np.arange(100.0), {"convention": "nist"}, "convention"),
        (np.arange(100.0), {"noise": "pink"}, "noise"),
        (np.arange(100.0), {"units": "furlong/s"}, "unit"),
    ],
)
def test_allan_bad_input(y, kw, match):
    with pytest.raises(InputError, match=match):
        allan_variance(y, 1.0, **kw)


def test_bad_fs_and_levels():
    y = np.random.default_rng(0).normal(size=64)
    with pytest.raises(InputError, match="fs"):
        allan_variance(y, 0.0)
    with pytest.raises(InputError, match="levels"):
        wavelet_variance(y, 1.0, levels=7)
    with pytest.raises(InputError, match="efficiency"):
        wavelet_variance(y, 1.0, robust=True, eff=1.5)
    with pytest.raises(InputError, match="AllanVariance"):
        noise_coefficients(y)


def test_allan_deviation_equals_allantools():
    # allantools (if installed; pyproject's "bench" extra) is an independent implementation
    # of the standard overlapping ADEV (Riley's Handbook): the same numbers to rounding.
    allantools = pytest.importorskip("allantools")
    y = np.random.default_rng(13).normal(size=20000).cumsum() * 1e-3 + np.random.default_rng(
        14
    ).normal(size=20000)
    av = allan_variance(y, 50.0)
    taus, adev, _, n = allantools.oadev(y, rate=50.0, data_type="freq", taus=av.taus)
    assert_allclose(taus, av.taus, rtol=1e-12)
    assert_allclose(adev, av.adev, rtol=1e-10)
    assert_allclose(n, av.n_terms)


# ---- coefficient intervals, resolved regions, upper bounds ---------------------------------
def _white_plus_rw(seed, n=2**18, fs=100.0, N=2e-3, K=4e-5):
    rng = np.random.default_rng(seed)
    return rng.normal(0, N * math.sqrt(fs), n) + np.cumsum(rng.normal(0, K / math.sqrt(fs), n))


def test_coefficient_intervals_equal_allantools_chi_square_with_its_edf():
    """Independent reference: allantools' EDF (NIST SP 1065 Table 5, ``edf_simple``) at the
    region's best point and its ``confidence_interval`` at 95%."""
    import allantools

    fs, n = 100.0, 2**18
    y = _white_plus_rw(1, n=n, fs=fs)
    av = allan_variance(y, fs)
    coef = noise_coefficients(av)
    alpha_of = {"N": 0, "K": -2, "B": -1}  # f-exponent of each term's frequency noise
    checked = 0
    for name, alpha in alpha_of.items():
        t = coef[name]
        if not t.resolved:
            continue
        t0, t1 = t.tau_range
        region = (av.taus >= t0) & (av.taus <= t1)
        if name == "B":
            region = np.isclose(av.taus, av.taus[region][np.argmin(av.adev[region])])
        edfs = [allantools.edf_simple(n + 1, int(m), alpha) for m in av.m[region]]
        assert_allclose(t.edf, max(edfs), rtol=1e-12)
        lo, hi = allantools.confidence_interval(t.value, max(edfs), ci=0.95)
        assert_allclose([t.ci_low, t.ci_high], [lo, hi], rtol=1e-10)
        checked += 1
    assert coef["N"].resolved and checked >= 2


def test_N_interval_covers_the_truth_and_K_is_resolved_or_bounded_over_seeds():
    N, K = 2e-3, 4e-5
    cover_n = cover_k = 0
    for seed in range(20):
        coef = noise_coefficients(allan_variance(_white_plus_rw(seed), 100.0))
        cover_n += coef["N"].ci_low <= N <= coef["N"].ci_high
        k = coef["K"]
        if k.resolved:
            cover_k += k.ci_low <= K <= k.ci_high
            lo, hi = k.slope_ci
            assert lo > 0.0 and hi < 1.0  # the +1/2 region was told apart from 0 and +1
        else:
            cover_k += k.upper_bound >= K
            assert k.value is None and k.ci_low is None
    # 95% intervals: at least 17 of 20 (binomial, P(< 17) = 1.6% at 95% coverage)
    assert cover_n >= 17 and cover_k >= 17


def test_pure_white_noise_gives_bounds_not_K_R_or_B():
    y = np.random.default_rng(21).normal(0, 1e-3, 2**17)
    av = allan_variance(y, 100.0)
    coef = noise_coefficients(av)
    assert coef["N"].resolved
    for name in ("K", "R", "B"):
        t = coef[name]
        assert t.value is None and t.upper_bound is not None and t.note
    assert "still falling" in coef["B"].note
    # the bound is the test-local one: min over usable tau of the upper 95% bound / f(tau)
    edf = np.min(
        [
            [_edf_overlapping_avar(nz, av.n + 1, int(m)) for m in av.m]
            for nz in ("white-pm", "white-fm", "flicker-fm", "rw-fm")
        ],
        axis=0,
    )
    ok = edf >= 5.0
    hi = np.sqrt(av.avar * edf / scipy.stats.chi2.ppf(0.025, edf))
    expect = np.min(hi[ok] / np.sqrt(av.taus[ok] / 3.0))
    assert_allclose(coef["K"].upper_bound, expect, rtol=1e-12)


def test_K_from_one_or_two_noisy_points_is_an_upper_bound():
    """What issue 13 saw: K read from 1-2 points of EDF 7-35 without a resolved +1/2 region.
    A curve of 8192 samples at 1 Hz whose last two segments rise with ADEV slope +1/2: there the
    random-walk EDF is 5-13, and the slope interval cannot tell +1/2 from 0 and +1."""
    n, taus = 8192, 2.0 ** np.arange(0, 11)
    avar = 1e-6 / taus
    avar[-1] = avar[-2] * 2.0  # the last segment: AVAR slope +1 = ADEV slope +1/2
    m = taus.astype(int)
    edf = np.array([_edf_overlapping_avar("rw-fm", n + 1, k) for k in m])
    assert 5 < edf[-1] < 7 and edf[-2] < 35
    av = AllanVariance(
        taus,
        m,
        avar,
        n - 2 * m + 1,
        edf,
        avar,
        avar,
        ["white-fm"] * m.size,
        1.0,
        n,
        "standard",
        0.3173,
    )
    k = noise_coefficients(av)["K"]
    assert k.n_points >= 2 and k.slope_ci is not None
    assert k.value is None and k.upper_bound is not None and "not resolved" in k.note
    assert not (k.slope_ci[0] > 0 and k.slope_ci[1] < 1)
    # the same shape known 100 times better is resolved, and K read off it
    n2 = 100 * n
    m2 = m * 1
    av2 = AllanVariance(
        taus,
        m2,
        avar,
        n2 - 2 * m2 + 1,
        edf,
        avar,
        avar,
        ["white-fm"] * m.size,
        1.0,
        n2,
        "standard",
        0.3173,
    )
    k2 = noise_coefficients(av2)["K"]
    assert k2.resolved
    # on the two points of slope +1/2 the fixed-slope line passes through both
    assert_allclose(k2.value, math.sqrt(avar[-1] * 3 / taus[-1]), rtol=1e-9)

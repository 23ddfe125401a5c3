"""The noise-model guards: physically empty fits are folded, pinned, flagged or refused.

Cases from issue 13 / 11: an ADIS-like 100 Hz record with a 5 ms component (simulated, and the
real ADIS16405 record), a record where selection finds no drift, GMWM's white-noise variance
collapsing to ~0 (constructed, and real log still segments), and the export of a zero bias noise.
Each case is first shown to happen in the raw GMWM estimate (``guards=False``), then to be handled.
"""

import math

import numpy as np
import pytest
import scipy.signal
from numpy.testing import assert_allclose

from driftkf import ModelError, NoiseSum
from driftkf.exports import export_model, noise_densities
from driftkf.models import (
    DRIFT_MIN_TAU_S,
    GaussMarkov,
    RandomWalk,
    WhiteNoise,
    fit_gmwm,
    is_drift_free,
    is_drift_term,
    select_gmwm,
    white_noise_floor,
)
from driftkf.models._gmwm import haar_wv_ar1, haar_wv_white

FS = 100.0
DT = 1.0 / FS


def gm(n, tau, sigma_b, rng):
    phi = math.exp(-DT / tau)
    return scipy.signal.lfilter(
        [1.0], [1.0, -phi], rng.normal(0, sigma_b * math.sqrt(1 - phi * phi), n)
    )


def adis_like(seed, n=2**18):
    """100 Hz: a 5 ms Gauss-Markov (the sensor's internal filter) + a rate random walk."""
    rng = np.random.default_rng(seed)
    return 0.01 + gm(n, 0.005, 6e-3, rng) + np.cumsum(rng.normal(0, 1e-5 * math.sqrt(DT), n))


def outside_count(res):
    """Scales where the fit's wavelet variance leaves the empirical 95% interval (test-local)."""
    return int(np.sum((res.theo < res.wv.ci_low) | (res.theo > res.wv.ci_high)))


def test_the_rule():
    assert DRIFT_MIN_TAU_S == 1.0
    fast = GaussMarkov.from_physical(tau=0.5, sigma_b=1e-3, dt=DT)
    slow = GaussMarkov.from_physical(tau=2.0, sigma_b=1e-3, dt=DT)
    wn = WhiteNoise.from_params(dt=DT, sigma2=1e-6)
    rw = RandomWalk.from_params(dt=DT, gamma2=1e-12)
    assert not is_drift_term(fast) and is_drift_term(slow) and is_drift_term(rw)
    assert is_drift_free(NoiseSum.from_terms([wn, fast], bias="none"))
    assert not is_drift_free(NoiseSum.from_terms([wn, slow], bias="none"))
    assert white_noise_floor(2.0) == pytest.approx(2e-3)
    assert white_noise_floor(1e-9, quant_step=1e-3) == pytest.approx(1e-6 / 12)


@pytest.mark.parametrize("seed", range(3))
def test_adis_like_5ms_component_is_folded_into_white_noise(seed):
    y = adis_like(seed)
    raw = fit_gmwm(y, FS, "wn+rw+gm", guards=False)
    fast = [t for t in raw.terms if t.kind == "gauss-markov"]
    assert len(fast) == 1 and fast[0].tau_ < 0.02  # the raw fit puts its GM on the 5 ms filter
    res = fit_gmwm(y, FS, "wn+rw+gm")
    assert res.components == ["white-noise", "random-walk"]
    assert not any(t.kind == "gauss-markov" and t.tau_ < 1.0 for t in res.terms)
    assert any("folded into the white noise" in w and "< 1 s" in w for w in res.warnings)
    # the white noise took the fast term's long-run variance sigma2 / (1 - phi)^2
    g = fast[0]
    raw_white = raw.params[0]["sigma2"] if "white-noise" not in raw.dropped else 0.0
    assert_allclose(res.params[0]["sigma2"], raw_white + g.sigma2_ / (1 - g.phi_) ** 2, rtol=1e-12)
    # ... which is the same wavelet variance at the scales that matter for drift (>= 1 s)
    long = res.wv.scales >= 1.0
    tau = res.wv.scales_samples[long]
    assert_allclose(
        haar_wv_white(g.sigma2_ / (1 - g.phi_) ** 2, tau),
        haar_wv_ar1(g.phi_, g.sigma2_, tau),
        rtol=0.02,
    )
    # the random walk (the drift) is untouched, and the adequacy is the test-local count
    assert_allclose(res.params[1]["gamma2"], raw.params[1]["gamma2"], rtol=1e-12)
    assert res.adequacy["outside"] == outside_count(res)
    assert res.adequacy["adequate"] == (outside_count(res) <= 0.25 * res.wv.levels.size)
    assert (not res.adequacy["adequate"]) == any("inadequate" in w for w in res.warnings)


@pytest.mark.real_data
def test_real_adis_record_5ms_component_is_folded_and_the_fit_flagged(real_data):
    d = np.load(real_data / "static" / "adis16405_run1.npz")
    y = np.deg2rad(d["gyro"][:, 0])
    fs = float(d["fs"])
    raw = fit_gmwm(y, fs, "wn+rw+gm", guards=False)
    # what issue 13 found: the Gauss-Markov term on the sensor's filter, white noise dropped
    assert min(t.tau_ for t in raw.terms if t.kind == "gauss-markov") < 0.05
    m = NoiseSum("wn+rw+gm").fit(y, fs)
    assert not any(t.kind == "gauss-markov" and t.tau_ < 1.0 for t in m.terms_)
    assert m.terms_[0].kind == "white-noise"
    assert m.terms_[0].sigma2_ >= white_noise_floor(np.var(y))
    assert any("folded" in w for w in m.warnings_)
    a = m.gmwm_["adequacy"]
    assert a["n_scales"] == len(m.gmwm_["wv_model"])
    if not a["adequate"]:
        assert a["outside"] > 0.25 * a["n_scales"] and "inadequate" in m.summary()
    assert all(f"WARNING: {w}" in m.summary() for w in m.warnings_)


@pytest.mark.parametrize("seed", range(3))
def test_selection_that_finds_no_drift_says_so_and_export_refuses_it(seed):
    y = 0.02 + np.random.default_rng(200 + seed).normal(0, 1e-3, 2**16)
    best, rows = select_gmwm(y, FS)
    assert best.drift_free == is_drift_free(best.model)
    if best.drift_free:  # (white noise: the expected choice)
        assert any("selection chose a drift-free model" in w for w in best.warnings)
        assert any("no drift term" in w for w in best.warnings)
    m = NoiseSum("auto").fit(y, FS)
    assert m.gmwm_["drift_free"] == is_drift_free(m)
    if is_drift_free(m):
        assert "no drift term" in m.summary()
        with pytest.raises(ModelError, match="no drift term"):
            export_model(m, "ardupilot")
        text = export_model(m, "ardupilot", allow_zero=True)
        assert "EK3_GBIAS_P_NSE 0\n" in text and "allow_zero" in text
    # every candidate row says whether it is drift-free
    assert all("drift_free" in r for r in rows if "error" not in r)


def test_white_noise_selection_is_drift_free_on_most_seeds():
    """Not one chosen seed: over seeds 300-309 pure white noise is found drift-free (and said)
    at least 8 times."""
    free = 0
    for seed in range(300, 310):
        y = np.random.default_rng(seed).normal(0, 1e-3, 2**15)
        best, _ = select_gmwm(y, FS)
        free += best.drift_free and any("drift-free" in w for w in best.warnings)
    assert free >= 8


@pytest.mark.parametrize("seed", range(4))
def test_collapsed_white_noise_is_pinned_at_the_floor(seed):
    # a slow Gauss-Markov drift with only quantisation as white noise: GMWM drops the white term
    rng = np.random.default_rng(seed)
    y = np.round(gm(2**16, 10.0, 1e-3, rng) / 1e-5) * 1e-5
    raw = fit_gmwm(y, FS, "wn+gm", guards=False)
    floor = white_noise_floor(np.var(y - y.mean()))
    assert raw.params[0]["sigma2"] < 0.1 * floor  # what it did before: sigma2 ~ 0
    res = fit_gmwm(y, FS, "wn+gm")
    assert_allclose(res.params[0]["sigma2"], floor, rtol=1e-12)
    assert any("pinned at the floor" in w for w in res.warnings)
    # the drift term is what the raw fit found
    assert_allclose(
        [res.params[1]["phi"], res.params[1]["sigma2"]],
        [raw.params[1]["phi"], raw.params[1]["sigma2"]],
        rtol=1e-12,
    )
    assert not res.drift_free


@pytest.mark.real_data
def test_real_log_still_segments_no_longer_give_zero_white_noise(real_data):
    """Still segments of real logs where GMWM's ``gm`` fit gave sigma2 = 2.2e-308 (white-noise
    term dropped, a near-white Gauss-Markov term at tau < 1 s in its place)."""
    from driftkf.correction import fit_log
    from driftkf.correction._log_fit import _samples, _segment_for, parse_segment
    from driftkf.correction._log_input import load_log_input

    cases = [
        ("erle_pxf_copter_6-3-2014_1.BIN", "IMU2.GyrY"),
        ("bruno_2021-12-08-14-59-44.tlog", "RAW_IMU.zgyro"),
    ]
    for name, channel in cases:
        path = real_data / "logs" / name
        log = load_log_input(str(path))
        seg, _ = _segment_for(log, parse_segment("auto"))
        ch = next(c for imu in log.imus for c in imu.gyro if c.name == channel)
        values, times = _samples(ch, seg)
        fs = 1.0 / float(np.median(np.diff(times)))  # the time axis only scales the scales
        raw = fit_gmwm(values, fs, "wn+gm", guards=False)
        assert "white-noise" in raw.dropped, (name, raw.params)  # the case, before
        said = []
        m = fit_log(log, method="gm", channels=[channel], warnings=said).models[channel]
        assert said == [f"{channel}: {w}" for w in m.warnings_]  # what summary.json lists
        white = [t for t in m.terms_ if t.kind == "white-noise"]
        assert len(white) == 1 and white[0].sigma2_ >= white_noise_floor(np.var(values))
        assert m.warnings_, name
        # what is left is said: folded (tau < 1 s) and, with no drift term, drift-free
        assert any("folded" in w or "pinned" in w for w in m.warnings_)
        assert is_drift_free(m) == any("no drift term" in w for w in m.warnings_)


def test_export_refuses_zero_bias_noise_unless_allowed():
    wn = WhiteNoise.from_params(dt=DT, sigma2=1e-6)
    with pytest.raises(ModelError, match="K = 0.*no drift term"):
        export_model(NoiseSum.from_terms([wn]), "px4")
    text = export_model(NoiseSum.from_terms([wn]), "px4", allow_zero=True)
    assert "param set EKF2_GYR_B_NOISE 0\n" in text
    # a Gauss-Markov drift below the split: refused with the split named, allowed above it
    mid = GaussMarkov.from_physical(tau=5.0, sigma_b=1e-4, dt=DT)
    with pytest.raises(ModelError, match="gm-split"):
        export_model(NoiseSum.from_terms([wn, mid], bias="none"), "kalibr")
    assert noise_densities(NoiseSum.from_terms([wn, mid], bias="none"), gm_split_s=1.0).K > 0


@pytest.mark.real_data
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_real_adis_fit_above_half_a_second_is_adequate_with_a_drift_term(real_data, axis):
    """The estimator fix for the ADIS16405: its 5 ms filter and 0.05 deg/s quantisation live on
    the scales below 0.5 s; fitted on the scales above, the default sum is adequate there."""
    d = np.load(real_data / "static" / "adis16405_run1.npz")
    y = np.deg2rad(d["gyro"][:, axis])
    m = NoiseSum("wn+rw+gm", min_scale_s=0.5).fit(y, float(d["fs"]))
    g = m.gmwm_
    assert min(g["scales_s"]) >= 0.5 and len(g["scales_s"]) == g["adequacy"]["n_scales"]
    lo_hi = fit_gmwm(y, float(d["fs"]), "wn+rw+gm", min_scale_s=0.5)
    assert lo_hi.adequacy["outside"] == outside_count(lo_hi)
    assert g["adequacy"]["adequate"] and not is_drift_free(m)
    assert all(t.tau_ >= 1.0 for t in m.terms_ if t.kind == "gauss-markov")


def test_min_scale_keeps_only_the_scales_asked_for():
    y = adis_like(0, n=2**15)
    full = fit_gmwm(y, FS, "wn+rw", guards=False)
    part = fit_gmwm(y, FS, "wn+rw", guards=False, min_scale_s=0.3)
    keep = full.wv.scales >= 0.3
    assert_allclose(part.wv.scales, full.wv.scales[keep], rtol=0)
    assert_allclose(part.wv.variance, full.wv.variance[keep], rtol=0)
    assert_allclose(part.wv.ci_high, full.wv.ci_high[keep], rtol=0)
    with pytest.raises(ModelError, match="no wavelet scale"):
        fit_gmwm(y, FS, "wn+rw", min_scale_s=1e6)
    from driftkf import InputError

    with pytest.raises(InputError, match="min_scale_s"):
        fit_gmwm(y, FS, "wn+rw", min_scale_s=-1)

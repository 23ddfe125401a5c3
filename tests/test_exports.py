"""Exports to Kalibr, ArduPilot EKF3 and PX4 EKF2, both ways, on values computed by hand."""

import json
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from driftkf import (
    GaussMarkov,
    InputError,
    ModelError,
    NoiseSum,
    RandomWalk,
    RateRamp,
    WhiteNoise,
    export_model,
    noise_densities,
    parse_export,
)
from driftkf.exports import from_ardupilot, from_kalibr, from_px4, to_ardupilot, to_kalibr, to_px4

# Hand values: N = 1e-3 rad/s/sqrt(Hz), K = 2e-5 rad/s^2/sqrt(Hz).
#   ArduPilot, dt = 0.012 s: 1e-3 / sqrt(0.012) = 0.0091287092917528;
#                            2e-5 / sqrt(0.012) = 1.8257418583505537e-4
#   PX4, dt = 0.010 s:       1e-3 / 0.1 = 0.01;                        2e-5 / 0.1 = 2e-4
#   Kalibr discrete at 200 Hz: sigma_gd = 1e-3 * sqrt(200) = 0.01414213562373095,
#                              sigma_bgd = 2e-5 / sqrt(200) = 1.414213562373095e-6
N, K = 1e-3, 2e-5


def test_ardupilot_both_ways():
    p = to_ardupilot(N, K)
    assert_allclose(p["EK3_GYRO_P_NSE"], 0.0091287092917528, rtol=1e-13)
    assert_allclose(p["EK3_GBIAS_P_NSE"], 1.8257418583505537e-4, rtol=1e-13)
    assert_allclose(
        from_ardupilot(
            {"EK3_GYRO_P_NSE": 0.0091287092917528, "EK3_GBIAS_P_NSE": 1.8257418583505537e-4}
        ),
        (N, K),
        rtol=1e-13,
    )
    # an ArduPilot default read back as densities: 0.015 rad/s at 12 ms
    assert_allclose(
        from_ardupilot({"EK3_GYRO_P_NSE": 0.015, "EK3_GBIAS_P_NSE": 0.001})[0],
        0.015 * math.sqrt(0.012),
        rtol=1e-14,
    )


def test_px4_both_ways():
    p = to_px4(N, K)
    assert_allclose([p["EKF2_GYR_NOISE"], p["EKF2_GYR_B_NOISE"]], [0.01, 2e-4], rtol=1e-13)
    assert_allclose(
        from_px4({"EKF2_GYR_NOISE": 0.01, "EKF2_GYR_B_NOISE": 2e-4}), (N, K), rtol=1e-13
    )
    assert_allclose(
        to_px4(N, K, ekf_dt=0.004)["EKF2_GYR_NOISE"], 1e-3 / math.sqrt(0.004), rtol=1e-13
    )


def test_kalibr_both_ways():
    k = to_kalibr(N, K, update_rate=200.0)
    assert k["gyroscope_noise_density"] == N and k["gyroscope_random_walk"] == K
    assert_allclose(k["discrete"]["sigma_gd"], 0.01414213562373095, rtol=1e-13)
    assert_allclose(k["discrete"]["sigma_bgd"], 1.414213562373095e-6, rtol=1e-13)
    assert from_kalibr(k) == (N, K)


def test_noise_densities_of_each_term():
    dt = 0.005
    # white sigma^2 per sample -> N = sigma sqrt(dt); random walk gamma^2 -> K = gamma / sqrt(dt)
    wn = WhiteNoise.from_params(dt=dt, sigma2=(N / math.sqrt(dt)) ** 2, mean=0.01)
    rw = RandomWalk.from_params(dt=dt, gamma2=(K * math.sqrt(dt)) ** 2)
    d = noise_densities(NoiseSum.from_terms([wn, rw]))
    assert_allclose([d.N, d.K], [N, K], rtol=1e-12)
    # a slow Gauss-Markov (tau 100 s > split) adds its driving density 2 sigma_b^2 / tau to K^2
    slow = GaussMarkov.from_physical(tau=100.0, sigma_b=1e-4, dt=dt)
    d = noise_densities(NoiseSum.from_terms([wn, rw, slow], bias="none"))
    s2 = slow.sigma2_
    assert_allclose(d.K**2, K**2 + s2 / dt, rtol=1e-12)
    assert_allclose(s2 / dt, 2 * 1e-8 / 100.0, rtol=1e-4)  # = 2 sigma_b^2 / tau for tau >> dt
    # a fast one (tau 1 s) adds its low-frequency density 2 sigma_b^2 tau to N^2
    fast = GaussMarkov.from_physical(tau=1.0, sigma_b=1e-4, dt=dt)
    d = noise_densities(NoiseSum.from_terms([wn, fast], bias="none"))
    assert_allclose(d.N**2, N**2 + 2 * 1e-8 * 1.0, rtol=1e-4)
    assert d.K == 0.0
    assert any("counted as white noise" in n for n in d.notes)
    # the split is a parameter
    assert noise_densities(NoiseSum.from_terms([fast], bias="none"), gm_split_s=0.5).K > 0


def test_ramp_and_bias_are_left_out_with_notes():
    ramp = RateRamp.from_params(dt=0.01, slope=1e-5, level=0.0)
    wn = WhiteNoise.from_params(dt=0.01, sigma2=1e-6)
    d = noise_densities(NoiseSum.from_terms([wn, ramp]))
    assert_allclose(d.N, math.sqrt(1e-6 * 0.01), rtol=1e-13)
    assert any("rate-ramp" in n and "left out" in n for n in d.notes)


@pytest.mark.parametrize("fmt", ["kalibr", "ardupilot", "px4", "json"])
def test_export_text_reads_back(fmt):
    dt = 0.01
    model = NoiseSum.from_terms(
        [
            WhiteNoise.from_params(dt=dt, sigma2=(N / math.sqrt(dt)) ** 2),
            RandomWalk.from_params(dt=dt, gamma2=(K * math.sqrt(dt)) ** 2),
        ]
    )
    text = export_model(model, fmt)
    assert_allclose(parse_export(text, fmt), (N, K), rtol=1e-8)  # 9 significant digits
    if fmt == "ardupilot":
        assert "EK3_GYRO_P_NSE 0.00912870929" in text
    if fmt == "px4":
        assert "param set EKF2_GYR_NOISE 0.01\n" in text
    if fmt == "json":
        d = json.loads(text)
        assert_allclose(d["kalibr"]["discrete"]["sigma_gd"], N * math.sqrt(100.0), rtol=1e-12)


def test_fitted_model_export_matches_its_parameters():
    rng = np.random.default_rng(3)
    y = rng.normal(0, 2e-3, 20000) + np.cumsum(rng.normal(0, 2e-5, 20000))
    m = NoiseSum("wn+rw").fit(y, 200.0)
    assert m.gmwm_["dropped"] == []
    d = noise_densities(m)
    assert_allclose(d.N, math.sqrt(m.terms_[0].sigma2_ / 200.0), rtol=1e-13)
    assert_allclose(d.K, math.sqrt(m.terms_[1].gamma2_ * 200.0), rtol=1e-13)


def test_arima_and_wavelet_models_are_refused():
    from driftkf import ARIMADrift

    y = np.cumsum(np.random.default_rng(1).normal(size=300))
    m = ARIMADrift(order=(1, 1, 0)).fit(y, 1.0)
    with pytest.raises(ModelError, match="cannot export a 'arima' model"):
        export_model(m, "px4")


def test_bad_export_input():
    wn = WhiteNoise.from_params(dt=0.01, sigma2=1e-6)
    with pytest.raises(InputError, match="format"):
        export_model(wn, "rosbag")
    with pytest.raises(InputError, match="ekf_dt"):
        to_px4(N, K, ekf_dt=0)
    with pytest.raises(InputError, match="lack"):
        from_ardupilot({"EK3_GYRO_P_NSE": 0.01})
    with pytest.raises(InputError, match="no EKF2_GYR_B_NOISE"):
        parse_export("param set EKF2_GYR_NOISE 0.01\n", "px4")
    with pytest.raises(ModelError):
        noise_densities(WhiteNoise())  # not fitted

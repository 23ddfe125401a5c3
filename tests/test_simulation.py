"""Simulation: statistics of generated processes against theory, unit conversions by hand."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

from driftkf import InputError
from driftkf import simulation as S


@pytest.mark.parametrize("value, unit, expected", [
    (1.0, "deg/sqrt(h)", math.pi / 180 / 60),          # deg/sqrt(h) -> rad/sqrt(s)
    (0.3, "deg/sqrt(h)", 0.3 * 2.908882086657216e-4),
    (0.005, "deg/s/sqrt(Hz)", 0.005 * math.pi / 180),
    (2e-4, "rad/s/sqrt(Hz)", 2e-4),
])
def test_noise_density_units(value, unit, expected):
    assert_allclose(S.noise_density(value, unit), expected, rtol=1e-12)


@pytest.mark.parametrize("value, unit, expected", [
    (1.0, "deg/h/sqrt(h)", math.pi / 180 / 3600 / 60),
    (10.0, "deg/h/sqrt(h)", 8.0808e-7),
    (1e-5, "rad/s/sqrt(s)", 1e-5),
])
def test_rate_random_walk_units(value, unit, expected):
    assert_allclose(S.rate_random_walk(value, unit), expected, rtol=1e-4)


def test_bias_instability_units_and_bad_unit():
    assert_allclose(S.bias_instability(1.0, "deg/h"), 4.84813681109536e-6, rtol=1e-12)
    with pytest.raises(InputError, match="noise-density unit"):
        S.noise_density(1.0, "deg/h")


def test_gauss_markov_variance_and_correlation():
    fs, sigma, tau = 10.0, 2.0, 5.0
    x = S.gauss_markov(400_000, fs, sigma, tau, rng=1)
    # 400k samples with correlation time 50 samples: ~4000 independent values -> ~2% on variance.
    assert_allclose(np.var(x), sigma ** 2, rtol=0.06)
    lag = 50
    r = np.corrcoef(x[:-lag], x[lag:])[0, 1]
    assert_allclose(r, math.exp(-lag / fs / tau), atol=0.03)


def test_gauss_markov_allan_variance_matches_closed_form():
    fs, sigma, tau_c = 10.0, 1.0, 20.0
    x = S.gauss_markov(500_000, fs, sigma, tau_c, rng=2)
    m = np.array([10, 100, 400])
    assert_allclose(S.allan_variance(x, fs, m), S.gm_allan_variance(m / fs, sigma, tau_c), rtol=0.12)


def test_random_walk_allan_slope_and_level():
    """Rate random walk: AVAR = K^2 tau / 3 (IEEE 952), slope +1 in log-log."""
    fs, K = 10.0, 1e-3
    x = S.random_walk(400_000, fs, K, rng=3)
    m = np.array([100, 1000])
    av = S.allan_variance(x, fs, m)
    slope = np.diff(np.log(av)) / np.diff(np.log(m))
    assert_allclose(slope, 1.0, atol=0.15)
    assert_allclose(av[0], K ** 2 * (m[0] / fs) / 3, rtol=0.15)


def test_white_noise_density_gives_arw_allan():
    """White noise of density N: AVAR = N^2 / tau."""
    spec = {"seed": 4, "duration": 2000.0, "sensor": {"fs": 50.0, "noise_density": S.noise_density(0.3, "deg/sqrt(h)")},
            "drift": [{"kind": "constant", "value": 0.0}], "motion": {"kind": "still"}}
    sim = S.simulate(spec)
    N = S.noise_density(0.3, "deg/sqrt(h)")
    av = S.allan_variance(sim.gyro[:, 0], sim.fs, np.array([5, 50]))
    assert_allclose(av, N ** 2 / (np.array([5, 50]) / sim.fs), rtol=0.1)


def test_flicker_allan_is_flat_at_the_bias_instability_floor():
    B = 1e-4
    sig, taus = S.flicker_terms(B, 1.0, 1000.0)
    tau = np.logspace(0.3, 2.7, 8)
    adev = np.sqrt(sum(S.gm_allan_variance(tau, s, t) for s, t in zip(sig, taus)))
    floor = math.sqrt(2 * math.log(2) / math.pi) * B
    assert np.all(np.abs(adev / floor - 1) < 0.25)


def test_arima_unit_root_and_ar_recovery():
    """ARIMA(1,1,0): differences are AR(1) with the given phi (OLS on the differences)."""
    x = S.arima(50_000, ar=[0.6], d=1, sigma=1.0, rng=5)
    w = np.diff(x)
    phi = np.dot(w[1:], w[:-1]) / np.dot(w[:-1], w[:-1])
    assert_allclose(phi, 0.6, atol=0.01)
    with pytest.raises(InputError, match="not stationary"):
        S.arima(100, ar=[1.0])


def test_integrate_rates_equals_sequential_products():
    rng = np.random.default_rng(6)
    om = rng.standard_normal((3001, 3))
    R = S.integrate_rates(om, 100.0)
    q = Rotation.identity()
    for k in range(3000):
        q = q * Rotation.from_rotvec(om[k] / 100.0)
    assert (q.inv() * R[3000]).magnitude() < 1e-12


def test_flight_rates_reproduce_attitude_and_accel_sees_gravity():
    om, R, acc, seg = S.motion_flight(20_000, 50.0, start=10.0, turns=2)
    R2 = S.integrate_rates(om, 50.0, R[0])
    assert np.max((R2.inv() * R).magnitude()) < 1e-9
    labels = {s for _, _, s in seg}
    assert {"still", "takeoff", "turn", "hover", "landing"} <= labels
    # Coordinated turn: the specific force stays along body z (tilt from it is wrong while banked).
    f_b = S._body_specific_force(R, acc)
    banked = np.abs(R.as_euler("ZYX")[:, 2]) > 0.2
    assert banked.any()
    assert np.max(np.abs(f_b[banked, :2])) < 0.05


def test_simulate_is_seeded_and_sensor_effects():
    spec = {"seed": 7, "duration": 60.0, "calibration": {"duration": 10.0},
            "sensor": {"fs": 100.0, "noise_density": 1e-3, "quantisation": 1e-3,
                       "saturation": [0.05, 1.0, 1.0], "dead_axes": [2]},
            "drift": [{"kind": "steps", "steps": [{"time": 20.0, "size": [0.0, 0.01, 0.0]}]}],
            "motion": {"kind": "sinusoid", "amplitude": [0.1, 0.0, 0.0], "frequency": [0.2, 0, 0]},
            "outage": [{"start": 5.0, "end": 15.0, "what": "heading"}]}
    a, b = S.simulate(spec), S.simulate(spec)
    assert np.array_equal(a.gyro, b.gyro)
    assert not np.array_equal(a.gyro, S.simulate({**spec, "seed": 8}).gyro)
    assert np.max(np.abs(a.gyro[:, 0])) <= 0.05 + 1e-15                 # saturation
    assert np.allclose(a.gyro[:, 1] / 1e-3, np.round(a.gyro[:, 1] / 1e-3))  # quantisation
    assert np.all(a.gyro[:, 2] == 0.0)                                   # dead axis
    # Step at 20 s after the calibration (30 s on the timeline).
    assert a.drift_true[int(29.9 * 100), 1] == 0 and a.drift_true[int(30.1 * 100), 1] == 0.01
    inside = a.outage_mask()
    assert inside[int(20 * 100)] and not inside[int(26 * 100)]
    assert not a.reference_valid[int(20 * 100), 2] and a.reference_valid[int(26 * 100), 2]

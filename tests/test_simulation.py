"""Simulation: statistics of generated processes against theory, unit conversions by hand.

Allan variances come from :func:`driftkf.allan.allan_variance` (checked itself against the
published ADIS16405 values), not from a copy inside the simulator.
"""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

from driftkf import InputError
from driftkf import simulation as S
from driftkf.allan import allan_variance


@pytest.mark.parametrize(
    "value, unit, expected",
    [
        (1.0, "deg/sqrt(h)", math.pi / 180 / 60),  # deg/sqrt(h) -> rad/sqrt(s)
        (0.3, "deg/sqrt(h)", 0.3 * 2.908882086657216e-4),
        (0.005, "deg/s/sqrt(Hz)", 0.005 * math.pi / 180),
        (2e-4, "rad/s/sqrt(Hz)", 2e-4),
    ],
)
def test_noise_density_units(value, unit, expected):
    assert_allclose(S.noise_density(value, unit), expected, rtol=1e-12)


@pytest.mark.parametrize(
    "value, unit, expected",
    [
        (1.0, "deg/h/sqrt(h)", math.pi / 180 / 3600 / 60),
        (10.0, "deg/h/sqrt(h)", 8.0808e-7),
        (1e-5, "rad/s/sqrt(s)", 1e-5),
    ],
)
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
    assert_allclose(np.var(x), sigma**2, rtol=0.06)
    lag = 50
    r = np.corrcoef(x[:-lag], x[lag:])[0, 1]
    assert_allclose(r, math.exp(-lag / fs / tau), atol=0.03)


def test_gauss_markov_allan_variance_matches_closed_form():
    fs, sigma, tau_c = 10.0, 1.0, 20.0
    x = S.gauss_markov(500_000, fs, sigma, tau_c, rng=2)
    m = np.array([10, 100, 400])
    av = allan_variance(x, fs, taus=m / fs).avar
    assert_allclose(av, S.gm_allan_variance(m / fs, sigma, tau_c), rtol=0.12)


def test_random_walk_allan_slope_and_level():
    """Rate random walk: AVAR = K^2 tau / 3 (IEEE 952), slope +1 in log-log."""
    fs, K = 10.0, 1e-3
    x = S.random_walk(400_000, fs, K, rng=3)
    m = np.array([100, 1000])
    av = allan_variance(x, fs, taus=m / fs).avar
    slope = np.diff(np.log(av)) / np.diff(np.log(m))
    assert_allclose(slope, 1.0, atol=0.15)
    assert_allclose(av[0], K**2 * (m[0] / fs) / 3, rtol=0.15)


def test_white_noise_density_gives_arw_allan():
    """White noise of density N: AVAR = N^2 / tau."""
    spec = {
        "seed": 4,
        "duration": 2000.0,
        "sensor": {"fs": 50.0, "noise_density": S.noise_density(0.3, "deg/sqrt(h)")},
        "drift": [{"kind": "constant", "value": 0.0}],
        "motion": {"kind": "still"},
    }
    sim = S.simulate(spec)
    N = S.noise_density(0.3, "deg/sqrt(h)")
    av = allan_variance(sim.gyro[:, 0], sim.fs, taus=np.array([5, 50]) / sim.fs).avar
    assert_allclose(av, N**2 / (np.array([5, 50]) / sim.fs), rtol=0.1)


def test_flicker_allan_is_flat_at_the_bias_instability_floor():
    B = 1e-4
    sig, taus = S.flicker_terms(B, 1.0, 1000.0)
    tau = np.logspace(0.3, 2.7, 8)
    adev = np.sqrt(sum(S.gm_allan_variance(tau, s, t) for s, t in zip(sig, taus, strict=True)))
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
    spec = {
        "seed": 7,
        "duration": 60.0,
        "calibration": {"duration": 10.0},
        "sensor": {
            "fs": 100.0,
            "noise_density": 1e-3,
            "quantisation": 1e-3,
            "saturation": [0.05, 1.0, 1.0],
            "dead_axes": [2],
        },
        "drift": [{"kind": "steps", "steps": [{"time": 20.0, "size": [0.0, 0.01, 0.0]}]}],
        "motion": {"kind": "sinusoid", "amplitude": [0.1, 0.0, 0.0], "frequency": [0.2, 0, 0]},
        "outage": [{"start": 5.0, "end": 15.0, "what": "heading"}],
    }
    a, b = S.simulate(spec), S.simulate(spec)
    assert np.array_equal(a.gyro, b.gyro)
    assert not np.array_equal(a.gyro, S.simulate({**spec, "seed": 8}).gyro)
    assert np.max(np.abs(a.gyro[:, 0])) <= 0.05 + 1e-15  # saturation
    assert np.allclose(a.gyro[:, 1] / 1e-3, np.round(a.gyro[:, 1] / 1e-3))  # quantisation
    assert np.all(a.gyro[:, 2] == 0.0)  # dead axis
    # Step at 20 s after the calibration (30 s on the timeline).
    assert a.drift_true[int(29.9 * 100), 1] == 0 and a.drift_true[int(30.1 * 100), 1] == 0.01
    inside = a.outage_mask()
    assert inside[int(20 * 100)] and not inside[int(26 * 100)]
    assert not a.reference_valid[int(20 * 100), 2] and a.reference_valid[int(26 * 100), 2]


def test_power_law_is_true_flicker():
    """1/f noise from the spectral generator: Allan deviation flat at 0.664 B over three decades
    (a Gauss-Markov sum is flat only between its correlation times), and the Welch spectrum."""
    import scipy.signal

    B, fs = 1e-4, 10.0
    floor = math.sqrt(2 * math.log(2) / math.pi) * B
    taus = np.array([1.0, 10.0, 100.0, 1000.0])
    adev = np.mean(
        [
            np.sqrt(allan_variance(S.power_law(200_000, fs, B, rng=s), fs, taus=taus).avar)
            for s in range(6)
        ],
        axis=0,
    )
    assert_allclose(adev / floor, 1.0, atol=0.08)
    x = S.power_law(2**18, fs, B, rng=7)
    f, P = scipy.signal.welch(x, fs, nperseg=4096)
    band = (f > 0.01) & (f < 1.0)
    ratio = P[band] / S.power_law_psd(f[band], B)
    assert_allclose(np.exp(np.mean(np.log(ratio))), 1.0, atol=0.1)  # geometric mean: log-chi2 bias
    # slope -1 in log-log
    slope = np.polyfit(np.log(f[band]), np.log(P[band]), 1)[0]
    assert_allclose(slope, -1.0, atol=0.1)
    with pytest.raises(InputError):
        S.power_law(10, fs, B, alpha=2.0)


def test_thermal_bias_is_the_polynomial_of_the_temperature_change():
    T = np.array([20.0, 25.0, 30.0])
    assert_allclose(S.thermal_bias(T, [1.0, 0.1, -0.01]), [0.0, 5 + 2.5 - 1.25, 10 + 10 - 10.0])
    assert_allclose(S.thermal_bias(T, [2.0], reference=10.0), [20.0, 30.0, 40.0])


def test_replay_drift_plays_a_stretch_of_the_series():
    series = np.cumsum(np.ones((100, 3)), axis=0) * np.array([1.0, 2.0, 3.0])
    x = S.replay_drift(series, 10.0, 2000, 10.0, rng=1)  # 200 s at 10 Hz from 10-s blocks
    assert x.shape == (2000, 3)
    # Linear between block centres: constant slope of 1/10 per second on x, 2/10 on y.
    assert_allclose(
        np.diff(x[100:-100], axis=0) * 10.0, np.tile([0.1, 0.2, 0.3], (1799, 1)), rtol=1e-9
    )
    assert not np.array_equal(x, S.replay_drift(series, 10.0, 2000, 10.0, rng=2))
    with pytest.raises(InputError, match="needs"):
        S.replay_drift(series[:5], 10.0, 2000, 10.0)


def test_simulate_with_a_shared_scene_is_the_same_simulation():
    spec = {
        "seed": 3,
        "duration": 60.0,
        "calibration": {"duration": 20.0},
        "sensor": {"fs": 50.0, "noise_density": 1e-3},
        "drift": [
            {"kind": "gauss_markov", "sigma": 1e-3, "tau": 10.0},
            {"kind": "steps", "steps": [{"time": 5.0, "size": 0.01}]},
        ],
        "motion": {"kind": "flight", "start": 2.0, "turns": 1, "hover": 2.0},
        "reference": {"kind": "heading", "sigma": 0.01},
        "outage": [{"start": 10.0, "end": 20.0, "what": "all"}],
    }
    scene = S.simulate_scene(spec)
    for seed in (3, 4):
        a, b = S.simulate(spec, seed=seed), S.simulate(spec, seed=seed, scene=scene)
        for key in (
            "gyro",
            "accel",
            "drift_true",
            "reference_valid",
            "accel_usable",
            "reference_noise",
        ):
            assert np.array_equal(getattr(a, key), getattr(b, key)), key
        idx = np.array([0, 500, 3999])
        assert np.allclose(b.reference_at(idx).as_quat(), b.reference[idx].as_quat())

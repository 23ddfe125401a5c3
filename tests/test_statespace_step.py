"""StateSpace.to_step: integer multiples, continuous forms, hold schedules, errors."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from driftkf import InputError, StateSpace, StepError
from driftkf.statespace import (
    HoldSchedule,
    continuous_ar1,
    continuous_random_walk,
    discretize,
    power_table,
    step_power,
    step_ratio,
)


def random_model(n=3, seed=0, dt=0.5, R=0.3):
    rng = np.random.default_rng(seed)
    F = rng.normal(size=(n, n))
    F *= 0.95 / np.max(np.abs(np.linalg.eigvals(F)))
    G = rng.normal(size=(n, n))
    return StateSpace(
        F=F,
        Q=G @ G.T + 0.1 * np.eye(n),
        H=rng.normal(size=n),
        x0=rng.normal(size=n),
        P0=np.eye(n),
        dt=dt,
        names=[f"s{i}" for i in range(n)],
        R=R,
    )


@pytest.mark.parametrize("k", [1, 2, 3, 5, 8, 13])
def test_integer_multiple_equals_k_steps_by_hand(k):
    ss = random_model()
    Fk, Qk = np.eye(3), np.zeros((3, 3))
    for _ in range(k):  # x_{j+1} = F x_j + w_j, accumulated by hand
        Fk = ss.F @ Fk
        Qk = ss.F @ Qk @ ss.F.T + ss.Q
    out = ss.to_step(k * ss.dt)
    assert isinstance(out, StateSpace)
    assert_allclose(out.F, Fk, rtol=1e-12, atol=1e-14)
    assert_allclose(out.Q, Qk, rtol=1e-12, atol=1e-14)
    assert out.dt == pytest.approx(k * ss.dt)
    assert pytest.approx(ss.R / k, rel=1e-15) == out.R  # white part of a k-step mean
    assert_allclose(out.x0, ss.x0, rtol=0)
    assert out.names == ss.names


def test_integer_multiple_forecast_matches_every_kth_step():
    ss = random_model(seed=3)
    k = 4
    slow = ss.to_step(k * ss.dt)
    assert_allclose(slow.forecast(5), ss.forecast(5 * k)[k - 1 :: k], rtol=1e-11)


@pytest.mark.parametrize(
    "tau, sigma2, dt", [(10.0, 2.0, 0.01), (0.5, 1e-6, 0.3), (100.0, 4.0, 7.0)]
)
def test_gauss_markov_closed_form(tau, sigma2, dt):
    # first-order Gauss-Markov: dx = -x/tau dt + dW, Qc = 2 sigma^2 / tau
    F, Q = discretize([[-1.0 / tau]], [[2.0 * sigma2 / tau]], dt)
    assert_allclose(F, [[np.exp(-dt / tau)]], rtol=1e-13)
    assert_allclose(Q, [[sigma2 * (1.0 - np.exp(-2.0 * dt / tau))]], rtol=1e-10)


@pytest.mark.parametrize(
    "phi, q, dt", [(0.9, 1.0, 1.0), (0.999, 1e-8, 0.01), (1.0, 2.0, 0.1), (1.05, 0.5, 2.0)]
)
def test_continuous_ar1_round_trip(phi, q, dt):
    A, Qc = continuous_ar1(phi, q, dt)
    F, Q = discretize(A, Qc, dt)
    assert_allclose(F, [[phi]], rtol=1e-12)
    assert_allclose(Q, [[q]], rtol=1e-9)


def test_gauss_markov_via_to_step_at_a_faster_non_integer_step():
    tau, sigma2, dt = 5.0, 3.0, 1.0
    phi = np.exp(-dt / tau)
    q = sigma2 * (1 - phi**2)
    ss = StateSpace(
        [[phi]], [[q]], [1.0], [0.0], [[sigma2]], dt, continuous=continuous_ar1(phi, q, dt), R=0.2
    )
    for new in (0.37, 0.0025, 2.5):
        out = ss.to_step(new)
        assert_allclose(out.F, [[np.exp(-new / tau)]], rtol=1e-12)
        assert_allclose(out.Q, [[sigma2 * (1 - np.exp(-2 * new / tau))]], rtol=1e-9)
        assert pytest.approx(0.2 * dt / new, rel=1e-14) == out.R


def test_random_walk_and_rate_ramp_closed_forms():
    q, dt = 0.04, 0.1
    A, Qc = continuous_random_walk(q, dt)
    F, Q = discretize(A, Qc, 0.35)
    assert_allclose(F, [[1.0]])
    assert_allclose(Q, [[q * 0.35 / dt]], rtol=1e-12)
    # rate ramp: bias b, rate r with white acceleration qr
    qr, h = 0.3, 0.7
    F, Q = discretize([[0.0, 1.0], [0.0, 0.0]], [[0.0, 0.0], [0.0, qr]], h)
    assert_allclose(F, [[1.0, h], [0.0, 1.0]], rtol=1e-14, atol=1e-15)
    assert_allclose(Q, qr * np.array([[h**3 / 3, h**2 / 2], [h**2 / 2, h]]), rtol=1e-12)


def test_hold_schedule_moves_every_kth_step():
    ss = random_model(seed=1, dt=1.0)
    sched = ss.to_step(0.25, method="hold")
    assert isinstance(sched, HoldSchedule) and sched.k == 4 and sched.dt == 0.25
    Fs, Qs = sched.periodic()
    assert [sched.is_move_step(i) for i in range(8)] == [False, False, False, True] * 2
    # one period of filter steps is exactly one model step
    Fp, Qp = np.eye(3), np.zeros((3, 3))
    for i in range(4):
        Fp = Fs[i] @ Fp
        Qp = Fs[i] @ Qp @ Fs[i].T + Qs[i]
    assert_allclose(Fp, ss.F, rtol=0)
    assert_allclose(Qp, ss.Q, rtol=0)
    assert pytest.approx(ss.R * 4) == sched.hold.R


def test_hold_with_an_integer_multiple_is_exact():
    ss = random_model(dt=0.5)
    out = ss.to_step(1.5, method="hold")
    assert isinstance(out, StateSpace)
    assert_allclose(out.F, np.linalg.matrix_power(ss.F, 3), rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize(
    "new, method, match",
    [
        (0.7, "exact", "not an integer and the model has no continuous-time form"),
        (0.25, "exact", "use method='hold'"),
        (0.3, "hold", "integer multiple of the filter step"),
        (1.0, "nearest", "unknown step conversion method"),
    ],
)
def test_step_errors(new, method, match):
    with pytest.raises(StepError, match=match):
        random_model(dt=1.0).to_step(new, method=method)


@pytest.mark.parametrize("new", [0.0, -1.0, float("inf"), float("nan"), "a"])
def test_step_that_is_not_a_positive_number_is_an_input_error(new):
    """The one step check (driftkf._checks.positive): InputError, as the correction's time
    grid raised; to_step and augment raised StepError before issue 14."""
    with pytest.raises(InputError, match="positive and finite|must be a number"):
        random_model(dt=1.0).to_step(new)


def test_ar1_without_continuous_form():
    with pytest.raises(StepError, match="no continuous-time form"):
        continuous_ar1(-0.5, 1.0, 1.0)


def test_step_ratio_tolerates_float_steps():
    assert step_ratio(0.03, 0.01) == 3 and step_ratio(1.0, 1 / 400) == 400
    assert step_ratio(0.025, 0.01) is None


def test_power_table_is_step_power_of_each_count():
    # the stacked doubling (one run for all counts) against one count at a time
    ss = random_model()
    counts = np.array([0, 1, 7, 64, 1000])
    Fs, Qs = power_table(ss.F, ss.Q, counts)
    for k, Fk, Qk in zip(counts, Fs, Qs, strict=True):
        F1, Q1 = step_power(ss.F, ss.Q, int(k))
        assert_allclose(Fk, F1, rtol=1e-13, atol=1e-15)
        assert_allclose(Qk, Q1, rtol=1e-13, atol=1e-15)
    assert_allclose(Fs[0], np.eye(3), rtol=0)
    assert_allclose(Qs[0], 0.0, atol=0)
    with pytest.raises(StepError, match=">= 0"):
        power_table(ss.F, ss.Q, np.array([3, -1]))

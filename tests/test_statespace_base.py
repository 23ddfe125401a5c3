"""StateSpace container and block-diagonal sums."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from driftkf import ModelError, StateSpace
from driftkf.statespace import block_diag


def gm(phi, q, dt=1.0):
    return StateSpace(
        F=[[phi]], Q=[[q]], H=[1.0], x0=[1.0], P0=[[q / (1 - phi**2)]], dt=dt, names=["b"]
    )


def test_shapes_are_n_vectors():
    ss = gm(0.9, 1.0)
    assert ss.H.shape == (1,) and ss.x0.shape == (1,) and ss.F.shape == (1, 1)


def test_forecast_is_H_F_power_x():
    ss = gm(0.5, 1.0)
    assert_allclose(ss.forecast(3), [0.5, 0.25, 0.125])


def test_block_diag_sums_drifts():
    a, b = gm(0.5, 1.0), gm(0.9, 2.0)
    s = block_diag(a, b)
    assert s.n_states == 2 and s.names == ["p0.b", "p1.b"]
    assert_allclose(s.forecast(4), a.forecast(4) + b.forecast(4), rtol=1e-15)
    assert_allclose(s.Q, np.diag([1.0, 2.0]))


def test_block_diag_refuses_different_steps():
    with pytest.raises(ModelError, match="different steps"):
        block_diag(gm(0.5, 1.0, dt=1.0), gm(0.5, 1.0, dt=0.1))


def test_dict_round_trip():
    ss = block_diag(gm(0.5, 1.0), gm(0.9, 2.0))
    back = StateSpace.from_dict(ss.to_dict())
    for name in ("F", "Q", "H", "x0", "P0"):
        assert_allclose(getattr(back, name), getattr(ss, name), rtol=0)
    assert back.names == ss.names and back.dt == ss.dt

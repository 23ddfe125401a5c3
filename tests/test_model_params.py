"""Model API habits: fit(y, fs=...) or a Series, get_params / set_params with scikit-learn
semantics (the clone contract: a model rebuilt from get_params() has the same params)."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

import driftkf
from driftkf import InputError

MODELS = [lambda: driftkf.ARIMADrift(order=(1, 0, 0)),
          lambda: driftkf.WaveletARDrift(level=2, window=64),
          lambda: driftkf.NoiseSum("wn+gm")]


def _series():
    rng = np.random.default_rng(5)
    x = np.zeros(2000)
    for i in range(1, x.size):
        x[i] = 0.98 * x[i - 1] + 1e-4 * rng.standard_normal()
    return x + 3e-4 * rng.standard_normal(x.size)


@pytest.mark.parametrize("make", MODELS)
def test_fs_positional_keyword_or_from_a_series(make):
    y = _series()
    a = make().fit(y, 50.0)
    b = make().fit(y, fs=50.0)
    c = make().fit(driftkf.Series(y, 50.0))
    for m in (b, c):
        assert m.dt_ == a.dt_
        assert_allclose(m.forecast(5), a.forecast(5), rtol=0, atol=0)
    with pytest.raises(InputError, match="sample rate"):
        make().fit(y)
    with pytest.raises(InputError, match="disagrees"):
        make().fit(driftkf.Series(y, 50.0), fs=25.0)


@pytest.mark.parametrize("make", MODELS)
def test_set_params_round_trips_get_params(make):
    m = make()
    params = m.get_params()
    assert m.set_params(**params) is m
    assert m.get_params() == params
    name = "average"
    assert m.set_params(**{name: 2}).get_params()[name] == 2
    with pytest.raises(InputError, match="invalid parameter"):
        m.set_params(no_such_parameter=1)
    assert type(m)(**m.get_params()).get_params() == m.get_params()


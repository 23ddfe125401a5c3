"""The top-level namespace: what ``driftkf.__all__`` offers, and the names that left it
(issue 14) still working, with a DeprecationWarning, as the very same objects."""

import importlib
import warnings

import numpy as np
import pytest

import driftkf

# name -> (home module, attribute): where each moved name lives, written out here
# independently of driftkf._MOVED so that a wrong home fails the test
MOVED = {
    "correct_logs": ("driftkf.fleet", "correct_logs"),
    "load_models": ("driftkf.models._modelset", "load_models"),
    "pooled_wavelet_variance": ("driftkf.pooling", "pooled_wavelet_variance"),
    "block_diag": ("driftkf.statespace", "block_diag"),
    "HoldSchedule": ("driftkf.statespace", "HoldSchedule"),
    "rewrite_dataflash": ("driftkf.logio", "rewrite_dataflash"),
    "write_dataflash": ("driftkf.logio", "write_dataflash"),
    "to_kalibr": ("driftkf.exports", "to_kalibr"),
    "from_kalibr": ("driftkf.exports", "from_kalibr"),
    "to_ardupilot": ("driftkf.exports", "to_ardupilot"),
    "from_ardupilot": ("driftkf.exports", "from_ardupilot"),
    "to_px4": ("driftkf.exports", "to_px4"),
    "from_px4": ("driftkf.exports", "from_px4"),
}


@pytest.mark.parametrize("name", sorted(MOVED))
def test_moved_name_warns_and_is_the_same_object(name):
    home, attr = MOVED[name]
    expected = getattr(importlib.import_module(home), attr)
    with pytest.warns(DeprecationWarning, match=f"driftkf.{name} is deprecated"):
        got = getattr(driftkf, name)
    assert got is expected
    assert name not in driftkf.__all__


@pytest.mark.parametrize("name", sorted(MOVED))
def test_from_import_of_a_moved_name_warns_too(name):
    with pytest.warns(DeprecationWarning):
        exec(f"from driftkf import {name}", {})


def test_every_public_name_resolves_without_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for name in driftkf.__all__:
            assert getattr(driftkf, name) is not None, name
    assert len(driftkf.__all__) == len(set(driftkf.__all__))


def test_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
        driftkf.no_such_name  # noqa: B018


def test_model_set_load_reads_what_save_wrote(tmp_path):
    """ModelSet.load replaces driftkf.load_models (the near twin of load_model)."""
    y = np.cumsum(np.random.default_rng(1).normal(0.0, 1e-4, 2000))
    models = driftkf.ModelSet({"IMU[0]": driftkf.RandomWalk().fit(y, fs=50.0)}, {"log": "x"})
    models.save(tmp_path / "m.json")
    back = driftkf.ModelSet.load(tmp_path / "m.json")
    assert back.to_dict() == models.to_dict()
    with pytest.warns(DeprecationWarning):
        old = driftkf.load_models(tmp_path / "m.json")
    assert old.to_dict() == back.to_dict()

"""driftkf allan, driftkf export, driftkf fit --method gm | gmwm | noise."""

import json
import math

import numpy as np
import pytest
import scipy.signal
from numpy.testing import assert_allclose

from driftkf import allan_variance, load_model, noise_coefficients, parse_export


@pytest.fixture
def gyro_npz(tmp_path):
    rng = np.random.default_rng(5)
    n = 2**17
    phi = math.exp(-1 / 500.0)
    gm = scipy.signal.lfilter([1.0], [1.0, -phi], rng.normal(0, 5e-4 * math.sqrt(1 - phi * phi), n))
    y = 0.01 + rng.normal(0, 2e-3, n) + gm
    path = tmp_path / "gyro.npz"
    np.savez(path, gyro=y, fs=np.array(100.0), gyro_units=np.array("rad/s"))
    return path, y


def test_allan_json_equals_library(run_cli, gyro_npz, tmp_path):
    path, y = gyro_npz
    plot = tmp_path / "adev.png"
    code, out, err = run_cli("allan", path, "--json", "--plot", plot, "--wavelet")
    assert code == 0, err
    d = json.loads(out)
    av = allan_variance(y, 100.0)
    assert_allclose(d["allan"]["avar"], av.avar, rtol=1e-14)
    assert_allclose(d["allan"]["taus_s"], av.taus, rtol=1e-14)
    assert set(d["coefficients"]["terms"]) == {"Q", "N", "B", "K", "R"}
    N = d["coefficients"]["terms"]["N"]["value"]
    assert_allclose(N, 2e-3 * math.sqrt(0.01), rtol=0.1)
    lib = noise_coefficients(av)
    for name, t in d["coefficients"]["terms"].items():
        ref = lib[name]
        assert t["resolved"] == ref.resolved and t["ci_low"] == ref.ci_low
        assert t["upper_bound"] == ref.upper_bound
        assert (t["value"] is None) == (t["upper_bound"] is not None)
    assert len(d["wavelet_variance"]["variance"]) == 16
    assert plot.read_bytes()[:4] == b"\x89PNG"
    # the plot is not overwritten without --force
    code, out, err = run_cli("allan", path, "--plot", plot)
    assert code == 2 and "exists" in err and len(err.strip().splitlines()) == 1


def test_allan_text_output(run_cli, gyro_npz):
    code, out, err = run_cli("allan", gyro_npz[0])
    assert code == 0
    assert "angle random walk" in out and "tau_s" in out
    assert "95% chi-square intervals" in out and "upper bound" in out


def test_allan_bad_input(run_cli, tmp_path):
    p = tmp_path / "flat.npy"
    np.save(p, np.ones(1000))
    code, out, err = run_cli("allan", p, "--fs", "100", "--units", "rad/s")
    assert code == 2 and "constant" in err and len(err.strip().splitlines()) == 1
    code, out, err = run_cli("allan", tmp_path / "missing.npy", "--fs", "1", "--units", "rad/s")
    assert code == 2


@pytest.mark.parametrize(
    "method, kind", [("gm", "noise-sum"), ("gmwm", "noise-sum"), ("noise", "noise-sum")]
)
def test_fit_noise_methods_then_export(run_cli, gyro_npz, tmp_path, method, kind):
    path, y = gyro_npz
    model_path = tmp_path / f"{method}.json"
    args = ["fit", path, "--method", method, "-o", model_path]
    if method == "gmwm":
        args += ["--components", "wn+gm"]
    code, out, err = run_cli(*args)
    assert code == 0, err
    model = load_model(model_path)
    assert model.kind == kind
    if method in ("gm", "gmwm"):
        assert model.components_ == ["white-noise", "gauss-markov"]
    if method == "noise":
        assert model.components_ == ["white-noise", "gauss-markov"]
        assert model.gmwm_["selection"][0]["components"] == ["white-noise", "gauss-markov"]
    # the 5 s Gauss-Markov counts as white noise below the default 10 s split: K = 0 is refused
    code, out, err = run_cli("export", model_path, "--format", "px4")
    assert code == 2 and "K = 0" in err and "--allow-zero" in err
    assert len(err.strip().splitlines()) == 1
    code, out, err = run_cli("export", model_path, "--format", "px4", "--allow-zero")
    assert code == 0, err
    assert "K = 0 exported on request" in out
    Nx, Kx = parse_export(out, "px4")
    assert Kx == 0.0
    # white 2e-3 rad/s at 100 Hz plus the 5 s Gauss-Markov counted as white (2 sigma_b^2
    # tau): the latter is read from ~260 correlation times, so 25 %
    assert_allclose(Nx, math.hypot(2e-3 * 0.1, 5e-4 * math.sqrt(2 * 5.0)), rtol=0.25)
    out_file = tmp_path / f"{method}.parm"
    assert (
        run_cli("export", model_path, "--format", "ardupilot", "-o", out_file, "--allow-zero")[0]
        == 0
    )
    assert_allclose(parse_export(out_file.read_text(), "ardupilot"), (Nx, Kx), rtol=1e-8)
    code, out, err = run_cli(
        "export", model_path, "--format", "ardupilot", "-o", out_file, "--allow-zero"
    )
    assert code == 2 and "exists" in err
    # as a random walk (split below its 5 s), the same model exports a non-zero bias noise
    code, out, err = run_cli("export", model_path, "--format", "px4", "--gm-split", "1")
    assert code == 0, err
    assert parse_export(out, "px4")[1] > 0


def test_export_refuses_non_noise_models(run_cli, tmp_path):
    y = np.cumsum(np.random.default_rng(2).normal(size=500))
    p = tmp_path / "s.npy"
    np.save(p, y)
    m = tmp_path / "arima.json"
    assert (
        run_cli(
            "fit",
            p,
            "--fs",
            "1",
            "--units",
            "rad/s",
            "--method",
            "arima",
            "--order",
            "1,1,0",
            "-o",
            m,
        )[0]
        == 0
    )
    code, out, err = run_cli("export", m, "--format", "kalibr")
    assert code == 2 and "cannot export" in err
    code, out, err = run_cli("export", m, "--format", "yaml")
    assert code == 2

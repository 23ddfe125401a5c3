"""The code blocks of docs/state_space.md run, and the attitude example finds the gyro bias."""

import re

import numpy as np
from numpy.testing import assert_allclose

from conftest import REPO

DOC = REPO / "docs" / "state_space.md"


def doc_namespace():
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)
    assert len(blocks) >= 3, "docs/state_space.md lost its examples"
    ns = {}
    for code in blocks:
        exec(compile(code, str(DOC), "exec"), ns)
    return ns


def test_state_space_doc_examples_run_and_estimate_the_bias(capsys):
    ns = doc_namespace()
    akf, idx = ns["akf"], ns["idx"]
    assert idx.names == ["host.0", "host.1", "drift0.b", "drift1.b"]
    # the 1 s Gauss-Markov model converted exactly to 100 Hz
    assert_allclose(akf.F[2, 2], np.exp(-0.01 / 300.0), rtol=1e-12)
    assert_allclose(akf.F[0, 2], -0.01, rtol=0)
    est, sd, true_bias = ns["est"], ns["sd"], ns["true_bias"]
    assert np.all(np.abs(est - true_bias) < 4 * sd)
    assert np.all(sd < 1e-3)  # ten minutes pin the bias down to a fraction of sigma
    # augment_matrices, the coupling the correction uses: input coupling in F, the gyro row
    # reads the drift, the readout is the drift state
    assert_allclose(ns["model"].F[0], [[1.0, -0.01], [0.0, 0.999]], rtol=0)
    assert_allclose(ns["model"].H, [[1.0, 0.0], [0.0, 1.0]], rtol=0)
    assert_allclose(ns["aidx"].readout(0), [0.0, 1.0], rtol=0)
    assert ns["smoothed"] and ns["mean"].shape == (1000,)
    # the held example: the drift block moves on every 4th step only
    assert_allclose(ns["Fs"][:, 1, 1], [1.0, 1.0, 1.0, 0.95], rtol=0)

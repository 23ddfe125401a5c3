"""The paper's published numbers in driftkf.models._paper against the paper's own text.

The paper (``../shared/paper/000_*.txt``, its eq. (4)) and its English restatement
(``../shared/paper/METHOD.md``) are read and their AR(16) equation parsed; the tests skip
with a reason when the folder is absent.
"""

import re

import numpy as np
import pytest

from conftest import REPO
from driftkf.models import differences_from_levels
from driftkf.models._paper import PAPER_AR16, PAPER_INTERCEPT

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

PAPER_DIR = REPO.parent / "shared" / "paper"

#: One term ``+ 0.2997 x_{t-1}`` of eq. (4) (LaTeX in the paper, plain text in METHOD.md).
_TERM = re.compile(r"([+-])\s*([0-9.]+)\s*x_\{t-(\d+)\}")
_INTERCEPT = re.compile(r"x_t\s*=\s*([0-9.]+)")


def _equation_4(text):
    """(intercept, coefficients lag 1..16) of the first ``x_t = c + ... x_{t-16}`` in text."""
    start = _INTERCEPT.search(text)
    assert start is not None, "no 'x_t = ...' equation found"
    end = text.index("a_t", start.end())
    terms = _TERM.findall(text[start.end() : end])
    lags = [int(lag) for _, _, lag in terms]
    assert lags == list(range(1, 17)), lags
    coefs = [float(value) * (-1.0 if sign == "-" else 1.0) for sign, value, _ in terms]
    return float(start.group(1)), np.array(coefs)


def _read(pattern):
    files = sorted(PAPER_DIR.glob(pattern))
    if not files:
        pytest.skip(f"the paper is not found at {PAPER_DIR / pattern}")
    return files[0].read_text(encoding="utf-8")


@pytest.mark.parametrize("pattern", ["000_*.txt", "METHOD.md"])
def test_paper_ar16_is_the_published_equation_4(pattern):
    intercept, coefs = _equation_4(_read(pattern))
    # the printed digits, exactly: the constants are those numbers, not values near them
    assert intercept == PAPER_INTERCEPT
    assert PAPER_AR16.tolist() == coefs.tolist()


def test_paper_ar16_sums_to_what_the_paper_says():
    """METHOD.md: "Its AR coefficients sum to 1.000004" (the rounded unit root)."""
    said = re.search(r"sum to ([0-9.]+)", _read("METHOD.md"))
    assert said is not None
    assert round(float(PAPER_AR16.sum()), 6) == float(said.group(1))


def test_paper_ar16_is_read_only():
    """Shared by the tests and the benchmarks: nobody may change it in place."""
    with pytest.raises(ValueError, match="read-only"):
        PAPER_AR16[0] = 0.0


def test_the_paper_scenario_drifts_with_equation_4():
    """scenarios/arima_paper.toml writes the AR(15) of the differences out (a data file
    cannot import): it must be what eq. (4) gives with its unit root factored out."""
    spec = tomllib.loads((REPO / "scenarios" / "arima_paper.toml").read_text())
    (drift,) = spec["drift"]
    ar15 = differences_from_levels(PAPER_AR16, PAPER_INTERCEPT, d=1)[0]
    assert drift["kind"] == "arima" and drift["d"] == 1
    np.testing.assert_allclose(drift["ar"], ar15, rtol=0, atol=1e-12)

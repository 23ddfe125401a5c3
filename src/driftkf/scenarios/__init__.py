"""Simulated scenarios: TOML files that say what to simulate, and the runner that compares
drift estimators against the known truth.

- :mod:`driftkf.scenarios._spec` -- reading and checking ``scenarios/*.toml`` (schema in
  ``docs/scenarios.md``);
- :mod:`driftkf.scenarios._runner` -- simulate, fit on the calibration segment, filter, report;
- :mod:`driftkf.scenarios._stats` -- pooled metrics, paired ratios with run-bootstrap intervals;
- :mod:`driftkf.scenarios._exact` -- the exact-filter oracle (true model, linear twin);
- :mod:`driftkf.scenarios._filters` -- the compiled attitude filter, linear filter, IMU blocks.
"""

from ._runner import (
    EKF_DEFAULT_GBIAS_P_NSE,
    EKF_DT,
    FITTED,
    ScenarioReport,
    format_ratio,
    oracle_state_space,
    run_scenario,
)
from ._spec import (
    DRIFT_KINDS,
    ESTIMATORS,
    REAL_DATA_ENV,
    RealDataMissing,
    load_scenario,
    parse_scenario,
    real_data_dir,
)
from ._stats import METRICS, paired_ratio

__all__ = [
    "load_scenario",
    "parse_scenario",
    "ESTIMATORS",
    "DRIFT_KINDS",
    "FITTED",
    "run_scenario",
    "ScenarioReport",
    "oracle_state_space",
    "EKF_DEFAULT_GBIAS_P_NSE",
    "EKF_DT",
    "RealDataMissing",
    "REAL_DATA_ENV",
    "real_data_dir",
    "paired_ratio",
    "METRICS",
    "format_ratio",
]

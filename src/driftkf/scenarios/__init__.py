"""Simulated scenarios: TOML files that say what to simulate, and the runner that compares
drift estimators against the known truth.

- :mod:`driftkf.scenarios._spec` -- reading and checking ``scenarios/*.toml`` (schema in
  ``docs/scenarios.md``);
- :mod:`driftkf.scenarios._runner` -- simulate, fit on the calibration segment, filter, report.
"""

from ._spec import DRIFT_KINDS, ESTIMATORS, load_scenario, parse_scenario
from ._runner import (EKF_DEFAULT_GBIAS_P_NSE, EKF_DT, ScenarioReport, oracle_state_space,
                      run_scenario)

__all__ = ["load_scenario", "parse_scenario", "ESTIMATORS", "DRIFT_KINDS",
           "run_scenario", "ScenarioReport", "oracle_state_space", "EKF_DEFAULT_GBIAS_P_NSE",
           "EKF_DT"]

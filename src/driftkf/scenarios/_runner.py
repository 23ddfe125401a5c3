"""Run a scenario: simulate, fit on the calibration segment, filter, compare estimators.

Protocol (the same for every estimator, so the comparison is fair):

1. simulate the scenario ``runs`` times (seeds ``seed .. seed + runs - 1``;
   :func:`driftkf.simulation.simulate` on one shared :func:`~driftkf.simulation.simulate_scene`);
2. per live gyro axis, build the estimator's drift model at the filter step
   ``T`` from the calibration segment (a still recording before the motion):
   fitted models are fitted on it, the random-walk bias is tuned on it, the
   oracle is built from the true process;
3. bring each drift model's state to the end of the calibration segment by
   filtering the calibration block means with it (the gyro measures drift +
   white noise when still), with the fast batch filter :func:`driftkf.kalman.batch_filter`;
4. run the attitude filter of :class:`driftkf.attitude.AttitudeEstimator` with
   those drift states (added by :func:`driftkf.augment`) over the motion, from
   the same initial attitude for everyone (the same equations, compiled:
   :mod:`._filters`); ``oracle-exact`` instead runs the true model in the
   exact linear filter of the run's linear twin (:mod:`._exact`);
5. compare with the truth: drift-estimate RMSE, attitude-error RMSE, k-step
   drift forecast RMSE, attitude error at the end of each outage; inside and
   outside the outages; pooled over the runs, estimators compared by paired
   ratios with run-bootstrap intervals (:mod:`._stats`).

The random-walk bias state is what ArduPilot EKF3 and PX4 EKF2 carry. Both
add process noise ``(p dt_ekf)^2`` per EKF step to the bias (``p`` is
``EK3_GBIAS_P_NSE`` / ``EKF2_GYR_B_NOISE`` in rad/s^2, default 1e-3; ``dt_ekf``
about 0.01 s), i.e. a rate random walk of spectral density ``q = p^2 dt_ekf``.
``rw`` tunes ``q`` from the calibration data (method of moments on the block
means, equivalent to reading the rate-random-walk coefficient K off the
Allan curve, ``q = K^2``) and reports the equivalent ``p``; ``rw-default``
uses the autopilots' default ``p = 1e-3`` at ``dt_ekf = 0.01`` s.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import models
from .._errors import DriftKFError, InputError, ModelError
from ..attitude import AttitudeEstimator, rotation_error
from ..kalman import batch_filter
from ..simulation import GRAVITY, flicker_terms, simulate, simulate_scene
from ..statespace import StateSpace, block_diag
from ._exact import exact_block_model, power_law_gm_terms
from ._filters import attitude_filter, imu_blocks_fast, linear_filter
from ._spec import ESTIMATORS, check_size, load_scenario
from ._stats import paired_ratio, pooled, run_sums

__all__ = [
    "run_scenario",
    "ScenarioReport",
    "oracle_state_space",
    "EKF_DEFAULT_GBIAS_P_NSE",
    "EKF_DT",
    "FITTED",
]

#: ArduPilot EK3_GBIAS_P_NSE and PX4 EKF2_GYR_B_NOISE default, rad/s^2.
EKF_DEFAULT_GBIAS_P_NSE = 1e-3
#: The EKF prediction step both autopilots use (EKF2: 10 ms; EKF3: about 12 ms), s.
EKF_DT = 0.01
#: Estimators whose drift model is fitted on the calibration data.
FITTED = ("arima", "wavelet-ar", "noise")

_RAD2DEGH = 180.0 / math.pi * 3600.0
_DETERMINISTIC = ("ramp", "temperature", "thermal", "steps", "constant")


@dataclass
class ScenarioReport:
    """Result of :func:`run_scenario`.

    Attributes
    ----------
    name, description : str
    step : float
        Filter step (s).
    results : list of dict
        One per estimator: ``estimator``, ``ok``, metrics pooled over the runs
        (``drift_rmse_degh``, ``att_rmse_deg``, ``att_rmse_in_outage_deg``,
        ``att_rmse_outside_deg``, ``drift_rmse_in_outage_degh``,
        ``drift_rmse_outside_degh``, ``forecast_rmse_degh``,
        ``outage_end_err_deg``), the paired ratios ``vs_oracle_exact``
        (attitude RMSE / oracle-exact's) and ``vs_rw_in_outage`` (attitude
        RMSE inside outages / rw's), each ``{ratio, ci_low, ci_high, runs}``,
        ``models`` (one-line description per axis, first run), ``seconds``;
        or ``error`` when it could not run.
    notes : list of str
    seeds : list of int
        The runs' seeds.
    per_run : dict
        Estimator -> list of per-run sums (:func:`driftkf.scenarios._stats.run_sums`).
    """

    name: str
    description: str
    step: float
    forecast_steps: int
    results: list
    notes: list = field(default_factory=list)
    outages: list = field(default_factory=list)
    live_axes: list = field(default_factory=list)
    seconds: float = 0.0
    runs: int = 1
    seeds: list = field(default_factory=list)
    per_run: dict = field(default_factory=dict, repr=False)

    def result(self, estimator: str) -> dict[str, Any]:
        for r in self.results:
            if r["estimator"] == estimator:
                return r
        raise KeyError(estimator)

    def compare(self, a: str, b: str, metric: str = "att_rmse_deg") -> dict[str, Any]:
        """Paired ratio of pooled ``metric`` A/B over the runs with its 95 % bootstrap interval.

        Returns ``{metric, ratio, ci_low, ci_high, runs}``; "A beats B" when ``ci_high < 1``.
        """
        for e in (a, b):
            if e not in self.per_run:
                raise KeyError(f"{e} did not run in {self.name}")
        return paired_ratio(self.per_run[a], self.per_run[b], metric)

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "description": self.description,
            "step_s": self.step,
            "forecast_steps": self.forecast_steps,
            "live_axes": self.live_axes,
            "outages": self.outages,
            "runs": self.runs,
            "seeds": self.seeds,
            "results": self.results,
            "notes": self.notes,
            "seconds": self.seconds,
        }

    def table(self) -> str:
        cols = [
            ("estimator", "estimator", "{}"),
            ("att_rmse_deg", "att RMSE deg", "{:.4f}"),
            ("att_rmse_in_outage_deg", "in outage", "{:.4f}"),
            ("att_rmse_outside_deg", "outside", "{:.4f}"),
            ("drift_rmse_degh", "drift RMSE deg/h", "{:.3f}"),
            ("forecast_rmse_degh", f"{self.forecast_steps}-step fc deg/h", "{:.3f}"),
            ("vs_oracle_exact", "att / oracle-exact [95% CI]", "ratio"),
            ("vs_rw_in_outage", "in outage / rw [95% CI]", "ratio"),
        ]
        seeds = (
            f"seeds {self.seeds[0]}-{self.seeds[-1]}"
            if len(self.seeds) > 1
            else f"seed {self.seeds[0]}"
            if self.seeds
            else ""
        )
        lines = [
            f"scenario {self.name}: {self.description}",
            f"  {self.runs} run(s) ({seeds}), filter step {self.step:g} s, live axes "
            f"{self.live_axes}, outages "
            + ", ".join(f"{o['what']} {o['start']:g}-{o['end']:g} s" for o in self.outages),
        ]
        lines += ["  " + " | ".join(c[1] for c in cols)]
        for r in self.results:
            if not r.get("ok"):
                lines.append(f"  {r['estimator']} | not run: {r['error']}")
                continue
            cells = []
            for key, _, fmt in cols:
                v = r.get(key)
                if fmt == "ratio":
                    cells.append(format_ratio(v))
                elif isinstance(v, float) and not math.isfinite(v):
                    cells.append("-")
                else:
                    cells.append(fmt.format(v))
            lines.append("  " + " | ".join(cells))
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)


def format_ratio(c: dict[str, Any] | None) -> str:
    """``0.953 [0.921, 0.987]`` for a :func:`paired_ratio` dict ("-" when absent)."""
    if not c or not math.isfinite(c.get("ratio", float("nan"))):
        return "-"
    return f"{c['ratio']:.3f} [{c['ci_low']:.3f}, {c['ci_high']:.3f}]"


# ---- drift models per estimator ---------------------------------------------------------------


def _gm_ss(sigma, tau, T):
    phi = math.exp(-T / tau)
    return StateSpace(
        F=[[phi]],
        Q=[[sigma**2 * (1.0 - phi * phi)]],
        H=[1.0],
        x0=[0.0],
        P0=[[sigma**2]],
        dt=T,
        names=["gm"],
        continuous=([[-1.0 / tau]], [[2.0 * sigma**2 / tau]]),
    )


def _rw_ss(q, T, x0=0.0, p0=0.0, name="rw"):
    return StateSpace(
        F=[[1.0]],
        Q=[[q * T]],
        H=[1.0],
        x0=[x0],
        P0=[[max(p0, q * T)]],
        dt=T,
        names=[name],
        continuous=([[0.0]], [[q]]),
    )


def oracle_state_space(
    components: Sequence[dict[str, Any]],
    axis: int,
    T: float,
    *,
    duration: float | None = None,
    fs: float | None = None,
) -> StateSpace | None:
    """State space at step ``T`` of the stochastic part of the true drift of ``axis``.

    Deterministic parts (ramp, temperature, thermal, steps, constant) are not
    in it: the oracle is given them exactly (they are removed from its gyro
    input). Power-law noise has no finite state space: Gauss-Markov terms
    fitted to its spectrum between ``1 / (2 duration)`` and ``min(fs/2, 4/T)``
    stand in for it. None when the drift has no stochastic part.

    Raises
    ------
    InputError
        An ARIMA component whose step is not ``T``.
    ModelError
        Replayed real drift (no true model).
    """
    parts = []
    for c in components:
        kind = c["kind"]
        if kind == "gauss_markov":
            if c["sigma"][axis] > 0:
                parts.append(_gm_ss(float(c["sigma"][axis]), float(c["tau"][axis]), T))
        elif kind == "random_walk":
            K = float(c["K"][axis])
            if K > 0:
                parts.append(_rw_ss(K * K, T, p0=K * K * T))
        elif kind == "flicker":
            if c["B"][axis] > 0:
                sig, taus = flicker_terms(float(c["B"][axis]), c["tau_min"], c["tau_max"])
                parts += [_gm_ss(float(s), float(t), T) for s, t in zip(sig, taus, strict=True)]
        elif kind == "power_law":
            if c["B"][axis] > 0:
                if duration is None or fs is None:
                    raise InputError("a power-law drift's oracle needs the record duration and fs")
                sig, taus = power_law_gm_terms(
                    float(c["B"][axis]),
                    float(c.get("alpha", 1.0)),
                    1.0 / (2.0 * duration),
                    min(fs / 2.0, 4.0 / T),
                )
                parts += [_gm_ss(float(s), float(t), T) for s, t in zip(sig, taus, strict=True)]
        elif kind == "replay":
            raise ModelError("replayed real drift has no true model: no oracle")
        elif kind == "arima":
            if abs(c["step"] - T) > 1e-9 * T:
                raise InputError(
                    f"the oracle needs the ARIMA drift at the filter step: arima.step = "
                    f"{c['step']} s, estimation.step = {T} s"
                )
            sig = float(c["sigma"][axis])
            # Intercept c of phi(B)(1-B)^d x = c + a: mean of the differences is c / phi(1).
            mean = (
                float(c.get("intercept", 0.0)) / (1.0 - sum(c["ar"]))
                if c["ar"]
                else float(c.get("intercept", 0.0))
            )
            parts.append(
                models.arima_state_space(
                    c["ar"],
                    c["ma"],
                    int(c["d"]),
                    mean,
                    sig * sig,
                    T,
                    variance_scale=max(sig * sig, 1e-30),
                )
            )
    if not parts:
        return None
    return parts[0] if len(parts) == 1 else block_diag(*parts)


def _rw_q_from_calibration(z, T):
    """Rate-random-walk density q ((rad/s)^2/s) of block means ``z`` at step ``T``.

    Method of moments for random walk + white noise: ``Var(z[k+L] - z[k]) =
    q L T + 2 s^2``, solved from lags 1 and ``L = n/10``. Floored at a tiny
    positive value (a bias that never moves still gets a little process noise,
    as every EKF tuning does).
    """
    n = z.size
    L = max(2, n // 10)
    v1 = np.var(z[1:] - z[:-1])
    vL = np.var(z[L:] - z[:-L])
    q = (vL - v1) / ((L - 1) * T)
    floor = 1e-6 * v1 / T
    return float(max(q, floor))


def _fit_models(name, z_cal, T, components, axis, duration, fs):
    """Drift StateSpace (step T) of estimator ``name`` for one axis, and a one-line description."""
    if name == "constant":
        mean = float(z_cal.mean())
        return StateSpace(
            F=[[1.0]], Q=[[0.0]], H=[1.0], x0=[mean], P0=[[0.0]], dt=T, names=["bias"]
        ), f"constant {mean * _RAD2DEGH:.3g} deg/h"
    if name == "rw":
        q = _rw_q_from_calibration(z_cal, T)
        p_equiv = math.sqrt(q / EKF_DT)
        return (
            _rw_ss(q, T, float(z_cal.mean()), float(np.var(z_cal))),
            f"random walk q={q:.3g} (rad/s)^2/s (EK3_GBIAS_P_NSE equiv. {p_equiv:.3g} rad/s^2)",
        )
    if name == "rw-default":
        q = EKF_DEFAULT_GBIAS_P_NSE**2 * EKF_DT
        return (
            _rw_ss(q, T, float(z_cal.mean()), float(np.var(z_cal))),
            f"random walk, autopilot default p={EKF_DEFAULT_GBIAS_P_NSE:g} rad/s^2 at {EKF_DT} s",
        )
    if name == "oracle":
        ss = oracle_state_space(components, axis, T, duration=duration, fs=fs)
        return ss, "true process" + ("" if ss is not None else " (deterministic only)")
    raise AssertionError(name)


def _fit_library_model(name, y_cal, fs, N, est):
    """A fitted driftkf DriftModel for ``name`` (arima, wavelet-ar, noise)."""
    if name == "arima":
        m = models.ARIMADrift(order=est["arima_order"], max_ar=est["arima_max_ar"], average=N)
        m.fit(y_cal, fs)
        p, d, q = m.order_
        return m, f"ARIMA({p},{d},{q})"
    if name == "wavelet-ar":
        m = models.WaveletARDrift(
            wavelet=est["wavelet"],
            level=est["wavelet_level"],
            ar_order=est["wavelet_ar_order"],
            protocol="causal",
            average=N,
        )
        m.fit(y_cal, fs)
        return (
            m,
            f"wavelet-AR {est['wavelet']} L{est['wavelet_level']} "
            f"AR({est['wavelet_ar_order']}) causal",
        )
    if name == "noise":
        return _fit_noise_model(y_cal, fs, N, est["noise_model"])
    raise AssertionError(name)


#: Scenario ``noise_model`` names -> NoiseSum components (white noise is the gyro's ARW).
NOISE_MODELS = {
    "gm1": "wn+gm",
    "gm2": "wn+2*gm",
    "gm3": "wn+3*gm",
    "rw": "wn+rw",
    "gm1+rw": "wn+gm+rw",
}


def _fit_noise_model(y_cal, fs, N, kind):
    """A sum of noise terms fitted by GMWM on the block means (driftkf's noise models)."""
    m = models.NoiseSum(components=NOISE_MODELS[kind], average=N)
    m.fit(y_cal, fs)
    return m, f"GMWM {NOISE_MODELS[kind]}"


def _state_space_at_end_of_calibration(ss, z_cal, white_var):
    """The model's state after filtering the calibration block means (still: drift + white)."""
    # A model with its own white part says how noisy the block means are; else the gyro's ARW.
    r_meas = ss.R if ss.R > 0 else white_var
    x, P = _filter_last(z_cal, ss.F, ss.H.reshape(1, -1), ss.Q, np.array([[r_meas]]), ss.x0, ss.P0)
    return StateSpace(
        F=ss.F,
        Q=ss.Q,
        H=ss.H,
        x0=x,
        P0=0.5 * (P + P.T),
        dt=ss.dt,
        names=list(ss.names),
        R=ss.R,
        continuous=ss.continuous,
    )


def _filter_last(z, F, H, Q, R, x0, P0):
    """Filtered mean and covariance after the last of the measurements ``z`` (fast batch filter)."""
    r = batch_filter(z.reshape(-1, 1), F=F, H=H, Q=Q, R=R, x0=x0, P0=P0, store="states")
    return r.x_last, r.P_last


# ---- one scenario, many runs ------------------------------------------------------------------


def _block_means(x, N, m, offset=0):
    return x[offset : offset + m * N].reshape(m, N, *x.shape[1:]).mean(axis=1)


def _heading_error(R_est, R_true):
    """Navigation-frame z component of the attitude error rotation vector (rad)."""
    D = np.einsum("kij,klj->kil", R_true, R_est)  # R_true R_est^T
    w = 0.5 * (D[:, 1, 0] - D[:, 0, 1])
    return np.arcsin(np.clip(w, -1.0, 1.0))


class _Context:
    """What every run of one scenario shares: the scene, the step grid, the truth at the steps."""

    def __init__(self, spec):
        est = spec["estimation"]
        self.spec = spec
        self.scene = simulate_scene(spec)
        sc = self.scene
        self.fs, self.N, self.T = sc.fs, est["average"], est["step"]
        self.h = est["forecast_steps"]
        self.nc = int(round(sc.calibration * self.fs))
        self.nc_blocks = self.nc // self.N
        n_motion = sc.t.size - self.nc
        self.m = (n_motion - 1) // self.N
        if self.m < 1:
            raise InputError(f"{spec['name']}: the motion does not fill one filter step")
        self.idx = self.nc + self.N * (np.arange(self.m) + 1)  # sample at the end of each step
        self.t_end = sc.t[self.idx]
        self.R_true = sc.attitude[self.idx].as_matrix()
        self.valid = sc.reference_valid[self.idx]
        mask = np.zeros(self.m, bool)
        for o in sc.outages:
            mask |= (self.t_end >= o["start"]) & (self.t_end < o["end"])
        self.outage_mask = mask
        self.outages = sc.outages
        self.ref_kind = spec["reference"]["kind"]
        self.duration = sc.t.size / self.fs
        self._twin = None

    def twin(self):
        """Seed-independent parts of the linear twin: true mean attitude over each step, etc."""
        if self._twin is None:
            sc, nc, N, m = self.scene, self.nc, self.N, self.m
            tb = imu_blocks_fast(sc.omega[nc:], np.zeros((sc.t.size - nc, 3)), self.fs, N)
            starts = sc.attitude[nc + N * np.arange(m)].as_matrix()
            Rbar = starts @ tb.mean_partial[:m]
            R_all = sc.attitude[nc : nc + m * N].as_matrix()
            accel_ok = sc.accel_usable[nc : nc + m * N].reshape(m, N).all(axis=1)
            self._twin = {"Rbar": Rbar, "R_all": R_all, "accel_ok": accel_ok}
        return self._twin


def run_scenario(
    scenario: str | os.PathLike[str] | dict[str, Any],
    *,
    estimators: Sequence[str] | None = None,
    runs: int | None = None,
    seed: int | None = None,
) -> ScenarioReport:
    """Simulate a scenario over its runs and compare drift estimators.

    Parameters
    ----------
    scenario : str, os.PathLike or dict
        A scenario ``.toml`` file or the dict :func:`driftkf.scenarios.load_scenario` returns.
    estimators : list of str, optional
        Subset of the scenario's estimators to run (default: the scenario's list).
    runs, seed : int, optional
        Override ``estimation.runs`` and ``seed`` (runs use seeds ``seed .. seed + runs - 1``).

    Returns
    -------
    ScenarioReport

    Raises
    ------
    InputError
        A bad scenario file or an unknown estimator name. An estimator that
        cannot be built for this scenario (a model that does not fit) is
        reported in its row with the reason; it does not stop the others.
    """
    t_start = time.perf_counter()
    spec = load_scenario(scenario) if isinstance(scenario, (str, os.PathLike)) else scenario
    est_cfg = spec["estimation"]
    names = list(est_cfg["estimators"] if estimators is None else estimators)
    bad = [e for e in names if e not in ESTIMATORS]
    if bad:
        raise InputError(f"unknown estimator {bad[0]!r}; use {', '.join(ESTIMATORS)}")
    runs = int(est_cfg.get("runs", 1) if runs is None else runs)
    seed0 = int(spec.get("seed", 0) if seed is None else seed)
    if runs < 1 or seed0 < 0:
        raise InputError(f"runs must be >= 1 and seed >= 0, got runs={runs}, seed={seed0}")
    check_size(spec, spec.get("name", "scenario"), runs=runs)  # --runs too is bounded
    ctx = _Context(spec)
    sums: dict[str, list[dict[str, Any]]] = {name: [] for name in names}
    rows: dict[str, dict[str, Any]] = {name: {"estimator": name, "seconds": 0.0} for name in names}
    notes: list[str] = []
    live: list[Any] = []
    seeds = list(range(seed0, seed0 + runs))
    for r, s in enumerate(seeds):
        live = _run_once(ctx, s, names, sums, rows, notes if r == 0 else [])
    results = []
    for name in names:
        row = rows[name]
        if "error" not in row and len(sums[name]) == runs:
            row.update(pooled(sums[name]))
            row["ok"] = True
        else:
            row["ok"] = False
            row.setdefault("error", "did not run on every seed")
            sums.pop(name, None)
        row["seconds"] = round(row["seconds"], 3)
        results.append(row)
    for row in results:
        if not row["ok"]:
            continue
        name = row["estimator"]
        if "oracle-exact" in sums:
            row["vs_oracle_exact"] = paired_ratio(sums[name], sums["oracle-exact"], "att_rmse_deg")
        if "rw" in sums and any(o for o in ctx.outages):
            row["vs_rw_in_outage"] = paired_ratio(sums[name], sums["rw"], "att_rmse_in_outage_deg")
    calib = ctx.scene.calibration
    outs = [
        {"what": o["what"], "start": o["start"] - calib, "end": o["end"] - calib}
        for o in ctx.outages
    ]
    return ScenarioReport(
        name=spec["name"],
        description=spec.get("description", ""),
        step=est_cfg["step"],
        forecast_steps=est_cfg["forecast_steps"],
        results=results,
        notes=notes,
        outages=outs,
        live_axes=live,
        seconds=round(time.perf_counter() - t_start, 3),
        runs=runs,
        seeds=seeds,
        per_run=sums,
    )


def _run_once(ctx, seed, names, sums, rows, notes):
    """One simulated run: every estimator's per-run sums appended to ``sums[name]``."""
    spec, est_cfg = ctx.spec, ctx.spec["estimation"]
    sim = simulate(spec, seed=seed, scene=ctx.scene)
    fs, N, T, nc, ncb, m = ctx.fs, ctx.N, ctx.T, ctx.nc, ctx.nc_blocks, ctx.m

    cal_gyro = sim.gyro[: ncb * N]
    dead = set(spec["sensor"].get("dead_axes", []))
    live = [a for a in range(3) if a not in dead and (ncb == 0 or np.ptp(cal_gyro[:, a]) > 0)]
    for a in range(3):
        if a not in live:
            notes.append(
                f"gyro axis {'xyz'[a]} is dead (constant output): no drift model, "
                f"its attitude rests on the aiding alone"
            )
    z_cal = _block_means(cal_gyro, N, ncb) if ncb else np.zeros((0, 3))
    # White noise of the gyro from the calibration (differences remove the slow drift).
    white = (
        np.array(
            [
                np.std(np.diff(cal_gyro[:, a])) / math.sqrt(2.0) if a in live else 0.0
                for a in range(3)
            ]
        )
        if ncb
        else sim.white_sigma
    )
    white_var_block = white**2 / N
    noise_density = white / math.sqrt(fs)
    acc_cal = sim.accel[: max(nc, 2)]
    accel_sigma = float(np.mean(np.std(np.diff(acc_cal, axis=0), axis=0) / math.sqrt(2.0)))
    # Tilt noise of a block mean of the accelerometer (the simulation has no vibration floor).
    tilt_sigma = max(accel_sigma / GRAVITY / math.sqrt(N), 1e-6)

    gyro_m = sim.gyro[nc:]
    blocks = imu_blocks_fast(gyro_m, sim.accel[nc:], fs, N, sim.accel_usable[nc:])
    reference = sim.reference_at(ctx.idx).as_matrix()
    drift_true = _block_means(sim.drift_true, N, m, nc)
    R0 = sim.reference_at([nc])[0].as_matrix() if ctx.ref_kind != "none" else ctx.R_true[0]
    det = np.stack([_deterministic(sim, a) for a in range(3)], axis=1)
    known = _block_means(det, N, m, nc)
    host = AttitudeEstimator(
        T,
        gyro_noise_density=noise_density,
        tilt_sigma=tilt_sigma,
        reference_sigma=np.maximum(spec["reference"]["sigma"], 1e-4),
        angle_sigma0=max(float(np.max(spec["reference"]["sigma"])), 1e-3),
    )
    oracle_blocks = None
    for name in names:
        t0 = time.perf_counter()
        row = rows[name]
        if "error" in row:
            continue
        try:
            if name == "oracle-exact":
                run = _exact_oracle_run(ctx, sim, live, det, known, drift_true)
                row.setdefault("models", run.pop("desc"))
                sums[name].append(run["sums"])
                if run["notes"]:
                    row.setdefault("notes", run["notes"])
                    notes.extend(
                        f"oracle-exact: {n}"
                        for n in run["notes"]
                        if f"oracle-exact: {n}" not in notes
                    )
                row["seconds"] += time.perf_counter() - t0
                continue
            run_blocks = blocks
            if name == "none":
                est, desc = host, ["no drift states"] * len(live)
            else:
                mods, desc, axes_used = [], [], []
                for a in live:
                    if name in FITTED:
                        fitted, d = _fit_library_model(name, cal_gyro[:, a], fs, N, est_cfg)
                        ss = fitted.state_space()
                    else:
                        ss, d = _fit_models(
                            name, z_cal[:, a], T, spec["drift"], a, ctx.duration, fs
                        )
                    desc.append(d)
                    if ss is None:
                        continue
                    if abs(ss.dt - T) > 1e-9 * T:
                        raise InputError(
                            f"{name} model step {ss.dt} s differs from the filter step {T} s"
                        )
                    if name != "constant":
                        src = z_cal[:, a]
                        if name == "oracle":
                            src = src - _block_means(det[:, a], N, ncb)
                        ss = _state_space_at_end_of_calibration(ss, src, white_var_block[a])
                    mods.append(ss)
                    axes_used.append(a)
                est = host.with_drift(mods, axes=axes_used) if mods else host
                if name == "oracle" and np.any(det):
                    if oracle_blocks is None:
                        oracle_blocks = imu_blocks_fast(
                            gyro_m - det[nc:], sim.accel[nc:], fs, N, sim.accel_usable[nc:]
                        )
                    run_blocks = oracle_blocks
            R_est, X = _attitude_run(est, run_blocks, R0, reference, ctx.valid)
            sums[name].append(
                _attitude_sums(
                    ctx, est, R_est, X, drift_true, live, known if name == "oracle" else None
                )
            )
            row.setdefault("models", desc)
        except DriftKFError as exc:
            row["error"] = str(exc).splitlines()[0]
        row["seconds"] += time.perf_counter() - t0
    return live


def _attitude_run(est, blocks, R0, reference, valid):
    """``est.run(blocks, R0, reference=..., reference_valid=...)`` compiled: R (m,3,3), x (m,n)."""
    kf = est.kf
    n = kf.dim_x
    cols = np.zeros(n, bool)
    if est.index is not None:
        for j in range(len(est.drift_axes)):
            cols[est.index.drifts[j]] = True
    ci = np.flatnonzero(cols)
    F0 = np.array(kf.F, dtype=np.float64)
    coupling0 = np.ascontiguousarray(F0[:3, ci])
    return attitude_filter(
        F0,
        np.array(kf.Q, dtype=np.float64),
        np.array(kf.H, dtype=np.float64),
        np.array(kf.R, dtype=np.float64),
        np.array(kf.x, dtype=np.float64).reshape(n),
        np.array(kf.P, dtype=np.float64),
        ci.astype(np.int64),
        coupling0,
        blocks.mean_partial,
        blocks.accel_rel,
        blocks.delta,
        blocks.accel_ok,
        reference,
        np.ascontiguousarray(valid),
        np.asarray(R0, dtype=np.float64),
        GRAVITY,
    )


def _readouts(est):
    n = est.kf.dim_x
    out = np.zeros((3, n))
    if est.index is not None:
        for j, ax in enumerate(est.drift_axes):
            out[ax] = est.index.readout(j)
    return out


def _attitude_sums(ctx, est, R_est, X, drift_true, live, known):
    """Per-run sums of the attitude filter's errors (``known``: drift parts given exactly)."""
    h = ctx.h
    known = np.zeros_like(drift_true) if known is None else known
    err = np.degrees(rotation_error(R_est, ctx.R_true))
    drift = X @ _readouts(est).T
    d_err = (drift + known - drift_true)[:, live] * _RAD2DEGH
    fc = est.drift_forecast(X[:-h], h) if X.shape[0] > h else np.zeros((0, 3))
    fc_err = (fc + known[h:] - drift_true[h:])[:, live] * _RAD2DEGH
    heading = np.degrees(np.abs(_heading_error(R_est, ctx.R_true)))
    return run_sums(err, heading, d_err, fc_err, ctx.outage_mask, _outage_ends(ctx, err))


def _outage_ends(ctx, err):
    ends = []
    for o in ctx.outages:
        k = int(np.searchsorted(ctx.t_end, o["end"], side="left")) - 1
        ends.append(float(err[k]) if 0 <= k < err.size else float("nan"))
    return ends


def _exact_oracle_run(ctx, sim, live, det, known, drift_true):
    """The true model in the exact linear filter of this run's linear twin (see :mod:`._exact`)."""
    spec, fs, N, T, nc, ncb, m = ctx.spec, ctx.fs, ctx.N, ctx.T, ctx.nc, ctx.nc_blocks, ctx.m
    if nc != ncb * N:
        raise ModelError(
            f"the exact oracle needs a calibration of whole filter steps ({nc} samples, step {N})"
        )
    sensor = spec["sensor"]
    q_lsb = np.asarray(sensor.get("quantisation", np.zeros(3)), dtype=np.float64) * np.ones(3)
    if np.any(np.isfinite(np.asarray(sensor.get("saturation", np.inf)))):
        notes = [
            "the gyro saturates: outside every linear model, the oracle-exact bound does not hold"
        ]
    else:
        notes = []
    # True white variance of a block mean (quantisation as uniform noise of LSB^2 / 12).
    W = np.where(np.isin(np.arange(3), live), (sim.white_sigma**2 + q_lsb**2 / 12.0) / N, 0.0)
    blocks_A, blocks_Q, blocks_P, xs, hrows, desc = [], [], [], [], [], []
    for a in range(3):
        mod = exact_block_model(spec["drift"], a, fs, N, T, ctx.duration) if a in live else None
        if mod is None:
            desc.append("deterministic only" if a in live else "dead axis")
            hrows.append(None)
            continue
        notes += [n for n in mod.notes if n not in notes]
        z = _block_means(sim.gyro[: ncb * N, a] - det[: ncb * N, a], N, ncb)
        r = batch_filter(
            z.reshape(-1, 1),
            F=mod.A,
            H=mod.h.reshape(1, -1),
            Q=mod.Q,
            R=np.array([[max(W[a], 1e-300)]]),
            x0=mod.x0,
            P0=mod.P0,
            store="states",
        )
        blocks_A.append(mod.A)
        blocks_Q.append(mod.Q)
        blocks_P.append(0.5 * (r.P_last + r.P_last.T))
        xs.append(r.x_last)
        hrows.append(mod.h)
        desc.append(f"true process, exact at the {T:g} s step ({mod.n_states} states)")
    nZ = sum(b.shape[0] for b in blocks_A)
    A = np.zeros((nZ, nZ))
    QZ = np.zeros((nZ, nZ))
    PZ = np.zeros((nZ, nZ))
    HZ = np.zeros((3, nZ))
    o = 0
    j = 0
    for a in range(3):
        if hrows[a] is None:
            continue
        k = blocks_A[j].shape[0]
        A[o : o + k, o : o + k] = blocks_A[j]
        QZ[o : o + k, o : o + k] = blocks_Q[j]
        PZ[o : o + k, o : o + k] = blocks_P[j]
        HZ[a, o : o + k] = hrows[a]
        o += k
        j += 1
    xZ = np.concatenate(xs) if xs else np.zeros(0)

    tw = ctx.twin()
    Rbar = tw["Rbar"]
    # The twin's data from this run's own errors and noises.
    e = _block_means(sim.gyro[nc:] - sim.rate_true[nc:] - det[nc:], N, m)
    ref_sigma = np.maximum(
        np.asarray(spec["reference"]["sigma"], dtype=np.float64) * np.ones(3), 1e-4
    )
    if ctx.ref_kind != "none":
        psi0 = -sim.reference_noise[nc]  # R0 = Exp(nu) R_true: psi = Log(R_true R0^T)
        P_psi0 = np.diag(ref_sigma**2)
    else:
        psi0, P_psi0 = np.zeros(3), np.eye(3) * 1e-12
    psi_true = psi0 - T * np.cumsum(np.einsum("kij,kj->ki", Rbar, e), axis=0)
    acc_noise = sim.accel[nc : nc + m * N] - ctx.scene.specific_force[nc : nc + m * N]
    v = _block_means(np.einsum("kij,kj->ki", tw["R_all"], acc_noise), N, m)[:, :2] / GRAVITY
    nu = sim.reference_noise[ctx.idx]
    z = np.empty((m, 5))
    z[:, 0] = psi_true[:, 1] + v[:, 0]
    z[:, 1] = -psi_true[:, 0] + v[:, 1]
    z[:, 2:] = psi_true + nu
    z_ok = np.concatenate([np.repeat(tw["accel_ok"][:, None], 2, axis=1), ctx.valid], axis=1)
    accel_sigma = np.asarray(sensor.get("accel_noise", 0.02), dtype=np.float64) * np.ones(3)
    tilt_var = float(np.mean(accel_sigma**2)) / (GRAVITY**2 * N)
    Rm = np.diag(np.r_[tilt_var, tilt_var, ref_sigma**2])
    H = np.zeros((5, 3 + nZ))
    H[:, :3] = AttitudeEstimator.H_HOST
    x0 = np.r_[np.zeros(3), xZ]
    P0 = np.zeros((3 + nZ, 3 + nZ))
    P0[:3, :3] = P_psi0
    P0[3:, 3:] = PZ
    X = linear_filter(A, QZ, HZ, W, T, Rbar, H, Rm, x0, P0, z, z_ok)
    err = np.degrees(np.linalg.norm(psi_true - X[:, :3], axis=1))
    heading = np.degrees(np.abs(psi_true[:, 2] - X[:, 2]))
    Z = X[:, 3:]
    drift = Z @ HZ.T
    d_err = (drift + known - drift_true)[:, live] * _RAD2DEGH
    h = ctx.h
    if m > h:
        fc = Z[:-h] @ (HZ @ np.linalg.matrix_power(A, h)).T
        fc_err = (fc + known[h:] - drift_true[h:])[:, live] * _RAD2DEGH
    else:
        fc_err = np.zeros((0, len(live)))
    return {
        "sums": run_sums(err, heading, d_err, fc_err, ctx.outage_mask, _outage_ends(ctx, err)),
        "desc": desc,
        "notes": notes,
    }


def _deterministic(sim, axis):
    """The deterministic drift parts of ``axis`` (known to the oracle), rad/s per sample."""
    out = np.zeros(sim.n)
    for key, part in sim.drift_parts.items():
        if key.split(":")[-1] in _DETERMINISTIC:
            out += part[:, axis]
    return out

"""Run a scenario: simulate, fit on the calibration segment, filter, compare estimators.

Protocol (the same for every estimator, so the comparison is fair):

1. simulate the scenario (:func:`driftkf.simulation.simulate`);
2. per live gyro axis, build the estimator's drift model at the filter step
   ``T`` from the calibration segment (a still recording before the motion):
   fitted models are fitted on it, the random-walk bias is tuned on it, the
   oracle is built from the true process;
3. bring each drift model's state to the end of the calibration segment by
   filtering the calibration block means with it (the gyro measures drift +
   white noise when still), with the fast batch filter :func:`driftkf.kalman.batch_filter`;
4. run :class:`driftkf.attitude.AttitudeEstimator` with those drift states
   (added by :func:`driftkf.augment`) over the motion, from the same initial
   attitude for everyone;
5. compare with the truth: drift-estimate RMSE, attitude-error RMSE, k-step
   drift forecast RMSE, attitude error at the end of each outage; inside and
   outside the outages.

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
from dataclasses import dataclass, field

import numpy as np

from .._errors import DriftKFError, InputError
from ..attitude import AttitudeEstimator, imu_blocks, rotation_error
from ._spec import ESTIMATORS, load_scenario
from ..simulation import GRAVITY, flicker_terms, simulate
from ..statespace import StateSpace, block_diag

__all__ = ["run_scenario", "ScenarioReport", "oracle_state_space", "EKF_DEFAULT_GBIAS_P_NSE",
           "EKF_DT"]

#: ArduPilot EK3_GBIAS_P_NSE and PX4 EKF2_GYR_B_NOISE default, rad/s^2.
EKF_DEFAULT_GBIAS_P_NSE = 1e-3
#: The EKF prediction step both autopilots use (EKF2: 10 ms; EKF3: about 12 ms), s.
EKF_DT = 0.01

_RAD2DEGH = 180.0 / math.pi * 3600.0
_DETERMINISTIC = ("ramp", "temperature", "steps", "constant")


@dataclass
class ScenarioReport:
    """Result of :func:`run_scenario`.

    Attributes
    ----------
    name, description : str
    step : float
        Filter step (s).
    results : list of dict
        One per estimator: ``estimator``, ``ok``, metrics (``drift_rmse_degh``,
        ``att_rmse_deg``, ``att_rmse_in_outage_deg``, ``att_rmse_outside_deg``,
        ``drift_rmse_in_outage_degh``, ``drift_rmse_outside_degh``,
        ``forecast_rmse_degh``, ``outage_end_err_deg``), ``models`` (one-line
        description per axis), ``seconds``; or ``error`` when it could not run.
    notes : list of str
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

    def result(self, estimator):
        for r in self.results:
            if r["estimator"] == estimator:
                return r
        raise KeyError(estimator)

    def to_dict(self):
        return {"name": self.name, "description": self.description, "step_s": self.step,
                "forecast_steps": self.forecast_steps, "live_axes": self.live_axes,
                "outages": self.outages, "runs": self.runs, "results": self.results,
                "notes": self.notes, "seconds": self.seconds}

    def table(self):
        cols = [("estimator", "estimator", "{}"), ("att_rmse_deg", "att RMSE deg", "{:.4f}"),
                ("att_rmse_in_outage_deg", "in outage", "{:.4f}"),
                ("att_rmse_outside_deg", "outside", "{:.4f}"),
                ("drift_rmse_degh", "drift RMSE deg/h", "{:.3f}"),
                ("forecast_rmse_degh", f"{self.forecast_steps}-step fc deg/h", "{:.3f}"),
                ("outage_end_err_deg", "err at outage ends deg", None)]
        lines = [f"scenario {self.name}: {self.description}",
                 f"  {self.runs} run(s), filter step {self.step:g} s, live axes {self.live_axes}, outages "
                 + ", ".join(f"{o['what']} {o['start']:g}-{o['end']:g} s" for o in self.outages)]
        header = " | ".join(c[1] for c in cols)
        lines += ["  " + header]
        for r in self.results:
            if not r.get("ok"):
                lines.append(f"  {r['estimator']} | not run: {r['error']}")
                continue
            cells = []
            for key, _, fmt in cols:
                v = r.get(key)
                if fmt is None:
                    cells.append(", ".join(f"{e:.3f}" for e in v))
                elif isinstance(v, float) and not math.isfinite(v):
                    cells.append("-")
                else:
                    cells.append(fmt.format(v))
            lines.append("  " + " | ".join(cells))
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)


# ---- drift models per estimator ---------------------------------------------------------------

def _gm_ss(sigma, tau, T):
    phi = math.exp(-T / tau)
    return StateSpace(F=[[phi]], Q=[[sigma ** 2 * (1.0 - phi * phi)]], H=[1.0], x0=[0.0],
                      P0=[[sigma ** 2]], dt=T, names=["gm"],
                      continuous=([[-1.0 / tau]], [[2.0 * sigma ** 2 / tau]]))


def _rw_ss(q, T, x0=0.0, p0=0.0, name="rw"):
    return StateSpace(F=[[1.0]], Q=[[q * T]], H=[1.0], x0=[x0], P0=[[max(p0, q * T)]], dt=T,
                      names=[name], continuous=([[0.0]], [[q]]))


def oracle_state_space(components, axis, T):
    """State space at step ``T`` of the stochastic part of the true drift of ``axis``.

    Deterministic parts (ramp, temperature, steps, constant) are not in it:
    the oracle is given them exactly (they are removed from its gyro input).

    Raises
    ------
    InputError
        An ARIMA component whose step is not ``T``.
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
                parts += [_gm_ss(float(s), float(t), T) for s, t in zip(sig, taus)]
        elif kind == "arima":
            if abs(c["step"] - T) > 1e-9 * T:
                raise InputError(f"the oracle needs the ARIMA drift at the filter step: arima.step = "
                                 f"{c['step']} s, estimation.step = {T} s")
            from ..models import arima_state_space
            sig = float(c["sigma"][axis])
            # Intercept c of phi(B)(1-B)^d x = c + a: mean of the differences is c / phi(1).
            mean = float(c.get("intercept", 0.0)) / (1.0 - sum(c["ar"])) if c["ar"] else float(c.get("intercept", 0.0))
            parts.append(arima_state_space(c["ar"], c["ma"], int(c["d"]), mean, sig * sig, T,
                                           variance_scale=max(sig * sig, 1e-30)))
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


def _fit_models(name, z_cal, T, components, axis):
    """Drift StateSpace (at step T) of estimator ``name`` for one axis, and a one-line description."""
    if name == "constant":
        mean = float(z_cal.mean())
        return StateSpace(F=[[1.0]], Q=[[0.0]], H=[1.0], x0=[mean], P0=[[0.0]], dt=T,
                          names=["bias"]), f"constant {mean * _RAD2DEGH:.3g} deg/h"
    if name == "rw":
        q = _rw_q_from_calibration(z_cal, T)
        p_equiv = math.sqrt(q / EKF_DT)
        return (_rw_ss(q, T, float(z_cal.mean()), float(np.var(z_cal))),
                f"random walk q={q:.3g} (rad/s)^2/s (EK3_GBIAS_P_NSE equiv. {p_equiv:.3g} rad/s^2)")
    if name == "rw-default":
        q = EKF_DEFAULT_GBIAS_P_NSE ** 2 * EKF_DT
        return (_rw_ss(q, T, float(z_cal.mean()), float(np.var(z_cal))),
                f"random walk, autopilot default p={EKF_DEFAULT_GBIAS_P_NSE:g} rad/s^2 at {EKF_DT} s")
    if name == "oracle":
        ss = oracle_state_space(components, axis, T)
        return ss, "true process" + ("" if ss is not None else " (deterministic only)")
    raise AssertionError(name)


def _fit_library_model(name, y_cal, fs, N, est):
    """A fitted driftkf DriftModel for ``name`` (arima, wavelet-ar, noise)."""
    from .. import models
    if name == "arima":
        m = models.ARIMADrift(order=est["arima_order"], max_ar=est["arima_max_ar"], average=N)
        m.fit(y_cal, fs)
        p, d, q = m.order_
        return m, f"ARIMA({p},{d},{q})"
    if name == "wavelet-ar":
        cls = getattr(models, "WaveletARDrift", None)
        if cls is None:
            raise InputError("WaveletARDrift is not available in this driftkf build")
        m = cls(wavelet=est["wavelet"], level=est["wavelet_level"], ar_order=est["wavelet_ar_order"],
                protocol="causal", average=N)
        m.fit(y_cal, fs)
        return m, f"wavelet-AR {est['wavelet']} L{est['wavelet_level']} AR({est['wavelet_ar_order']}) causal"
    if name == "noise":
        return _fit_noise_model(y_cal, fs, N, est["noise_model"])
    raise AssertionError(name)


#: Scenario ``noise_model`` names -> NoiseSum components (white noise is the gyro's ARW).
NOISE_MODELS = {"gm1": "wn+gm", "gm2": "wn+2*gm", "gm3": "wn+3*gm", "rw": "wn+rw",
                "gm1+rw": "wn+gm+rw"}


def _fit_noise_model(y_cal, fs, N, kind):
    """A sum of noise terms fitted by GMWM on the block means (driftkf's noise models)."""
    from .. import models
    cls = getattr(models, "NoiseSum", None)
    if cls is None:
        raise InputError("the noise models (NoiseSum / GMWM) are not available in this driftkf build")
    m = cls(components=NOISE_MODELS[kind], average=N)
    m.fit(y_cal, fs)
    return m, f"GMWM {NOISE_MODELS[kind]}"


def _state_space_at_end_of_calibration(ss, z_cal, white_var):
    """The model's state after filtering the calibration block means (still: gyro = drift + white)."""
    # A model with its own white part says how noisy the block means are; else the gyro's ARW.
    r_meas = ss.R if ss.R > 0 else white_var
    x, P = _filter_last(z_cal, ss.F, ss.H.reshape(1, -1), ss.Q, np.array([[r_meas]]),
                        ss.x0, ss.P0)
    return StateSpace(F=ss.F, Q=ss.Q, H=ss.H, x0=x, P0=0.5 * (P + P.T),
                      dt=ss.dt, names=list(ss.names), R=ss.R, continuous=ss.continuous)


def _filter_last(z, F, H, Q, R, x0, P0):
    """Filtered mean and covariance after the last of the measurements ``z`` (fast batch filter)."""
    from ..kalman import batch_filter
    r = batch_filter(z.reshape(-1, 1), F=F, H=H, Q=Q, R=R, x0=x0, P0=P0, store="states")
    return r.x_last, r.P_last


# ---- metrics ----------------------------------------------------------------------------------

def _rms(a, mask=None):
    a = np.asarray(a, dtype=np.float64)
    if mask is not None:
        a = a[mask]
    return float(np.sqrt(np.mean(a ** 2))) if a.size else float("nan")


def _raw_errors(res, est, t_end, R_true, drift_true, outage_mask, outages, live, h, known=None):
    """Per-step errors of one run (pooled over runs by :func:`_metrics`).

    ``known`` (m, 3): drift parts given to the estimator exactly (the oracle's deterministic
    parts), added to its drift estimate and forecast.
    """
    known = np.zeros_like(drift_true) if known is None else known
    err = np.degrees(rotation_error(res.R, R_true))
    d_err = (res.drift + known - drift_true)[:, live] * _RAD2DEGH
    fc = est.drift_forecast(res.x[:-h], h) if res.x.shape[0] > h else np.zeros((0, 3))
    fc_err = (fc + known[h:] - drift_true[h:])[:, live] * _RAD2DEGH
    ends = []
    for o in outages:
        k = int(np.searchsorted(t_end, o["end"], side="left")) - 1
        ends.append(float(err[k]) if 0 <= k < err.size else float("nan"))
    heading = np.degrees(np.abs(_heading_error(res.R, R_true)))
    return {"err": err, "d_err": d_err, "fc_err": fc_err, "mask": outage_mask, "ends": ends,
            "heading": heading}


def _metrics(raws):
    """Metrics pooled over the runs of one estimator (RMS over every step of every run)."""
    cat = {k: np.concatenate([r[k] for r in raws]) for k in ("err", "d_err", "fc_err", "mask", "heading")}
    err, d_err, mask = cat["err"], cat["d_err"], cat["mask"]
    ends = np.array([r["ends"] for r in raws])          # (runs, outages)
    return {
        "att_rmse_deg": _rms(err), "att_max_deg": float(err.max()),
        "att_rmse_in_outage_deg": _rms(err, mask),
        "att_rmse_outside_deg": _rms(err, ~mask),
        "heading_rmse_deg": _rms(cat["heading"]),
        "drift_rmse_degh": _rms(d_err),
        "drift_rmse_in_outage_degh": _rms(d_err, mask),
        "drift_rmse_outside_degh": _rms(d_err, ~mask),
        "forecast_rmse_degh": _rms(cat["fc_err"]),
        # RMS over runs of the error at the end of each outage.
        "outage_end_err_deg": [float(v) for v in np.sqrt(np.mean(ends ** 2, axis=0))],
    }


def _heading_error(R_est, R_true):
    """Navigation-frame z component of the attitude error rotation vector (rad)."""
    D = np.einsum("kij,klj->kil", R_true, R_est)   # R_true R_est^T
    w = 0.5 * (D[:, 1, 0] - D[:, 0, 1])
    return np.arcsin(np.clip(w, -1.0, 1.0))


# ---- the runner -------------------------------------------------------------------------------

def _block_means(x, N, m, offset=0):
    return x[offset: offset + m * N].reshape(m, N, *x.shape[1:]).mean(axis=1)


def run_scenario(scenario, *, estimators=None):
    """Simulate a scenario and compare drift estimators inside one attitude filter.

    Parameters
    ----------
    scenario : str, os.PathLike or dict
        A scenario ``.toml`` file or the dict :func:`driftkf.scenarios.load_scenario` returns.
    estimators : list of str, optional
        Subset of the scenario's estimators to run (default: the scenario's list).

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
    runs = est_cfg.get("runs", 1)
    raws = {name: [] for name in names}
    rows = {name: {"estimator": name, "seconds": 0.0} for name in names}
    notes = []
    for r in range(runs):
        sim, live = _run_once({**spec, "seed": spec["seed"] + r}, names, raws, rows,
                              notes if r == 0 else [])
    results = []
    for name in names:
        row = rows[name]
        if raws[name] and "error" not in row:
            row.update(_metrics(raws[name]))
            row["ok"] = True
        else:
            row["ok"] = False
        row["seconds"] = round(row["seconds"], 3)
        results.append(row)
    outs = [{"what": o["what"], "start": o["start"] - sim.calibration[1],
             "end": o["end"] - sim.calibration[1]} for o in sim.outages]
    return ScenarioReport(name=spec["name"], description=spec.get("description", ""),
                          step=est_cfg["step"], forecast_steps=est_cfg["forecast_steps"],
                          results=results, notes=notes, outages=outs, live_axes=live,
                          seconds=round(time.perf_counter() - t_start, 3), runs=runs)


def _run_once(spec, names, raws, rows, notes):
    """One simulated run: every estimator's raw errors appended to ``raws[name]``."""
    est_cfg = spec["estimation"]
    sim = simulate(spec)
    fs, N, T = sim.fs, est_cfg["average"], est_cfg["step"]
    h = est_cfg["forecast_steps"]

    nc = int(round(sim.calibration[1] * fs))
    nc_blocks = nc // N
    cal_gyro = sim.gyro[: nc_blocks * N]
    dead = set(spec["sensor"].get("dead_axes", []))
    live = [a for a in range(3) if a not in dead and (nc_blocks == 0 or np.ptp(cal_gyro[:, a]) > 0)]
    for a in range(3):
        if a not in live:
            notes.append(f"gyro axis {'xyz'[a]} is dead (constant output): no drift model, "
                         f"its attitude rests on the aiding alone")
    z_cal = _block_means(cal_gyro, N, nc_blocks) if nc_blocks else np.zeros((0, 3))
    # White noise of the gyro from the calibration (differences remove the slow drift).
    white = np.array([np.std(np.diff(cal_gyro[:, a])) / math.sqrt(2.0) if a in live else 0.0
                      for a in range(3)]) if nc_blocks else sim.white_sigma
    white_var_block = white ** 2 / N
    noise_density = white / math.sqrt(fs)
    acc_cal = sim.accel[: max(nc, 2)]
    accel_sigma = float(np.mean(np.std(np.diff(acc_cal, axis=0), axis=0) / math.sqrt(2.0)))
    # Tilt noise of a block mean of the accelerometer (the simulation has no vibration floor).
    tilt_sigma = max(accel_sigma / GRAVITY / math.sqrt(N), 1e-6)

    # The motion segment, grouped in filter steps.
    gyro_m = sim.gyro[nc:]
    blocks = imu_blocks(gyro_m, sim.accel[nc:], fs, N, sim.accel_usable[nc:])
    idx = blocks.end_index + nc
    m = idx.size
    t_end = sim.t[idx]
    R_true = sim.attitude_true[idx].as_matrix()
    reference = sim.reference[idx].as_matrix()
    valid = sim.reference_valid[idx]
    drift_true = _block_means(sim.drift_true, N, m, nc)
    outage_mask = sim.outage_mask(t_end)
    R0 = sim.reference[nc].as_matrix() if sim.spec["reference"]["kind"] != "none" else R_true[0]
    # Initial alignment on the ground: tilt from the reference sample, which carries its own noise.
    host = AttitudeEstimator(T, gyro_noise_density=noise_density, tilt_sigma=tilt_sigma,
                             reference_sigma=np.maximum(spec["reference"]["sigma"], 1e-4),
                             angle_sigma0=max(float(np.max(spec["reference"]["sigma"])), 1e-3))

    oracle_blocks = None
    for name in names:
        t0 = time.perf_counter()
        row = rows[name]
        if "error" in row:
            continue
        try:
            if name == "none":
                est, desc = host, ["no drift states"] * len(live)
                run_blocks = blocks
            else:
                models, desc = [], []
                axes_used = []
                for a in live:
                    if name in ("arima", "wavelet-ar", "noise"):
                        fitted, d = _fit_library_model(name, cal_gyro[:, a], fs, N, est_cfg)
                        ss = fitted.state_space()
                    else:
                        ss, d = _fit_models(name, z_cal[:, a], T, spec["drift"], a)
                    desc.append(d)
                    if ss is None:
                        continue
                    if abs(ss.dt - T) > 1e-9 * T:
                        raise InputError(f"{name} model step {ss.dt} s differs from the filter step {T} s")
                    if name not in ("constant",):
                        src = z_cal[:, a]
                        if name == "oracle":
                            src = src - _block_means(_deterministic(sim, a), N, nc_blocks)
                        ss = _state_space_at_end_of_calibration(ss, src, white_var_block[a])
                    models.append(ss)
                    axes_used.append(a)
                est = host.with_drift(models, axes=axes_used) if models else host
                run_blocks = blocks
                if name == "oracle":
                    if oracle_blocks is None:
                        det = np.stack([_deterministic(sim, a) for a in range(3)], axis=1)[nc:]
                        oracle_blocks = imu_blocks(gyro_m - det, sim.accel[nc:], fs, N,
                                                   sim.accel_usable[nc:])
                    run_blocks = oracle_blocks
            res = est.run(run_blocks, R0, reference=reference, reference_valid=valid)
            known = None
            if name == "oracle":
                det = np.stack([_deterministic(sim, a) for a in range(3)], axis=1)
                known = _block_means(det, N, m, nc)
            raws[name].append(_raw_errors(res, est, t_end, R_true, drift_true, outage_mask,
                                          sim.outages, live, h, known))
            row.setdefault("models", desc)
        except DriftKFError as exc:
            row["error"] = str(exc).splitlines()[0]
        row["seconds"] += time.perf_counter() - t0
    return sim, live


def _deterministic(sim, axis):
    """The deterministic drift parts of ``axis`` (known to the oracle), rad/s per sample."""
    out = np.zeros(sim.n)
    for key, part in sim.drift_parts.items():
        if key.split(":")[-1] in _DETERMINISTIC:
            out += part[:, axis]
    return out

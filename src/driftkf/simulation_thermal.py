"""Simulated DataFlash logs with a known thermal gyro curve (``IMU.T`` logged).

Two scenarios, both with two IMUs whose gyro bias is ``c_k(T) + s(t)``
(``c_k`` a cubic in ``T - 35`` with the coefficients :data:`TRUE_COEF`, ``s``
a Gauss-Markov + random-walk drift) plus white rate noise:

``"warmup"``
    ArduPilot's temperature-calibration procedure: the board comes out of a
    freezer and warms to room (plus self-heating) for 20 minutes on a still
    bench, ``T(t) = T_end + (T_start - T_end) exp(-t / tau)`` from about
    -15 to 40 degC.
``"flight"``
    A warming flight: 180 s still after power-on while the board warms, a
    flight of turns and hovers, 120 s still after landing; the temperature
    keeps rising through the flight (about 20 -> 39 degC).

The truth (temperatures, thermal drift and total drift at 10 Hz, and the
curve coefficients) comes back from :func:`write_thermal_log` so tests know
the curve they should find.
"""

from __future__ import annotations

import numpy as np

from . import simulation as sim
from .logio import write_dataflash

__all__ = ["write_thermal_log", "TRUE_COEF", "true_curve", "SCENARIOS"]

SCENARIOS = ("warmup", "flight")

#: Ascending coefficients (rad/s/degC^k, in powers of T - 35) of each IMU's x, y, z curve.
TRUE_COEF = np.array([1.0, 5.0, 5.0, 5.0])[None, None, :] * np.array(
    [
        [
            [2.0e-3, 6.0e-5, 1.2e-6, 2.0e-8],
            [-1.0e-3, -4.0e-5, 5.0e-7, -1.5e-8],
            [5.0e-4, 8.0e-5, -8.0e-7, 1.0e-8],
        ],
        [
            [-1.5e-3, -5.0e-5, 9.0e-7, -1.0e-8],
            [8.0e-4, 7.0e-5, -6.0e-7, 2.0e-8],
            [1.0e-3, -3.0e-5, 1.1e-6, 1.5e-8],
        ],
    ]
)
_T_REF = 35.0


def true_curve(imu, temperature):
    """The true thermal drift (n, 3) in rad/s of IMU ``imu`` at ``temperature`` (degC)."""
    dT = np.asarray(temperature, dtype=np.float64).reshape(-1) - _T_REF
    return np.vander(dT, 4, increasing=True) @ TRUE_COEF[int(imu)].T


def _temperature(kind, t, imu, rng):
    if kind == "warmup":
        T = sim.temperature_profile(
            t, start=-15.0 + 1.5 * imu, end=45.0 - 2.0 * imu, tau=500.0 - 40.0 * imu
        )
    else:
        T = sim.temperature_profile(t, start=20.0 + imu, end=40.0 - 1.5 * imu, tau=300.0)
    # sensor read-out noise of the temperature (the log stores float32 degC)
    return T + 0.02 * rng.standard_normal(t.size)


def _spec(kind, seed, fs):
    base = {
        "seed": seed,
        "sensor": {
            "fs": fs,
            "noise_density": sim.noise_density(0.01, "deg/s/sqrt(Hz)"),
            "accel_noise": 0.03,
        },
        "drift": [
            {"kind": "gauss_markov", "sigma": sim.bias_instability(20.0, "deg/h"), "tau": 100.0},
            {"kind": "random_walk", "K": sim.rate_random_walk(20.0, "deg/h/sqrt(h)")},
        ],
        "reference": {"kind": "heading", "sigma": np.radians(0.5)},
        "outage": [],
    }
    if kind == "warmup":
        base.update({"duration": 1200.0, "motion": {"kind": "still"}})
    else:
        base.update(
            {
                "duration": 720.0,
                "calibration": {"duration": 180.0},
                "motion": {"kind": "flight", "start": 0.0, "turns": 8, "hover": 20.0},
            }
        )
    return base


def _tcal_params(tcal):
    """PARM entries of enabled INS_TCAL curves ``{instance: {tmin, tmax, cal_temp, gyr}}``."""
    params = {"INS_TCAL1_ENABLE": 0.0, "INS_TCAL2_ENABLE": 0.0}
    for k, c in (tcal or {}).items():
        pre = f"INS_TCAL{k + 1}_"
        params[pre + "ENABLE"] = 1.0
        params[pre + "TMIN"] = float(c["tmin"])
        params[pre + "TMAX"] = float(c["tmax"])
        params[f"INS_GYR{k + 1}_CALTEMP"] = float(c["cal_temp"])
        for p in (1, 2, 3):
            for j, ax in enumerate("XYZ"):
                params[f"{pre}GYR{p}_{ax}"] = float(c["gyr"][p - 1][j]) * 1e6
    return params


def _firmware_tcal(c, T):
    """What ArduPilot subtracts with an enabled INS_TCAL curve: ``p(T_c - 35) - p(CAL_c - 35)``
    (AP_InertialSensor_tempcal, both temperatures clipped to TMIN..TMAX)."""
    g = np.asarray(c["gyr"], dtype=np.float64)

    def poly(x):
        d = np.clip(np.atleast_1d(x), c["tmin"], c["tmax"]) - _T_REF
        return np.column_stack([d, d**2, d**3]) @ g

    return poly(T) - poly(c["cal_temp"])


def write_thermal_log(path, kind="warmup", *, seed=0, fs=50.0, force=False, tcal=None):
    """Write a two-IMU DataFlash log with a known thermal curve; return its truth.

    Parameters
    ----------
    path : str or os.PathLike
        Output ``.bin`` (refused if it exists unless ``force``).
    kind : {"warmup", "flight"}
    seed : int
        Seed of the noise, the stochastic drift and the motion (the curves are fixed).
    fs : float
        IMU rate in Hz.
    force : bool
    tcal : dict, optional
        ``{instance: {"tmin", "tmax", "cal_temp" (degC), "gyr" (3 orders, 3 axes) rad/s/degC^k}}``:
        INS_TCAL curves enabled on board. The logged gyro of those IMUs has the firmware's
        correction removed, and the PARM messages carry ``INS_TCALn_*`` (scaled by 1e6) and
        ``INS_GYRn_CALTEMP``; the truth stays the sensor's own curve.

    Returns
    -------
    dict
        ``t`` (m,) s at 10 Hz since boot, ``temperature`` (2, m) degC,
        ``thermal`` (2, m, 3) and ``drift`` (2, m, 3) rad/s (thermal + stochastic),
        ``coef`` (2, 3, 4) ascending in ``T - 35``, ``t_ref``, ``still``
        [(t0, t1)] still segments in log time, ``fs``, ``bytes``.
    """
    if kind not in SCENARIOS:
        raise ValueError(f"kind must be one of {SCENARIOS}, got {kind!r}")
    imus, truth_T, truth_c, truth_d, att, still = [], [], [], [], None, []
    step = max(int(round(fs / 10)), 1)
    for k in (0, 1):
        r = sim.simulate(
            _spec(kind, 1000 * int(seed) + 17 * k + (0 if kind == "warmup" else 7), fs)
        )
        rng = np.random.default_rng([int(seed), k, 12])
        t_log = r.t + 3.0  # log time since boot
        T = _temperature(kind, r.t, k, rng)
        c = true_curve(k, T)
        gyro = r.gyro + c
        if tcal and k in tcal:
            gyro = gyro - _firmware_tcal(tcal[k], T)
        imus.append({"t": t_log, "gyro": gyro, "accel": r.accel, "temperature": T, "rate_hz": fs})
        truth_T.append(T[::step])
        truth_c.append(c[::step])
        truth_d.append((r.drift_true + c)[::step])
        if att is None:
            eul = np.degrees(r.attitude_true[::step].as_euler("ZYX"))
            att = {"t": t_log[::step], "roll": eul[:, 2], "pitch": eul[:, 1], "yaw": eul[:, 0]}
            still = [
                (a + 3.0, b + 3.0) for a, b, lab in r.segments if lab in ("still", "calibration")
            ]
            if kind == "warmup":
                still = [(float(t_log[0]), float(t_log[-1]))]
    size = write_dataflash(
        path,
        imus,
        attitude=att,
        force=force,
        params=_tcal_params(tcal),
    )
    return {
        "t": att["t"],
        "temperature": np.array(truth_T),
        "thermal": np.array(truth_c),
        "drift": np.array(truth_d),
        "coef": TRUE_COEF.copy(),
        "t_ref": _T_REF,
        "still": still,
        "fs": fs,
        "bytes": size,
    }

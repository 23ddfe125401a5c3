"""Gyro noise parameters in the conventions of Kalibr, ArduPilot EKF3 and PX4 EKF2.

Every convention needs the same two numbers, in different disguises:

- ``N``, the white rate noise density (angle random walk), rad/s/sqrt(Hz)
  (= rad/sqrt(s)): white noise of variance ``sigma^2`` per sample at step
  ``dt`` has ``N = sigma sqrt(dt)``;
- ``K``, the rate random walk density of the bias, rad/s^2/sqrt(Hz)
  (= rad/s/sqrt(s)): a random walk with increment variance ``gamma^2`` per
  step ``dt`` has ``K = gamma / sqrt(dt)``.

Conventions (see ``docs/noise_models.md`` for the sources):

=================  ===================================  =======================
Kalibr imu.yaml    gyroscope_noise_density = N          rad/s/sqrt(Hz)
                   gyroscope_random_walk = K            rad/s^2/sqrt(Hz)
                   (discrete: sigma_gd = N / sqrt(dt_imu), sigma_bgd = K sqrt(dt_imu))
ArduPilot EKF3     EK3_GYRO_P_NSE = N / sqrt(dt_ekf)    rad/s
                   EK3_GBIAS_P_NSE = K / sqrt(dt_ekf)   rad/s^2
                   (EKF3 adds (dt GYRO_P_NSE)^2 to the delta-angle variance and
                   (dt^2 GBIAS_P_NSE)^2 to the delta-angle-bias variance per
                   prediction step dt_ekf = 0.012 s, EKF_TARGET_DT)
PX4 EKF2           EKF2_GYR_NOISE = N / sqrt(dt_ekf)    rad/s
                   EKF2_GYR_B_NOISE = K / sqrt(dt_ekf)  rad/s^2
                   (EKF2 adds (dt GYR_NOISE)^2 to the delta-angle variance and
                   (dt GYR_B_NOISE)^2 to the gyro-bias variance per step
                   dt_ekf = 0.010 s, FILTER_UPDATE_PERIOD)
=================  ===================================  =======================

Which model terms give N and K (:func:`noise_densities`): white noise adds to
N^2; a random walk to K^2; a Gauss-Markov term (bias instability) has no
exact place in a white + random-walk model, so it is split by its correlation
time: tau <= ``gm_split_s`` counts as white noise with its low-frequency
density, N^2 += sigma^2 dt / (1 - phi)^2 (= 2 sigma_b^2 tau when tau >> dt);
longer ones count as a random walk with its driving density,
K^2 += sigma^2 / dt (= 2 sigma_b^2 / tau). Rate ramps, quantisation noise and
the constant bias have no density and are left out, each with a note. ARIMA
and wavelet-AR models are refused: their polynomials do not separate into a
white density and a random-walk density.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from ._checks import nonnegative, positive
from ._errors import InputError, ModelError
from ._yaml import yaml_float as _yaml_float
from ._yaml import yaml_string as _yaml_string
from .imu_allan import COMBINE, TERM_DESCRIPTIONS, TERM_UNITS
from .models._guards import DROPPED_VARIANCE, is_drift_free

if TYPE_CHECKING:
    from .models import DriftModel
    from .models._modelset import ModelSet


__all__ = [
    "GyroNoiseDensities",
    "noise_densities",
    "to_kalibr",
    "from_kalibr",
    "to_ardupilot",
    "from_ardupilot",
    "to_px4",
    "from_px4",
    "export_model",
    "export_model_set",
    "render_densities",
    "parse_export",
    "EXPORT_FORMATS",
    "ARDUPILOT_EKF3_DT",
    "PX4_EKF2_DT",
    "DEFAULT_GM_SPLIT_S",
]

EXPORT_FORMATS = ("kalibr", "ardupilot", "px4", "json")
#: EKF3 prediction step (AP_NavEKF3_core.h: EKF_TARGET_DT = 0.012 s; slower loops use 1/loop rate).
ARDUPILOT_EKF3_DT = 0.012
#: EKF2 prediction step (FILTER_UPDATE_PERIOD = 10 ms).
PX4_EKF2_DT = 0.010
#: Gauss-Markov terms with a correlation time up to this many seconds count as white noise.
DEFAULT_GM_SPLIT_S = 10.0


_NOISE_KINDS = (
    "white-noise",
    "random-walk",
    "gauss-markov",
    "rate-ramp",
    "quantization-noise",
    "noise-sum",
)


@dataclass(frozen=True)
class GyroNoiseDensities:
    """White-noise density N (rad/s/sqrt(Hz)) and random-walk density K (rad/s^2/sqrt(Hz)).

    ``fs`` is the sample rate of the data the model was fitted on (Hz);
    ``notes`` say what each model term contributed.
    """

    N: float
    K: float
    fs: float | None = None
    notes: list = field(default_factory=list)


def _terms_of(model):
    if model.kind == "noise-sum":
        return list(model.terms_)
    return [model]


def noise_densities(model: DriftModel, *, gm_split_s: float = 10.0) -> GyroNoiseDensities:
    """N and K of a fitted noise model (any noise term or :class:`NoiseSum`).

    Parameters
    ----------
    model : DriftModel
        A fitted ``white-noise``, ``random-walk``, ``gauss-markov``,
        ``rate-ramp``, ``quantization-noise`` or ``noise-sum`` model.
    gm_split_s : float
        Gauss-Markov terms with tau <= this (s) count as white noise
        (N^2 += sigma^2 dt / (1 - phi)^2), longer ones as random walk
        (K^2 += sigma^2 / dt).

    Raises
    ------
    ModelError
        Not a noise model (ARIMA, wavelet-AR ...), or not fitted.
    """
    kind = getattr(model, "kind", None)
    if kind not in _NOISE_KINDS:
        raise ModelError(
            f"cannot export a {kind!r} model: the Kalibr/ArduPilot/PX4 conventions need a white "
            "noise density and a random-walk density, which only the noise models "
            f"({', '.join(_NOISE_KINDS)}) define; fit one with `driftkf fit INPUT --method gmwm`"
        )
    model._check_fitted()
    gm_split_s = positive("gm_split_s", gm_split_s)
    N2 = K2 = 0.0
    notes = []
    for t in _terms_of(model):
        dt = t.dt_
        var = {
            "white-noise": "sigma2_",
            "random-walk": "gamma2_",
            "gauss-markov": "sigma2_",
            "quantization-noise": "q2_",
        }.get(t.kind)
        if var is not None and getattr(t, var) <= DROPPED_VARIANCE:
            notes.append(f"{t.kind}: variance 0 in the fit (dropped by GMWM); contributes nothing")
            continue
        if t.kind == "white-noise":
            N2 += t.sigma2_ * dt
            notes.append(f"white-noise: N^2 += sigma^2 dt = {t.sigma2_ * dt:.6g}")
        elif t.kind == "random-walk":
            K2 += t.gamma2_ / dt
            notes.append(f"random-walk: K^2 += gamma^2 / dt = {t.gamma2_ / dt:.6g}")
        elif t.kind == "gauss-markov":
            tau, phi, s2 = t.tau_, t.phi_, t.sigma2_
            if tau <= gm_split_s:
                # low-frequency density of the discrete AR(1): sigma^2 dt / (1 - phi)^2
                # (-> 2 sigma_b^2 tau for tau >> dt, -> sigma^2 dt for tau << dt)
                add = s2 * dt / (1.0 - phi) ** 2
                N2 += add
                notes.append(
                    f"gauss-markov tau = {tau:.4g} s <= {gm_split_s:g} s: counted as "
                    f"white noise, N^2 += sigma^2 dt / (1 - phi)^2 = {add:.6g}"
                )
            else:
                # its driving noise: sigma^2 / dt (-> 2 sigma_b^2 / tau)
                add = s2 / dt
                K2 += add
                notes.append(
                    f"gauss-markov tau = {tau:.4g} s > {gm_split_s:g} s: counted as "
                    f"random walk, K^2 += sigma^2 / dt = {add:.6g}"
                )
        elif t.kind == "rate-ramp":
            notes.append(
                f"rate-ramp R = {t.slope_:.6g} rad/s^2: deterministic, no noise density; left out"
            )
        elif t.kind == "quantization-noise":
            notes.append(
                f"quantization-noise Q = {math.sqrt(t.q2_) * dt:.6g} rad: white angle "
                "noise has no rate density in this model; left out"
            )
    if getattr(model, "_fits_bias", lambda: False)():
        notes.append(
            # a noise model with a bias term (kind checked above) has mean_
            f"constant bias {model.mean_:.6g} rad/s: estimated by the filter, not exported"  # type: ignore[attr-defined]
        )
    return GyroNoiseDensities(math.sqrt(N2), math.sqrt(K2), getattr(model, "fs_in_", None), notes)


# ----------------------------------------------------------------------------------------------
# the three conventions, both ways
# ----------------------------------------------------------------------------------------------
def to_kalibr(N: float, K: float, *, update_rate: float | None = None) -> dict[str, Any]:
    """Kalibr gyroscope entries (continuous densities) and, given the IMU rate, discrete sigmas."""
    N, K = nonnegative("N", N), nonnegative("K", K)
    d = {"gyroscope_noise_density": N, "gyroscope_random_walk": K}
    if update_rate is not None:
        rate = positive("update_rate", update_rate)
        d["update_rate"] = rate
        d["discrete"] = {"sigma_gd": N * math.sqrt(rate), "sigma_bgd": K / math.sqrt(rate)}
    return d


def from_kalibr(d: dict[str, Any]) -> tuple[float, float]:
    """(N, K) from Kalibr's ``gyroscope_noise_density`` and ``gyroscope_random_walk``."""
    try:
        return (
            nonnegative("gyroscope_noise_density", d["gyroscope_noise_density"]),
            nonnegative("gyroscope_random_walk", d["gyroscope_random_walk"]),
        )
    except KeyError as exc:
        raise InputError(f"Kalibr parameters lack {exc.args[0]}") from None


def to_ardupilot(N: float, K: float, *, ekf_dt: float = 0.012) -> dict[str, float]:
    """EK3_GYRO_P_NSE = N / sqrt(dt) (rad/s) and EK3_GBIAS_P_NSE = K / sqrt(dt) (rad/s^2)."""
    N, K, dt = nonnegative("N", N), nonnegative("K", K), positive("ekf_dt", ekf_dt)
    return {"EK3_GYRO_P_NSE": N / math.sqrt(dt), "EK3_GBIAS_P_NSE": K / math.sqrt(dt)}


def from_ardupilot(d: dict[str, Any], *, ekf_dt: float = 0.012) -> tuple[float, float]:
    """(N, K) from EK3_GYRO_P_NSE and EK3_GBIAS_P_NSE at EKF step ``ekf_dt``."""
    dt = positive("ekf_dt", ekf_dt)
    try:
        return (
            nonnegative("EK3_GYRO_P_NSE", d["EK3_GYRO_P_NSE"]) * math.sqrt(dt),
            nonnegative("EK3_GBIAS_P_NSE", d["EK3_GBIAS_P_NSE"]) * math.sqrt(dt),
        )
    except KeyError as exc:
        raise InputError(f"ArduPilot parameters lack {exc.args[0]}") from None


def to_px4(N: float, K: float, *, ekf_dt: float = 0.01) -> dict[str, float]:
    """EKF2_GYR_NOISE = N / sqrt(dt) (rad/s) and EKF2_GYR_B_NOISE = K / sqrt(dt) (rad/s^2)."""
    N, K, dt = nonnegative("N", N), nonnegative("K", K), positive("ekf_dt", ekf_dt)
    return {"EKF2_GYR_NOISE": N / math.sqrt(dt), "EKF2_GYR_B_NOISE": K / math.sqrt(dt)}


def from_px4(d: dict[str, Any], *, ekf_dt: float = 0.01) -> tuple[float, float]:
    """(N, K) from EKF2_GYR_NOISE and EKF2_GYR_B_NOISE at EKF step ``ekf_dt``."""
    dt = positive("ekf_dt", ekf_dt)
    try:
        return (
            nonnegative("EKF2_GYR_NOISE", d["EKF2_GYR_NOISE"]) * math.sqrt(dt),
            nonnegative("EKF2_GYR_B_NOISE", d["EKF2_GYR_B_NOISE"]) * math.sqrt(dt),
        )
    except KeyError as exc:
        raise InputError(f"PX4 parameters lack {exc.args[0]}") from None


# ----------------------------------------------------------------------------------------------
# text files
# ----------------------------------------------------------------------------------------------
def _check_zero_k(dens, model_kind_why, allow_zero):
    """Refuse a zero bias noise (see :func:`export_model`) or note that it was asked for."""
    if dens.K > 0.0:
        return
    if not allow_zero:
        raise ModelError(
            f"refusing to export a zero bias noise (K = 0): {model_kind_why}; an autopilot "
            "given it freezes its gyro bias estimate. Refit with a drift term, or "
            "pass --allow-zero (allow_zero=True) to write it anyway"
        )
    dens.notes.append(f"K = 0 exported on request (allow_zero): {model_kind_why}")


def _zero_k_why(model, gm_split_s):
    if is_drift_free(model):
        return "the model has no drift term (no component with a time constant of 1 s or more)"
    return (
        f"no term counts as bias random walk (Gauss-Markov terms with tau <= "
        f"{gm_split_s:g} s count as white noise; see --gm-split)"
    )


def export_model(
    model: DriftModel,
    fmt: str,
    *,
    ekf_dt: float | None = None,
    update_rate: float | None = None,
    gm_split_s: float = 10.0,
    allow_zero: bool = False,
    rostopic: str = "/imu0",
) -> str:
    """Text of a noise model in one of :data:`EXPORT_FORMATS`.

    Parameters
    ----------
    model : DriftModel
        A fitted noise model (see :func:`noise_densities`).
    fmt : {"kalibr", "ardupilot", "px4", "json"}
    ekf_dt : float, optional
        Autopilot EKF prediction step in s (default 0.012 ArduPilot, 0.010 PX4).
    update_rate : float, optional
        IMU rate for Kalibr's ``update_rate`` (default: the fit data's rate).
    gm_split_s : float
    allow_zero : bool
        Export a zero bias noise (K = 0). Refused by default: an autopilot
        given ``EK3_GBIAS_P_NSE 0`` (or ``EKF2_GYR_B_NOISE 0``) freezes its gyro
        bias estimate, which is never what a drift fit should say.
    rostopic : str
        Kalibr's ``rostopic``.

    Returns
    -------
    str
        Kalibr: YAML (gyroscope entries, ``rostopic``, ``update_rate``; a gyro
        model has no accelerometer entries, so those two lines stay commented).
        ArduPilot: a ``.parm`` file (``NAME VALUE``). PX4: ``param set NAME
        VALUE`` lines. json: all of them with N, K and the notes.
    """
    if fmt not in EXPORT_FORMATS:
        raise InputError(f"unknown export format {fmt!r}; use one of {', '.join(EXPORT_FORMATS)}")
    dens = noise_densities(model, gm_split_s=gm_split_s)
    _check_zero_k(dens, _zero_k_why(model, gm_split_s), allow_zero)
    return render_densities(
        {"gyro": dens},
        fmt,
        ekf_dt=ekf_dt,
        update_rate=update_rate,
        gm_split_s=gm_split_s,
        rostopic=rostopic,
    )


#: Per sensor: (Kalibr N key, Kalibr K key, ArduPilot N, K, PX4 N, K, N unit, K unit).
_SENSOR_KEYS = {
    "gyro": (
        "gyroscope_noise_density",
        "gyroscope_random_walk",
        "EK3_GYRO_P_NSE",
        "EK3_GBIAS_P_NSE",
        "EKF2_GYR_NOISE",
        "EKF2_GYR_B_NOISE",
        "rad/s/sqrt(Hz)",
        "rad/s^2/sqrt(Hz)",
    ),
    "accel": (
        "accelerometer_noise_density",
        "accelerometer_random_walk",
        "EK3_ACC_P_NSE",
        "EK3_ABIAS_P_NSE",
        "EKF2_ACC_NOISE",
        "EKF2_ACC_B_NOISE",
        "m/s^2/sqrt(Hz)",
        "m/s^3/sqrt(Hz)",
    ),
}


def _field_text(sensor, N, K):
    """N and K in the units the field reads (deg/sqrt(h), deg/h/sqrt(h); m/s/sqrt(h) ...)."""
    parts = []
    for term, v in (("N", N), ("K", K)):
        _si, unit, factor = TERM_UNITS[sensor][term]
        parts.append(f"{TERM_DESCRIPTIONS[sensor][term]} {v * factor:.4g} {unit}")
    return ", ".join(parts)


def _header_lines(groups, comment):
    lines = []
    for sensor, dens in groups.items():
        if dens is None:
            continue
        n_unit, k_unit = _SENSOR_KEYS[sensor][6:]
        lines.append(
            f"{comment} driftkf export: {sensor} noise densities N = {dens.N:.9g} {n_unit}, "
            f"K = {dens.K:.9g} {k_unit}"
        )
        lines.append(f"{comment}   in the field's units: {_field_text(sensor, dens.N, dens.K)}")
        lines += [f"{comment}   {n}" for n in dens.notes]
    return lines


def _kalibr_lines(groups, rate, rostopic):
    lines = [
        "# Kalibr IMU noise model (ethz-asl/kalibr wiki 'IMU Noise Model'): continuous-time",
        "# densities; Kalibr discretises them as sigma_d = N sqrt(update_rate),",
        "# sigma_bd = K / sqrt(update_rate).",
    ]
    for sensor in ("accel", "gyro"):
        dens = groups.get(sensor)
        n_key, k_key, *_rest, n_unit, k_unit = _SENSOR_KEYS[sensor]
        if dens is None:
            lines += [
                f"#{n_key}: <{n_unit}>  # no {sensor} model in the input",
                f"#{k_key}: <{k_unit}>",
            ]
            continue
        lines += [
            f"{n_key}: {_yaml_float(nonnegative('N', dens.N))}  # {n_unit}",
            f"{k_key}: {_yaml_float(nonnegative('K', dens.K))}  # {k_unit}",
        ]
    lines.append(f"rostopic: {_yaml_string(rostopic)}")
    if rate is not None:
        lines.append(f"update_rate: {_yaml_float(positive('update_rate', rate))}  # Hz")
    return lines


def render_densities(
    groups: dict[str, GyroNoiseDensities | None],
    fmt: str,
    *,
    ekf_dt: float | None = None,
    update_rate: float | None = None,
    gm_split_s: float = DEFAULT_GM_SPLIT_S,
    rostopic: str = "/imu0",
) -> str:
    """Text of N and K by sensor (``{"gyro": GyroNoiseDensities, "accel": ... or None}``) in
    one of :data:`EXPORT_FORMATS`; the accelerometer's in the same conventions
    (EK3_ACC_P_NSE / EK3_ABIAS_P_NSE, EKF2_ACC_NOISE / EKF2_ACC_B_NOISE, Kalibr's
    accelerometer entries)."""
    if fmt not in EXPORT_FORMATS:
        raise InputError(f"unknown export format {fmt!r}; use one of {', '.join(EXPORT_FORMATS)}")
    present: dict[str, GyroNoiseDensities] = {k: v for k, v in groups.items() if v is not None}
    gyro = present.get("gyro") or next(iter(present.values()))
    rate = update_rate if update_rate is not None else gyro.fs
    if fmt == "kalibr":
        return (
            "\n".join(_header_lines(present, "#") + _kalibr_lines(present, rate, rostopic)) + "\n"
        )
    ap_dt = ARDUPILOT_EKF3_DT if ekf_dt is None else ekf_dt
    px_dt = PX4_EKF2_DT if ekf_dt is None else ekf_dt
    if fmt == "ardupilot":
        lines = _header_lines(present, "#") + [
            f"# ArduPilot EKF3 at prediction step dt = {ap_dt:g} s: *_P_NSE = N / sqrt(dt), "
            "*BIAS_P_NSE = K / sqrt(dt)"
        ]
        for sensor, dens in present.items():
            a = to_ardupilot(dens.N, dens.K, ekf_dt=ap_dt)
            n_key, k_key = _SENSOR_KEYS[sensor][2:4]
            lines += [
                f"{n_key} {a['EK3_GYRO_P_NSE']:.9g}",
                f"{k_key} {a['EK3_GBIAS_P_NSE']:.9g}",
            ]
        return "\n".join(lines) + "\n"
    if fmt == "px4":
        lines = _header_lines(present, "#") + [
            f"# PX4 EKF2 at prediction step dt = {px_dt:g} s: *_NOISE = N / sqrt(dt), "
            "*_B_NOISE = K / sqrt(dt)"
        ]
        for sensor, dens in present.items():
            p = to_px4(dens.N, dens.K, ekf_dt=px_dt)
            n_key, k_key = _SENSOR_KEYS[sensor][4:6]
            lines += [
                f"param set {n_key} {p['EKF2_GYR_NOISE']:.9g}",
                f"param set {k_key} {p['EKF2_GYR_B_NOISE']:.9g}",
            ]
        return "\n".join(lines) + "\n"
    d = {
        "N_rad_s_per_sqrt_hz": gyro.N,
        "K_rad_s2_per_sqrt_hz": gyro.K,
        "fs_hz": gyro.fs,
        "notes": gyro.notes,
        "gm_split_s": gm_split_s,
        "kalibr": {**to_kalibr(gyro.N, gyro.K, update_rate=rate), "rostopic": rostopic},
        "ardupilot": {**to_ardupilot(gyro.N, gyro.K, ekf_dt=ap_dt), "ekf_dt_s": ap_dt},
        "px4": {**to_px4(gyro.N, gyro.K, ekf_dt=px_dt), "ekf_dt_s": px_dt},
    }
    if "accel" in present:
        acc = present["accel"]
        a = to_ardupilot(acc.N, acc.K, ekf_dt=ap_dt)
        p = to_px4(acc.N, acc.K, ekf_dt=px_dt)
        d["accel"] = {
            "N_m_s2_per_sqrt_hz": acc.N,
            "K_m_s3_per_sqrt_hz": acc.K,
            "notes": acc.notes,
            "kalibr": {"accelerometer_noise_density": acc.N, "accelerometer_random_walk": acc.K},
            "ardupilot": {
                "EK3_ACC_P_NSE": a["EK3_GYRO_P_NSE"],
                "EK3_ABIAS_P_NSE": a["EK3_GBIAS_P_NSE"],
            },
            "px4": {
                "EKF2_ACC_NOISE": p["EKF2_GYR_NOISE"],
                "EKF2_ACC_B_NOISE": p["EKF2_GYR_B_NOISE"],
            },
        }
    return json.dumps(d, indent=2) + "\n"


# ----------------------------------------------------------------------------------------------
# model sets (driftkf fit LOG, driftkf fit IMU --method noise): per channel or combined
# ----------------------------------------------------------------------------------------------

K_SOURCES = ("auto", "allan", "model")


def _channel_densities(name, model, prov, *, gm_split_s, k_source):
    """(sensor, densities, why K = 0 or "") of one channel of a model set.

    With ``k_source`` allan (or auto when the set holds the channel's Allan estimates, as
    ``driftkf fit`` writes them for a whole IMU) N and K are the Allan curve's (slope lines
    or their bounds), the model's beside them in the notes.
    """
    sensor = (prov.get("sensors") or {}).get(name, "gyro")
    try:
        dens = noise_densities(model, gm_split_s=gm_split_s)
    except ModelError as exc:
        raise ModelError(f"channel {name}: {exc}") from None
    allan = (prov.get("allan") or {}).get(name)
    if k_source == "allan" and allan is None:
        raise InputError(
            f"channel {name} has no Allan estimates in the model file (only a whole-IMU "
            "`driftkf fit` records them); use --densities model"
        )
    if allan is not None and k_source in ("auto", "allan"):
        notes = [
            f"N = {allan['N']:.6g} ({allan['N_how']}) and K = {allan['K']:.6g} "
            f"({allan['K_how']}) from the Allan curve; the model's N = {dens.N:.6g}, "
            f"K = {dens.K:.6g}"
        ]
        if dens.K > 0 and not 0.5 <= dens.K / allan["K"] <= 2.0:
            notes.append(
                f"WARNING: the model's K is {dens.K / allan['K']:.2g} x the Allan curve's "
                "(more than 2x apart)"
            )
        dens = GyroNoiseDensities(float(allan["N"]), float(allan["K"]), dens.fs, notes)
    why = f"channel {name}: {_zero_k_why(model, gm_split_s)}" if dens.K <= 0 else ""
    return sensor, dens, why


def _combined(channels, how):
    """One GyroNoiseDensities from several channels' (worst: the largest N and K; mean)."""
    pick = max if how == "worst" else (lambda v: float(sum(v) / len(v)))
    names = list(channels)
    dens = list(channels.values())
    fs = {d.fs for d in dens}
    notes = [f"{how} of {len(names)} channels: {', '.join(names)}"]
    notes += [f"{n}: N = {d.N:.6g}, K = {d.K:.6g}" for n, d in channels.items()]
    if len(fs) > 1:
        notes.append(f"the channels were fitted at different rates {sorted(fs)} Hz")
    return GyroNoiseDensities(
        pick([d.N for d in dens]), pick([d.K for d in dens]), dens[0].fs, notes
    )


def export_model_set(
    models: ModelSet,
    fmt: str,
    *,
    channels: list[str] | None = None,
    combine: str | None = None,
    ekf_dt: float | None = None,
    update_rate: float | None = None,
    gm_split_s: float = DEFAULT_GM_SPLIT_S,
    allow_zero: bool = False,
    rostopic: str = "/imu0",
    k_source: str = "auto",
) -> str:
    """Text of a :class:`driftkf.models.ModelSet` (a ``driftkf-models`` file).

    Parameters
    ----------
    models : ModelSet
    fmt : {"kalibr", "ardupilot", "px4", "json"}
    channels : sequence of str, optional
        The channels to export (default all).
    combine : {"worst", "mean"}, optional
        One parameter set per sensor (gyro, accel) from its channels: the largest
        N and K (worst, the conservative choice for an EKF) or their mean. Without
        it one channel is exported as it is, several only as JSON (per channel).
    k_source : {"auto", "allan", "model"}
        Where N and K come from: the Allan curve's estimates the file records
        (``driftkf fit`` of a whole IMU), the model (:func:`noise_densities`),
        or ``auto`` (Allan where recorded).
    ekf_dt, update_rate, gm_split_s, allow_zero, rostopic
        As :func:`export_model`.

    Raises
    ------
    InputError
        Unknown channel, several channels in a text format without ``combine``.
    ModelError
        A channel's model is not a noise model, or has K = 0 (see ``allow_zero``).
    """
    if combine is not None and combine not in COMBINE:
        raise InputError(f"combine must be one of {', '.join(COMBINE)}, got {combine!r}")
    if k_source not in K_SOURCES:
        raise InputError(f"densities must be one of {', '.join(K_SOURCES)}, got {k_source!r}")
    names = list(models.models) if not channels else list(channels)
    unknown = [n for n in names if n not in models.models]
    if unknown:
        raise InputError(
            f"no channel {', '.join(unknown)} in the model file; channels: "
            f"{', '.join(models.models)}"
        )
    if combine is None and len(names) > 1 and fmt != "json":
        raise InputError(
            f"the model file holds {len(names)} channels ({', '.join(names)}): choose one "
            "with --channel NAME, combine them with --combine worst|mean, or use "
            "--format json (per channel)"
        )
    prov = models.provenance
    per, why = {}, {}
    for n in names:
        sensor, dens, why[n] = _channel_densities(
            n, models.models[n], prov, gm_split_s=gm_split_s, k_source=k_source
        )
        per[n] = (sensor, dens)
    opts: dict[str, Any] = {
        "ekf_dt": ekf_dt,
        "update_rate": update_rate,
        "gm_split_s": gm_split_s,
        "rostopic": rostopic,
    }
    if combine is None:
        for n, (_sensor, dens) in per.items():
            _check_zero_k(dens, why[n], allow_zero)
        if len(per) == 1:
            ((sensor, dens),) = per.values()
            return render_densities({sensor: dens}, fmt, **opts)
        out = {
            n: json.loads(render_densities({sensor: dens}, "json", **opts))
            for n, (sensor, dens) in per.items()
        }
        return json.dumps({"channels": out}, indent=2) + "\n"
    groups = {}
    for sensor in ("gyro", "accel"):
        chans = {n: d for n, (s, d) in per.items() if s == sensor}
        if not chans:
            groups[sensor] = None
            continue
        groups[sensor] = _combined(chans, combine)
        zero = "; ".join(why[n] for n in chans if why[n])
        _check_zero_k(groups[sensor], f"{combine} of the {sensor} channels ({zero})", allow_zero)
    if groups["gyro"] is None:
        raise InputError("the channels chosen hold no gyro model to export")
    return render_densities(groups, fmt, **opts)


_NUMBER = r"([-+0-9.eE]+)"


def _find(text, pattern, name):
    m = re.search(pattern, text, flags=re.MULTILINE)
    if not m:
        raise InputError(f"no {name} in the export text")
    return float(m.group(1))


def parse_export(text: str, fmt: str, *, ekf_dt: float | None = None) -> tuple[float, float]:
    """(N, K) read back from the text of :func:`export_model` (or a hand-written file)."""
    if fmt == "kalibr":
        return from_kalibr(
            {
                "gyroscope_noise_density": _find(
                    text, r"^\s*gyroscope_noise_density:\s*" + _NUMBER, "gyroscope_noise_density"
                ),
                "gyroscope_random_walk": _find(
                    text, r"^\s*gyroscope_random_walk:\s*" + _NUMBER, "gyroscope_random_walk"
                ),
            }
        )
    if fmt == "ardupilot":
        d = {
            n: _find(text, rf"^\s*{n}[\s,]+" + _NUMBER, n)
            for n in ("EK3_GYRO_P_NSE", "EK3_GBIAS_P_NSE")
        }
        return from_ardupilot(d, ekf_dt=ARDUPILOT_EKF3_DT if ekf_dt is None else ekf_dt)
    if fmt == "px4":
        d = {
            n: _find(text, rf"^\s*(?:param set\s+)?{n}\s+" + _NUMBER, n)
            for n in ("EKF2_GYR_NOISE", "EKF2_GYR_B_NOISE")
        }
        return from_px4(d, ekf_dt=PX4_EKF2_DT if ekf_dt is None else ekf_dt)
    if fmt == "json":
        try:
            d = json.loads(text)
            return float(d["N_rad_s_per_sqrt_hz"]), float(d["K_rad_s2_per_sqrt_hz"])
        except (ValueError, KeyError, TypeError, RecursionError) as exc:
            raise InputError(f"not a driftkf JSON export: {exc!r}") from None
    raise InputError(f"unknown export format {fmt!r}; use one of {', '.join(EXPORT_FORMATS)}")

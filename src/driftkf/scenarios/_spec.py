"""Scenario files: TOML descriptions of a simulated test, read and checked.

A scenario says what to simulate (sensor, drift, motion, aiding, outages)
and how to estimate (filter step, estimators to compare). Values carry
their units in the file (``unit = "deg/h"``, angles in degrees); the loader
converts them to SI (rad/s, rad, s) for :func:`driftkf.simulation.simulate`.
Every mistake in a file raises :class:`driftkf.InputError` naming the file
and the field (``flight.toml: sensor.fs must be a positive number, got -1``),
and unknown fields are refused so that a typo never passes silently.

The schema is documented in ``docs/scenarios.md``.
"""

from __future__ import annotations

import math
import os
import sys
from typing import Any

import numpy as np

from .._errors import InputError
from .._units import RATE_UNITS, normalise_rate_unit
from ..simulation import noise_density, rate_random_walk

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = [
    "load_scenario",
    "parse_scenario",
    "ESTIMATORS",
    "DRIFT_KINDS",
    "RealDataMissing",
    "REAL_DATA_ENV",
    "real_data_dir",
    "check_size",
    "MAX_SAMPLES_PER_RUN",
    "MAX_TOTAL_SAMPLES",
    "MAX_RUNS",
]

#: Bounds on the work one scenario file can ask for (a run holds a few dozen float64
#: arrays of its samples: 1e7 samples is of the order of a few GB).
MAX_SAMPLES_PER_RUN = 10_000_000
MAX_TOTAL_SAMPLES = 50_000_000
MAX_RUNS = 1000

#: Estimators a scenario can compare, in report order.
ESTIMATORS = (
    "none",
    "constant",
    "rw",
    "rw-default",
    "arima",
    "wavelet-ar",
    "noise",
    "oracle",
    "oracle-exact",
)

DRIFT_KINDS = (
    "gauss_markov",
    "random_walk",
    "flicker",
    "power_law",
    "arima",
    "ramp",
    "temperature",
    "thermal",
    "steps",
    "constant",
    "replay",
)

#: Environment variable naming the real-data folder (default ``shared/data`` beside the repository).
REAL_DATA_ENV = "DRIFTKF_REAL_DATA"


class RealDataMissing(InputError):
    """A scenario replays a real recording that is not on this machine."""


_DEG = math.pi / 180.0


class _Table:
    """A TOML table with its dotted path, for error messages that name the field."""

    def __init__(self, data, path, source, source_path=None):
        if not isinstance(data, dict):
            raise InputError(
                f"{source}: {path or 'the file'} must be a table, got {type(data).__name__}"
            )
        self.data, self.path, self.source = data, path, source
        self.source_path = source_path  # the file itself, for paths relative to it
        self.used = set()

    def name(self, key):
        return f"{self.path}.{key}" if self.path else key

    def error(self, key, msg):
        return InputError(f"{self.source}: {self.name(key)} {msg}")

    def has(self, key):
        return key in self.data

    def raw(self, key, default=None, required=False):
        if key not in self.data:
            if required:
                raise self.error(key, "is required")
            return default
        self.used.add(key)
        return self.data[key]

    def number(
        self, key, default=None, *, required=False, positive=False, nonneg=False, integer=False
    ):
        v = self.raw(key, default, required)
        if v is None:
            return None
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise self.error(key, f"must be a number, got {v!r}")
        if integer and int(v) != v:
            raise self.error(key, f"must be an integer, got {v!r}")
        if positive and not v > 0:
            raise self.error(key, f"must be a positive number, got {v!r}")
        if nonneg and v < 0:
            raise self.error(key, f"must be >= 0, got {v!r}")
        return int(v) if integer else float(v)

    def per_axis(self, key, default=None, *, required=False, nonneg=False, positive=False):
        """A number or a list of 3 numbers (one per axis); returned as a (3,) array."""
        v = self.raw(key, default, required)
        if v is None:
            return None
        vals = v if isinstance(v, list) else [v]
        if len(vals) not in (1, 3) or any(
            isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x)
            for x in vals
        ):
            raise self.error(key, f"must be a number or a list of 3 numbers (x, y, z), got {v!r}")
        arr = np.asarray(vals if len(vals) == 3 else vals * 3, dtype=np.float64)
        if nonneg and np.any(arr < 0):
            raise self.error(key, f"must be >= 0, got {v!r}")
        if positive and np.any(arr <= 0):
            raise self.error(key, f"must be positive, got {v!r}")
        return arr

    def string(self, key, default=None, *, required=False, choices=None):
        v = self.raw(key, default, required)
        if v is None:
            return None
        if not isinstance(v, str):
            raise self.error(key, f"must be a string, got {v!r}")
        if choices is not None and v not in choices:
            raise self.error(key, f"must be one of {', '.join(map(str, choices))}; got {v!r}")
        return v

    def table(self, key, required=False):
        v = self.raw(key, None, required)
        return _Table({} if v is None else v, self.name(key), self.source, self.source_path)

    def tables(self, key):
        v = self.raw(key, [])
        if not isinstance(v, list):
            raise self.error(key, "must be an array of tables ([[...]])")
        return [
            _Table(x, f"{self.name(key)}[{i}]", self.source, self.source_path)
            for i, x in enumerate(v)
        ]

    def done(self):
        extra = sorted(set(self.data) - self.used)
        if extra:
            raise self.error(
                extra[0],
                "is not a known field"
                + (f" (unknown: {', '.join(extra)})" if len(extra) > 1 else ""),
            )


def _rate_factor(tab, key="unit", default="rad/s"):
    unit = tab.string(key, default)
    try:
        return RATE_UNITS[normalise_rate_unit(unit)]
    except InputError:
        raise tab.error(
            key, f"is not an angular-rate unit: {unit!r} (use {', '.join(RATE_UNITS)})"
        ) from None


def _per_time_factor(tab, key, default):
    """Units like ``deg/h/h``, ``deg/s/s``, ``rad/s^2``, ``deg/h/degC``: rate unit / something."""
    unit = tab.string(key, default)
    denominators = {"/h": 3600.0, "/s": 1.0, "^2": 1.0, "/degc": 1.0, "/k": 1.0}
    low = unit.strip().lower()
    for suffix, per in denominators.items():
        if low.endswith(suffix):
            base = unit.strip()[: -len(suffix)] if suffix != "^2" else unit.strip()[:-2]
            try:
                return RATE_UNITS[normalise_rate_unit(base)] / per
            except InputError:
                break
    raise tab.error(key, f"is not a supported unit: {unit!r}")


def _parse_drift(tab):
    kind = tab.string("kind", required=True, choices=DRIFT_KINDS)
    comp = {"kind": kind}
    if tab.has("name"):
        comp["name"] = tab.string("name")
    if kind == "gauss_markov":
        f = _rate_factor(tab)
        comp["sigma"] = tab.per_axis("sigma", required=True, nonneg=True) * f
        comp["tau"] = tab.per_axis("tau", required=True, positive=True)
    elif kind == "random_walk":
        unit = tab.string("unit", "rad/s/sqrt(s)")
        try:
            comp["K"] = rate_random_walk(tab.per_axis("K", required=True, nonneg=True), unit)
        except InputError as exc:
            raise tab.error("unit", str(exc)) from None
    elif kind == "flicker":
        f = _rate_factor(tab)
        comp["B"] = tab.per_axis("B", required=True, nonneg=True) * f
        comp["tau_min"] = tab.number("tau_min", required=True, positive=True)
        comp["tau_max"] = tab.number("tau_max", required=True, positive=True)
        if comp["tau_max"] <= comp["tau_min"]:
            raise tab.error("tau_max", f"must be larger than tau_min = {comp['tau_min']}")
    elif kind == "arima":
        f = _rate_factor(tab)
        for key in ("ar", "ma"):
            v = tab.raw(key, [])
            if not isinstance(v, list) or any(
                isinstance(x, bool) or not isinstance(x, (int, float)) for x in v
            ):
                raise tab.error(key, f"must be a list of numbers, got {v!r}")
            comp[key] = [float(x) for x in v]
        comp["d"] = tab.number("d", 0, integer=True, nonneg=True)
        if comp["d"] > 2:
            raise tab.error("d", f"must be 0, 1 or 2, got {comp['d']}")
        comp["sigma"] = tab.per_axis("sigma", required=True, nonneg=True) * f
        comp["intercept"] = tab.number("intercept", 0.0) * f
        comp["step"] = tab.number("step", required=True, positive=True)
        ar = np.r_[1.0, -np.asarray(comp["ar"])]
        if len(comp["ar"]) and np.any(np.abs(np.roots(ar[::-1])) <= 1.0):
            raise tab.error(
                "ar", "is not stationary (roots on or inside the unit circle); put unit roots in d"
            )
    elif kind == "power_law":
        comp["B"] = tab.per_axis("B", required=True, nonneg=True) * _rate_factor(tab)
        comp["alpha"] = tab.number("alpha", 1.0, positive=True)
        if not comp["alpha"] < 2:
            raise tab.error("alpha", f"must be below 2, got {comp['alpha']}")
    elif kind == "thermal":
        v = tab.raw("coefficients", required=True)
        if not isinstance(v, list) or not v:
            raise tab.error(
                "coefficients", f"must be a list [c1, c2, ...] (c_i per degC^i), got {v!r}"
            )
        f = _rate_factor(tab)
        coefs = []
        for i, c in enumerate(v):
            sub = _Table({"c": c}, f"{tab.name('coefficients')}[{i}]", tab.source)
            coefs.append(sub.per_axis("c", required=True) * f)
        comp["coefficients"] = coefs
        comp["reference"] = tab.number("reference", None)
    elif kind == "replay":
        _parse_replay(tab, comp)
    elif kind == "ramp":
        comp["R"] = tab.per_axis("R", required=True) * _per_time_factor(tab, "unit", "rad/s/s")
    elif kind == "temperature":
        comp["sensitivity"] = tab.per_axis("sensitivity", required=True) * _per_time_factor(
            tab, "unit", "rad/s/degC"
        )
    elif kind == "steps":
        f = _rate_factor(tab)
        steps = []
        for st in tab.tables("steps"):
            steps.append(
                {
                    "time": st.number("time", required=True, nonneg=True),
                    "size": st.per_axis("size", required=True) * f,
                }
            )
            st.done()
        if not steps:
            raise tab.error("steps", "must list at least one {time, size}")
        comp["steps"] = steps
    elif kind == "constant":
        comp["value"] = tab.per_axis("value", required=True) * _rate_factor(tab)
    tab.done()
    return comp


def real_data_dir(source: str | None = None) -> str:
    """``$DRIFTKF_REAL_DATA``, else ``shared/data`` beside the repository of the scenario file."""
    env = os.environ.get(REAL_DATA_ENV)
    if env:
        return env
    here = (
        os.path.dirname(os.path.abspath(source))
        if source and os.path.isfile(source)
        else os.getcwd()
    )
    return os.path.normpath(os.path.join(here, os.pardir, os.pardir, "shared", "data"))


def _parse_replay(tab, comp):
    """A real static record's block means as the slow drift truth (needs the real-data folder)."""
    rel = tab.string("file", required=True)
    comp["file"] = rel
    comp["block"] = tab.number("block", 10.0, positive=True)
    axes = tab.raw("axes", [0, 1, 2])
    if (
        not isinstance(axes, list)
        or len(axes) != 3
        or any(isinstance(a, bool) or not isinstance(a, int) or a < 0 for a in axes)
    ):
        raise tab.error("axes", f"must list 3 column indices of the record, got {axes!r}")
    comp["axes"] = [int(a) for a in axes]
    comp["scale"] = tab.number("scale", 1.0, positive=True)
    path = os.path.join(real_data_dir(tab.source_path), rel)
    comp["path"] = path
    if not os.path.isfile(path):
        raise RealDataMissing(
            f"{tab.source}: {tab.name('file')}: real record {path} not found "
            f"(set {REAL_DATA_ENV} to the real-data folder)"
        )
    comp["series"], comp["series_step"] = _record_block_means(
        path, tuple(comp["axes"]), comp["block"]
    )
    comp["series"] = comp["series"] * comp["scale"]


def _record_block_means(path, axes, block):
    """Block means (m, 3) rad/s of a static ``.npz`` record's ``gyro`` about its mean; the step."""
    try:
        with np.load(path) as d:
            gyro = np.asarray(d["gyro"], dtype=np.float64)
            fs = float(d["fs"])
            unit = str(d["gyro_units"]) if "gyro_units" in d else "rad/s"
    except (OSError, KeyError, ValueError) as exc:
        raise InputError(f"{path}: not a static record with gyro and fs ({exc})") from None
    gyro = gyro.reshape(gyro.shape[0], -1)
    if max(axes) >= gyro.shape[1]:
        raise InputError(f"{path}: has {gyro.shape[1]} gyro column(s); axes {list(axes)} asked")
    per = int(round(block * fs))
    m = gyro.shape[0] // per
    x = gyro[: m * per, list(axes)] * RATE_UNITS[normalise_rate_unit(unit)]
    means = x.reshape(m, per, 3).mean(axis=1)
    return means - means.mean(axis=0), per / fs


def _parse_sensor(tab):
    s = {"fs": tab.number("fs", required=True, positive=True)}
    unit = tab.string("noise_density_unit", "rad/s/sqrt(Hz)")
    nd = tab.per_axis("noise_density", 0.0, nonneg=True)
    try:
        s["noise_density"] = noise_density(nd, unit)
    except InputError as exc:
        raise tab.error("noise_density_unit", str(exc)) from None
    f = _rate_factor(tab, "rate_unit", "rad/s")
    s["quantisation"] = tab.per_axis("quantisation", 0.0, nonneg=True) * f
    sat = tab.per_axis("saturation", None, positive=True)
    s["saturation"] = np.full(3, np.inf) if sat is None else sat * f
    dead = tab.raw("dead_axes", [])
    if not isinstance(dead, list) or any(x not in (0, 1, 2) or isinstance(x, bool) for x in dead):
        raise tab.error("dead_axes", f"must be a list of axis indices 0, 1, 2; got {dead!r}")
    s["dead_axes"] = [int(x) for x in dead]
    s["accel_noise"] = tab.per_axis("accel_noise", 0.02, nonneg=True)
    s["accel_threshold"] = tab.number("accel_threshold", 0.02, positive=True)
    tab.done()
    return s


def _parse_motion(tab):
    kind = tab.string("kind", "still", choices=("still", "constant_rate", "sinusoid", "flight"))
    m = {"kind": kind}
    for key in ("roll", "pitch", "yaw"):
        m[key] = tab.number(key, 0.0 if key != "yaw" else 17.0) * _DEG
    if kind == "constant_rate":
        m["rate"] = tab.per_axis("rate", required=True) * _DEG
    elif kind == "sinusoid":
        m["amplitude"] = tab.per_axis("amplitude", required=True, nonneg=True) * _DEG
        m["frequency"] = tab.per_axis("frequency", required=True, nonneg=True)
        m["phase"] = tab.per_axis("phase", 0.0) * _DEG
    elif kind == "flight":
        for key in ("start", "takeoff", "climb", "turn_duration", "hover"):
            v = tab.number(key, None, nonneg=True)
            if v is not None:
                m[key] = v
        if tab.has("turns"):
            m["turns"] = tab.number("turns", integer=True, nonneg=True)
        for key in ("bank", "pitch_cruise"):
            v = tab.number(key, None)
            if v is not None:
                m[key] = v * _DEG
    tab.done()
    return m


def _parse_estimation(tab, sensor_fs):
    e = {"step": tab.number("step", 1.0, positive=True)}
    per = e["step"] * sensor_fs
    if abs(per - round(per)) > 1e-9 * max(per, 1.0) or round(per) < 1:
        raise tab.error(
            "step", f"= {e['step']} s must be a whole number of samples at {sensor_fs} Hz"
        )
    e["average"] = int(round(per))
    e["forecast_steps"] = tab.number("forecast_steps", 10, integer=True, positive=True)
    e["runs"] = tab.number("runs", 1, integer=True, positive=True)
    est = tab.raw("estimators", list(ESTIMATORS))
    if not isinstance(est, list) or any(x not in ESTIMATORS for x in est) or not est:
        raise tab.error(
            "estimators", f"must be a list drawn from {', '.join(ESTIMATORS)}; got {est!r}"
        )
    e["estimators"] = [x for x in ESTIMATORS if x in est]
    order = tab.raw("arima_order", "auto")
    if order != "auto" and not (
        isinstance(order, list)
        and len(order) == 3
        and all(isinstance(x, int) and x >= 0 for x in order)
    ):
        raise tab.error("arima_order", f'must be "auto" or [p, d, q], got {order!r}')
    e["arima_order"] = order if order == "auto" else tuple(order)
    e["arima_max_ar"] = tab.number("arima_max_ar", 6, integer=True, positive=True)
    e["wavelet"] = tab.string("wavelet", "db3")
    e["wavelet_level"] = tab.number("wavelet_level", 3, integer=True, positive=True)
    e["wavelet_ar_order"] = tab.number("wavelet_ar_order", 2, integer=True, positive=True)
    e["noise_model"] = tab.string(
        "noise_model", "gm2", choices=("gm1", "gm2", "gm3", "rw", "gm1+rw")
    )
    tab.done()
    return e


def check_size(spec, source="<scenario>", *, runs=None):
    """Refuse a scenario whose samples or runs exceed the bounds (one argument must not
    ask for hundreds of GB or a run that never ends); ``runs`` overrides the file's."""
    fs = spec["sensor"]["fs"]
    samples = (spec["calibration"]["duration"] + spec["duration"]) * fs
    runs = spec["estimation"]["runs"] if runs is None else runs
    if samples > MAX_SAMPLES_PER_RUN:
        raise InputError(
            f"{source}: (calibration.duration + duration) * sensor.fs = "
            f"{samples:.3g} samples per run; the limit is {MAX_SAMPLES_PER_RUN:,}"
        )
    if runs > MAX_RUNS:
        raise InputError(f"{source}: runs = {runs}; the limit is {MAX_RUNS}")
    if samples * runs > MAX_TOTAL_SAMPLES:
        raise InputError(
            f"{source}: {runs} runs of {samples:.3g} samples = "
            f"{samples * runs:.3g} samples; the limit is {MAX_TOTAL_SAMPLES:,} "
            "in all"
        )


def parse_scenario(
    data: dict[str, Any], *, source: str = "<scenario>", path: str | None = None
) -> dict[str, Any]:
    """Check a scenario dict (as read from TOML) and convert it to SI units.

    Parameters
    ----------
    data : dict
    source : str
        Name used in error messages (the file name).
    path : str, optional
        The file itself: a ``replay`` drift's record is looked up from it
        (``$DRIFTKF_REAL_DATA``, else ``shared/data`` beside its repository).

    Returns
    -------
    dict
        The spec :func:`driftkf.simulation.simulate` takes, plus ``name``,
        ``description`` and ``estimation``.

    Raises
    ------
    InputError
        Naming the field that is missing, of the wrong type, out of range or unknown.
    RealDataMissing
        A ``replay`` drift whose real record is not on this machine.
    """
    top = _Table(data, "", source, path)
    spec = {
        "name": top.string("name", os.path.splitext(os.path.basename(source))[0]),
        "description": top.string("description", ""),
        "seed": top.number("seed", 0, integer=True, nonneg=True),
        "duration": top.number("duration", required=True, positive=True),
    }
    spec["sensor"] = _parse_sensor(top.table("sensor", required=True))
    cal = top.table("calibration")
    spec["calibration"] = {"duration": cal.number("duration", 0.0, nonneg=True)}
    cal.done()
    if top.has("temperature"):
        tt = top.table("temperature")
        spec["temperature"] = {
            "start": tt.number("start", 20.0),
            "end": tt.number("end", 40.0),
            "tau": tt.number("tau", 600.0, positive=True),
        }
        tt.done()
    spec["drift"] = [_parse_drift(t) for t in top.tables("drift")]
    if not spec["drift"]:
        raise top.error("drift", "must list at least one [[drift]] component")
    if (
        any(c["kind"] in ("temperature", "thermal") for c in spec["drift"])
        and "temperature" not in spec
    ):
        raise top.error("temperature", "is required by the temperature drift component")
    spec["motion"] = _parse_motion(top.table("motion"))
    ref = top.table("reference")
    spec["reference"] = {
        "kind": ref.string("kind", "heading", choices=("heading", "attitude", "none")),
        "sigma": ref.per_axis("sigma", 0.5, nonneg=True) * _DEG,
    }
    ref.done()
    outages = []
    for o in top.tables("outage"):
        start = o.number("start", required=True, nonneg=True)
        end = o.number("end", required=True, positive=True)
        if end <= start:
            raise o.error("end", f"must be after start = {start}")
        if end > spec["duration"]:
            raise o.error(
                "end", f"= {end} is after the end of the scenario (duration {spec['duration']})"
            )
        outages.append(
            {
                "start": start,
                "end": end,
                "what": o.string(
                    "what", "reference", choices=("reference", "heading", "accel", "all")
                ),
            }
        )
        o.done()
    spec["outage"] = outages
    if spec["motion"]["kind"] == "flight" and not outages:
        raise top.error("outage", "must list at least one outage for a flight scenario")
    spec["estimation"] = _parse_estimation(top.table("estimation"), spec["sensor"]["fs"])
    check_size(spec, source)
    if spec["calibration"]["duration"] < 20 * spec["estimation"]["step"] and any(
        e not in ("none", "oracle", "oracle-exact") for e in spec["estimation"]["estimators"]
    ):
        raise top.error("calibration", "duration must cover at least 20 estimation steps to fit on")
    for c in spec["drift"]:
        if c["kind"] == "arima":
            per = c["step"] * spec["sensor"]["fs"]
            if abs(per - round(per)) > 1e-9 * per or round(per) < 1:
                raise InputError(
                    f"{source}: drift arima.step = {c['step']} s must be a whole number "
                    f"of samples at {spec['sensor']['fs']} Hz"
                )
    top.done()
    return spec


def load_scenario(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read and check a scenario ``.toml`` file (see :func:`parse_scenario`).

    Raises
    ------
    FileNotFoundError
    InputError
        Not valid TOML (with the parser's line and column), or a bad field.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no such file: {path}")
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{os.path.basename(path)}: not valid TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise InputError(
            f"{os.path.basename(path)}: not UTF-8 TOML ({exc.reason} at byte {exc.start})"
        ) from None
    except RecursionError:
        raise InputError(f"{os.path.basename(path)}: nested too deeply to be a scenario") from None
    spec = parse_scenario(data, source=os.path.basename(path), path=path)
    spec["path"] = path
    return spec

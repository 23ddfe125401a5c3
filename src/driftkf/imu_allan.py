"""Allan noise coefficients of a whole IMU: every gyro and accelerometer axis in one call.

What allan_variance_ros and imu_utils give their users, on driftkf's arithmetic
(:func:`driftkf.allan_variance`, :func:`driftkf.noise_coefficients`):

- per axis, the IEEE 952 coefficients with their intervals, in SI and in the
  units the field reads (gyro: deg/sqrt(h), deg/h, deg/h/sqrt(h);
  accelerometer: m/s/sqrt(h), mg, m/s/h/sqrt(h));
- per axis, K from the +1/2 slope line (or its upper bound when the curve has
  no such region) and, beside it, the K a Gauss-Markov model implies (white
  noise + one Gauss-Markov term fitted by GMWM: its driving density
  ``sigma_b sqrt(2 / tau)``, what a model-based export writes as random walk),
  with a warning when the two differ by more than :data:`K_DISAGREEMENT`;
- a complete Kalibr ``imu.yaml`` (:meth:`ImuNoise.kalibr_yaml`).

Accelerometer series are in m/s^2 (or ``g``, ``mg``, converted with standard
gravity 9.80665 m/s^2); the Allan arithmetic is the same, with m/s in place of rad.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field

import numpy as np

from ._errors import InputError, ModelError
from ._units import normalise_rate_unit, to_rad_s
from ._yaml import yaml_float as _yaml_float
from ._yaml import yaml_string as _yaml_string
from .allan import AllanVariance, NoiseCoefficients, allan_variance, noise_coefficients
from .correction._log_fit import _samples, _segment_for, nominal_fs, parse_segment
from .correction._log_input import load_log_input
from .models import NoiseSum
from .models._guards import DROPPED_VARIANCE
from .series import _load_csv, check_fs, check_series

__all__ = [
    "ACCEL_UNITS",
    "STANDARD_GRAVITY",
    "K_DISAGREEMENT",
    "AxisNoise",
    "ImuNoise",
    "axis_noise",
    "imu_noise",
    "normalise_accel_unit",
    "field_value",
    "KALIBR_KEYS",
]

#: Standard gravity (m/s^2), the factor of the ``g`` unit.
STANDARD_GRAVITY = 9.80665
#: Factor that converts one unit of each name to m/s^2.
ACCEL_UNITS = {"m/s^2": 1.0, "g": STANDARD_GRAVITY, "mg": STANDARD_GRAVITY * 1e-3}
_ACCEL_ALIASES = {
    "m/s2": "m/s^2",
    "m/s/s": "m/s^2",
    "mps2": "m/s^2",
    "m_s2": "m/s^2",
    "ms2": "m/s^2",
}
#: K from the slope line and the Gauss-Markov K differing by more than this factor: a warning.
K_DISAGREEMENT = 2.0
#: The Kalibr imu.yaml keys :meth:`ImuNoise.kalibr_yaml` writes.
KALIBR_KEYS = (
    "accelerometer_noise_density",
    "accelerometer_random_walk",
    "gyroscope_noise_density",
    "gyroscope_random_walk",
    "rostopic",
    "update_rate",
)

_DEG = 180.0 / math.pi
#: By sensor and term: (SI unit, the field's unit, factor SI -> field unit).
TERM_UNITS = {
    "gyro": {
        "N": ("rad/sqrt(s)", "deg/sqrt(h)", _DEG * 60.0),
        "B": ("rad/s", "deg/h", _DEG * 3600.0),
        "K": ("rad/s/sqrt(s)", "deg/h/sqrt(h)", _DEG * 3600.0 * 60.0),
    },
    "accel": {
        "N": ("m/s/sqrt(s)", "m/s/sqrt(h)", 60.0),
        "B": ("m/s^2", "mg", 1.0 / (STANDARD_GRAVITY * 1e-3)),
        "K": ("m/s^2/sqrt(s)", "m/s/h/sqrt(h)", 3600.0 * 60.0),
    },
}
_SENSORS = tuple(TERM_UNITS)
#: What N, B, K are called for each sensor.
TERM_DESCRIPTIONS = {
    "gyro": {"N": "angle random walk", "B": "bias instability", "K": "rate random walk"},
    "accel": {
        "N": "velocity random walk",
        "B": "bias instability",
        "K": "acceleration random walk",
    },
}


def normalise_accel_unit(unit: str) -> str:
    """The canonical name of an acceleration unit (m/s^2, g, mg), or InputError."""
    key = str(unit).strip().lower()
    key = _ACCEL_ALIASES.get(key, key)
    if key not in ACCEL_UNITS:
        raise InputError(f"unknown acceleration unit {unit!r}; use one of {', '.join(ACCEL_UNITS)}")
    return key


_RAD = re.compile(r"rad(/s(?![a-z])(\^2)?)?")


def si_units(sensor: str, units: str) -> str:
    """An Allan unit string written for a gyro (rad, rad/s...) in ``sensor``'s SI units:
    the accelerometer's m/s in place of rad (rad/s -> m/s^2, rad/s^2 -> m/s^3)."""
    if sensor == "gyro":
        return units

    def accel(m):
        return {None: "m/s", "/s": "m/s^2", "/s^2": "m/s^3"}[m.group(1)]

    return _RAD.sub(accel, units)


def _check_sensor(sensor):
    if sensor not in _SENSORS:
        raise InputError(f"sensor must be one of {', '.join(_SENSORS)}, got {sensor!r}")
    return sensor


def field_value(sensor: str, term: str, value_si: float | None) -> float | None:
    """``value_si`` of term N, B or K of ``sensor`` in the field's unit (see TERM_UNITS)."""
    if value_si is None:
        return None
    return value_si * TERM_UNITS[_check_sensor(sensor)][term][2]


@dataclass(frozen=True)
class AxisNoise:
    """Allan curve and noise coefficients of one axis.

    ``k_gauss_markov`` is the K (SI) implied by a white noise + Gauss-Markov
    fit (None, with ``k_gauss_markov_note`` saying why, when the fit has no
    drift term); ``warnings`` say where the two K values disagree.
    """

    name: str
    sensor: str
    fs: float
    samples: int
    allan: AllanVariance
    coefficients: NoiseCoefficients
    k_gauss_markov: float | None = None
    gauss_markov_tau_s: float | None = None
    k_gauss_markov_note: str = ""
    warnings: tuple = ()

    def estimate(self, term: str) -> tuple[float | None, str]:
        """(value, how) of N, B or K for an estimator: the resolved value, else its upper bound."""
        t = self.coefficients[term]
        if t.resolved:
            return t.value, "slope line" if term != "B" else "flat region"
        return t.upper_bound, "upper bound"

    def field_units(self) -> dict:
        """N, B, K with intervals or bounds in SI and in the field's units."""
        out = {}
        for term, (si, unit, factor) in TERM_UNITS[self.sensor].items():
            t = self.coefficients[term]

            def conv(v, factor=factor):
                return None if v is None else v * factor

            out[term] = {
                "description": TERM_DESCRIPTIONS[self.sensor][term],
                "resolved": t.resolved,
                "si": {
                    "units": si,
                    "value": t.value,
                    "ci_low": t.ci_low,
                    "ci_high": t.ci_high,
                    "upper_bound": t.upper_bound,
                },
                "field": {
                    "units": unit,
                    "value": conv(t.value),
                    "ci_low": conv(t.ci_low),
                    "ci_high": conv(t.ci_high),
                    "upper_bound": conv(t.upper_bound),
                },
            }
        return out

    def _coefficients_dict(self):
        d = self.coefficients.to_dict()
        for name, t in d["terms"].items():
            t["units"] = si_units(self.sensor, t["units"])
            t["description"] = TERM_DESCRIPTIONS[self.sensor].get(name, t["description"])
        return d

    def to_dict(self) -> dict:
        si, unit, factor = TERM_UNITS[self.sensor]["K"]
        kgm = self.k_gauss_markov
        return {
            "name": self.name,
            "sensor": self.sensor,
            "fs_hz": self.fs,
            "samples": self.samples,
            "allan": self.allan.to_dict(),
            "coefficients": self._coefficients_dict(),
            "summary": self.field_units(),
            "K_gauss_markov": {
                "si": kgm,
                "field": None if kgm is None else kgm * factor,
                "units": [si, unit],
                "tau_s": self.gauss_markov_tau_s,
                "note": self.k_gauss_markov_note,
            },
            "warnings": list(self.warnings),
        }


def _gauss_markov_k(values, fs):
    """(K, tau, note) of a white noise + Gauss-Markov GMWM fit: the driving density
    sigma_b sqrt(2 / tau) of its longest-lived Gauss-Markov term."""
    try:
        model = NoiseSum(components="wn+gm").fit(values, fs=fs)
    except (ModelError, InputError) as exc:
        return None, None, f"white noise + Gauss-Markov fit failed: {exc}"
    gms = [t for t in model.terms_ if t.kind == "gauss-markov" and t.sigma2_ > DROPPED_VARIANCE]
    if not gms:
        return None, None, "the white noise + Gauss-Markov fit has no Gauss-Markov term left"
    gm = max(gms, key=lambda t: t.tau_)
    k = gm.sigma_b_ * math.sqrt(2.0 / gm.tau_)
    return k, gm.tau_, f"white noise + Gauss-Markov (GMWM): tau = {gm.tau_:.4g} s"


def _k_warnings(name, coef, k_gm):
    """Warnings where the slope-line K (or its bound) and the Gauss-Markov K disagree."""
    if k_gm is None:
        return ()
    t = coef["K"]
    if t.resolved and not (1 / K_DISAGREEMENT <= k_gm / t.value <= K_DISAGREEMENT):
        return (
            f"{name}: the Gauss-Markov K {k_gm:.3g} is {k_gm / t.value:.2g} x the slope-line "
            f"K {t.value:.3g} (more than {K_DISAGREEMENT:g}x apart)",
        )
    if not t.resolved and t.upper_bound is not None and k_gm > K_DISAGREEMENT * t.upper_bound:
        return (
            f"{name}: the Gauss-Markov K {k_gm:.3g} is {k_gm / t.upper_bound:.2g} x the "
            f"upper bound {t.upper_bound:.3g} the Allan curve allows",
        )
    return ()


def axis_noise(
    values,
    fs: float,
    *,
    name: str = "x",
    sensor: str = "gyro",
    taus="octave",
    convention: str = "standard",
    gauss_markov: bool = True,
) -> AxisNoise:
    """Allan curve, IEEE 952 coefficients and the Gauss-Markov K of one axis.

    Parameters
    ----------
    values : array_like, shape (n,)
        The axis in SI: rad/s (gyro) or m/s^2 (accel).
    fs : float
        Sample rate in Hz.
    name : str
    sensor : {"gyro", "accel"}
    taus, convention
        As :func:`driftkf.allan_variance`.
    gauss_markov : bool
        Also fit white noise + Gauss-Markov for the K beside the slope line's.

    Returns
    -------
    AxisNoise
        The coefficients equal ``noise_coefficients(allan_variance(values, fs))``.
    """
    _check_sensor(sensor)
    av = allan_variance(values, fs, taus=taus, convention=convention)
    coef = noise_coefficients(av)
    k_gm: float | None = None
    tau: float | None = None
    note = "not computed"
    if gauss_markov:
        k_gm, tau, note = _gauss_markov_k(np.asarray(values, dtype=np.float64), av.fs)
    return AxisNoise(
        name, sensor, av.fs, int(av.n), av, coef, k_gm, tau, note, _k_warnings(name, coef, k_gm)
    )


def imu_noise(columns, fs: float, *, source: str = "", **kwargs) -> ImuNoise:
    """:func:`axis_noise` of every axis of an IMU.

    Parameters
    ----------
    columns : sequence of (name, sensor, values)
        Each axis in SI (rad/s or m/s^2), e.g. ``("gyro_x", "gyro", gx)``.
    fs : float
    source : str
        Where the data came from (for the outputs).
    **kwargs
        Passed to :func:`axis_noise`.
    """
    axes = [axis_noise(v, fs, name=n, sensor=s, **kwargs) for n, s, v in columns]
    if not axes:
        raise InputError("no axis to analyse")
    names = [a.name for a in axes]
    if len(set(names)) != len(names):
        raise InputError(f"axis names must be distinct, got {names}")
    return ImuNoise(axes, source, float(axes[0].fs))


_KALIBR_ENTRY = {
    ("gyro", "N"): ("gyroscope_noise_density", "rad/s/sqrt(Hz)"),
    ("gyro", "K"): ("gyroscope_random_walk", "rad/s^2/sqrt(Hz)"),
    ("accel", "N"): ("accelerometer_noise_density", "m/s^2/sqrt(Hz)"),
    ("accel", "K"): ("accelerometer_random_walk", "m/s^3/sqrt(Hz)"),
}
#: How the Kalibr value of a sensor comes from its axes: the largest, or the mean.
COMBINE = ("worst", "mean")


@dataclass(frozen=True)
class ImuNoise:
    """The :class:`AxisNoise` of every axis of one IMU, and its outputs."""

    axes: list
    source: str = ""
    fs: float = 0.0
    notes: list = field(default_factory=list)

    @property
    def warnings(self) -> list:
        return [w for a in self.axes for w in a.warnings]

    def sensor_axes(self, sensor: str) -> list:
        return [a for a in self.axes if a.sensor == sensor]

    def kalibr(self, combine: str = "worst") -> dict:
        """Kalibr's four densities (SI; None for a sensor without axes) and how each was made.

        ``combine``: ``worst`` takes the largest axis (the conservative choice for an
        estimator), ``mean`` the mean (as allan_variance_ros). Each axis gives its resolved
        value or, unresolved, its upper bound.
        """
        if combine not in COMBINE:
            raise InputError(f"combine must be one of {', '.join(COMBINE)}, got {combine!r}")
        out: dict[str, float | None] = {}
        how: dict[str, str] = {}
        for (sensor, term), (key, _unit) in _KALIBR_ENTRY.items():
            axes = self.sensor_axes(sensor)
            est = [(a.name, *a.estimate(term)) for a in axes]
            vals = [v for _, v, _ in est if v is not None]
            if not axes or len(vals) < len(axes):
                out[key] = None
                how[key] = "no data" if not axes else "an axis has neither value nor bound"
                continue
            out[key] = max(vals) if combine == "worst" else float(np.mean(vals))
            how[key] = f"{combine} of " + ", ".join(f"{n} ({h})" for n, _, h in est)
        return {"values": out, "how": how}

    def kalibr_yaml(
        self, *, rostopic: str = "/imu0", update_rate: float | None = None, combine="worst"
    ) -> str:
        """A complete Kalibr ``imu.yaml`` (the keys of :data:`KALIBR_KEYS`), hand-written YAML.

        A sensor without data (no accelerometer columns) keeps its two lines commented out.
        """
        k = self.kalibr(combine)
        rate = self.fs if update_rate is None else float(update_rate)
        lines = [
            f"# driftkf allan: IMU noise of {self.source or 'the input'} "
            f"({self.axes[0].samples} samples at {self.fs:g} Hz)",
            "# Kalibr IMU noise model (ethz-asl/kalibr wiki 'IMU Noise Model'): continuous-time",
            "# densities. N from the -1/2 slope line, K from the +1/2 slope line, or their",
            "# upper bounds where the Allan curve has no such region.",
        ]
        for (sensor, _term), (key, unit) in _KALIBR_ENTRY.items():
            v = k["values"][key]
            lines.append(f"# {key}: {k['how'][key]}")
            if v is None:
                lines.append(f"#{key}: <{unit}>  # no {sensor} data given")
            else:
                lines.append(f"{key}: {_yaml_float(v)}  # {unit}")
        lines.append(f"rostopic: {_yaml_string(rostopic)}")
        lines.append(f"update_rate: {_yaml_float(rate)}  # Hz")
        lines += [f"# WARNING: {w}" for w in self.warnings]
        return "\n".join(lines) + "\n"

    def summary_text(self) -> str:
        """The allan_variance_ros-style summary: per axis N, B, K in SI and the field's units."""
        lines = [
            f"{self.source}: {self.axes[0].samples} samples at {self.fs:g} Hz "
            "(overlapping Allan deviation; 95% chi-square intervals; '<' an upper bound)"
        ]
        for a in self.axes:
            lines.append(f"{a.name} ({a.sensor}):")
            for term, row in a.field_units().items():
                lines.append(f"  {term} {row['description']:<20} " + _fmt_row(row))
            if a.k_gauss_markov is not None:
                f = field_value(a.sensor, "K", a.k_gauss_markov)
                si, unit, _ = TERM_UNITS[a.sensor]["K"]
                lines.append(
                    f"  K from Gauss-Markov     {a.k_gauss_markov:.4g} {si} = {f:.4g} {unit}"
                    f"  ({a.k_gauss_markov_note})"
                )
            else:
                lines.append(f"  K from Gauss-Markov     -  ({a.k_gauss_markov_note})")
        lines += [f"WARNING: {w}" for w in self.warnings]
        return "\n".join(lines)

    def to_dict(self) -> dict:
        return {
            "source": self.source,
            "fs_hz": self.fs,
            "axes": {a.name: a.to_dict() for a in self.axes},
            "kalibr": {c: self.kalibr(c) for c in COMBINE},
            "warnings": self.warnings,
        }


def _fmt_row(row):
    def one(d):
        if row["resolved"]:
            return f"{d['value']:.4g} [{d['ci_low']:.4g}, {d['ci_high']:.4g}] {d['units']}"
        if d["upper_bound"] is None:
            return f"- {d['units']}"
        return f"< {d['upper_bound']:.4g} {d['units']}"

    return f"{one(row['si'])} = {one(row['field'])}"


# ----------------------------------------------------------------------------------------------
# reading a whole IMU from a file
# ----------------------------------------------------------------------------------------------
def parse_columns(text: str | None, what: str) -> list | None:
    """``"0,1,2"`` or ``"gx,gy,gz"`` -> list of int or str; None stays None."""
    if text is None:
        return None
    items = [c.strip() for c in str(text).split(",") if c.strip()]
    if not items:
        raise InputError(f"{what}: give a comma-separated list of columns")
    return [int(c) if c.lstrip("-").isdigit() else c for c in items]


def default_columns(ncol: int, path: str) -> tuple[list, list]:
    """Gyro and accelerometer columns of a record with ``ncol`` columns: 3 -> gyro x, y, z;
    6 -> gyro x, y, z then accel x, y, z."""
    if ncol == 3:
        return [0, 1, 2], []
    if ncol == 6:
        return [0, 1, 2], [3, 4, 5]
    raise InputError(
        f"{path} has {ncol} column{'s' if ncol != 1 else ''}; a whole IMU is 3 columns (gyro "
        "x, y, z) or 6 (gyro x, y, z, then accel x, y, z): give --gyro-columns/"
        "--accel-columns, or --column K for one series"
    )


def _npy_table(path):
    try:
        arr = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:  # EOFError: an empty or cut file
        raise InputError(f"{path} is not a readable .npy file: {exc or 'empty'}") from None
    if arr.ndim != 2 or arr.dtype.kind not in "iuf":
        raise InputError(f"{path} has shape {arr.shape} ({arr.dtype}); a whole IMU is 2-D numeric")
    return arr


def _pick(arr, col, path):
    if not isinstance(col, int) or not -arr.shape[1] <= col < arr.shape[1]:
        raise InputError(f"{path} has {arr.shape[1]} columns; column {col!r} does not exist")
    return arr[:, col]


def _csv_columns(path):
    """Number of columns of a CSV file (its first data row), reading it once."""
    try:
        _load_csv(path, None)
    except InputError as exc:
        m = re.search(r"has (\d+) columns;", str(exc))
        if m is None:
            raise
        return int(m.group(1))
    return 1


def column_count(path, key: str | None = None) -> int | None:
    """Number of columns of a series file (1 for a 1-D array; an .npz with a 2-D ``gyro`` or an
    ``accel`` array counts as 2), None when it is not such a file or cannot be read (the
    series reader then says what is wrong)."""
    ext = os.path.splitext(path)[1].lower()
    if not os.path.isfile(path):
        return None
    if ext == ".npy":
        try:
            arr = np.load(path, allow_pickle=False, mmap_mode="r")
        except (ValueError, OSError, EOFError):
            return None  # the series reader says what is wrong
        return 1 if arr.ndim != 2 else int(arr.shape[1])
    if ext == ".npz":
        try:
            with np.load(path, allow_pickle=False) as npz:
                if key is not None or "gyro" not in npz.files:
                    return None
                multi = npz["gyro"].ndim == 2 or "accel" in npz.files
                return 2 if multi else 1
        except (ValueError, OSError, EOFError):
            return None
    if ext in (".csv", ".txt"):
        try:
            return _csv_columns(path)
        except InputError:
            return None
    return None


def _npz_meta(npz, name):
    return npz[name].item() if name in npz.files and npz[name].shape == () else None


def _file_axes(path, gyro_columns, accel_columns):
    """[(sensor, raw values)] of the IMU file and its metadata (fs, units by sensor)."""
    ext = os.path.splitext(path)[1].lower()
    if ext == ".npz":
        try:
            npz = np.load(path, allow_pickle=False)
        except (ValueError, OSError, EOFError) as exc:
            raise InputError(f"{path} is not a readable .npz file: {exc or 'empty'}") from None
        with npz:
            if "gyro" not in npz.files:
                raise InputError(f"{path} has no 'gyro' array (it has {', '.join(npz.files)})")
            out = []
            for sensor, cols in (("gyro", gyro_columns), ("accel", accel_columns)):
                if sensor not in npz.files:
                    continue
                arr = np.atleast_2d(npz[sensor].T).T
                for c in range(arr.shape[1]) if cols is None else cols:
                    out.append((sensor, _pick(arr, c, f"{path}[{sensor}]")))
            meta = {
                "fs": _npz_meta(npz, "fs"),
                "gyro": _npz_meta(npz, "gyro_units"),
                "accel": _npz_meta(npz, "accel_units"),
            }
        return out, meta
    if ext not in (".npy", ".csv", ".txt"):
        raise InputError(
            f"unknown file type {ext or '(none)'!r} for {path}; use .npy, .npz or .csv"
        )
    table = _npy_table(path) if ext == ".npy" else None
    if gyro_columns is None and accel_columns is None:
        ncol = table.shape[1] if table is not None else _csv_columns(path)
        gyro_columns, accel_columns = default_columns(ncol, path)
    out = []
    for sensor, cols in (("gyro", gyro_columns or []), ("accel", accel_columns or [])):
        for c in cols:
            raw = _pick(table, c, path) if table is not None else _load_csv(path, c)[0]
            out.append((sensor, raw))
    return out, {"fs": None, "gyro": None, "accel": None}


def _resolve(given, declared, what, path):
    if given is not None and declared is not None and str(given) != str(declared):
        raise InputError(f"{what} {given} disagrees with the file's {declared!r}")
    value = given if given is not None else declared
    if value is None:
        raise InputError(
            f"{path} does not declare its {what}; give it with --{what.replace(' ', '-')}"
        )
    return value


def load_imu_file(
    path,
    *,
    fs: float | None = None,
    units: str | None = None,
    accel_units: str | None = None,
    gyro_columns: list | None = None,
    accel_columns: list | None = None,
) -> tuple[list, float]:
    """The axes of a whole IMU from a .npy/.csv file (columns) or .npz (``gyro``/``accel``).

    Parameters
    ----------
    path : str
    fs : float, optional
        Hz; required when the file has none.
    units, accel_units : str, optional
        Gyro (rad/s, deg/s, ...) and accelerometer (m/s^2, g, mg) units, when the
        file does not declare them (an .npz's ``gyro_units``/``accel_units``).
    gyro_columns, accel_columns : list of int or str, optional
        Column indices (or CSV header names); default by the column count
        (:func:`default_columns`). For .npz: indices into ``gyro``/``accel`` (default all).

    Returns
    -------
    columns : list of (name, sensor, values in SI)
        Names ``gyro_x``, ``gyro_y``, ... in the order given.
    fs : float

    Raises
    ------
    InputError
        Wrong column count, unknown unit, missing rate or units, bad values.
    FileNotFoundError
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no such file: {path}")
    raw, meta = _file_axes(path, gyro_columns, accel_columns)
    if not raw:
        raise InputError(f"{path}: no gyro or accelerometer column selected")
    file_fs = meta["fs"]
    if fs is not None and file_fs is not None and not math.isclose(float(fs), float(file_fs)):
        raise InputError(f"--fs {fs} disagrees with the file's fs = {file_fs}")
    rate = check_fs(fs if fs is not None else file_fs, source=path) if (fs or file_fs) else None
    if rate is None:
        raise InputError(f"{path} has no sample rate; give it with --fs HZ")
    gyro_unit = accel_unit = None
    if any(s == "gyro" for s, _ in raw):
        declared = None if meta["gyro"] is None else normalise_rate_unit(meta["gyro"])
        given = None if units is None else normalise_rate_unit(units)
        gyro_unit = _resolve(given, declared, "units", path)
    if any(s == "accel" for s, _ in raw):
        declared = None if meta["accel"] is None else normalise_accel_unit(meta["accel"])
        given = None if accel_units is None else normalise_accel_unit(accel_units)
        accel_unit = _resolve(given, declared, "accel units", path)
    columns, counts = [], {"gyro": 0, "accel": 0}
    for sensor, values in raw:
        i = counts[sensor]
        counts[sensor] += 1
        name = f"{sensor}_{AXES[i]}" if i < len(AXES) else f"{sensor}_{i}"
        v = check_series(values, name=f"{path} {name}")
        si = to_rad_s(v, gyro_unit) if sensor == "gyro" else v * ACCEL_UNITS[str(accel_unit)]
        columns.append((name, sensor, si))
    return columns, rate


AXES = "xyz"


def load_imu_log(path, *, segment="auto", imu: str | None = None) -> tuple[list, float, str]:
    """The gyro and accelerometer axes of one IMU of a log, on a still segment.

    Parameters
    ----------
    path : str
        DataFlash, tlog or ULog file.
    segment : "auto" or "T0:T1"
        The longest detected still segment, or the interval given (seconds).
    imu : str, optional
        Sensor name as ``driftkf inspect`` lists it (``IMU[0]``, ``IMU2``); default the first.

    Returns
    -------
    columns : list of (channel name, sensor, values in SI)
    fs : float
        The gyro's nominal rate.
    source : str
        ``path`` with the IMU and the segment.
    """
    log = load_log_input(os.fspath(path))
    names = [i.name for i in log.imus]
    if imu is None:
        chosen = log.imus[0]
    else:
        match = [i for i in log.imus if i.name == imu]
        if not match:
            raise InputError(f"no IMU {imu!r} in {path}; IMUs: {', '.join(names)}")
        chosen = match[0]
    seg, _how = _segment_for(log, parse_segment(segment))
    columns, fs = [], None
    for sensor, chans in (("gyro", chosen.gyro), ("accel", chosen.accel)):
        for ch in chans:
            values, _t = _samples(ch, seg)
            if values.size < 2:
                raise ModelError(
                    f"{ch.name}: no samples in the segment {seg[0]:.1f}-{seg[1]:.1f} s"
                )
            rate = nominal_fs(ch)
            if fs is None:
                fs = rate
            elif not math.isclose(rate, fs, rel_tol=1e-3):
                raise InputError(
                    f"{ch.name} runs at {rate:.6g} Hz, the IMU's gyro at {fs:.6g} Hz: one rate "
                    "per IMU is needed"
                )
            columns.append((ch.name, sensor, values))
    if fs is None:
        raise InputError(f"{path}: {chosen.name} has no gyro or accelerometer channel")
    source = f"{path} {chosen.name} still {seg[0]:.2f}-{seg[1]:.2f} s"
    return columns, fs, source

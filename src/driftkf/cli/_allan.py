"""``driftkf allan``: Allan deviation, Haar wavelet variance and IEEE 952 noise coefficients.

One series (``--column K``, a 1-D file), or a whole IMU in one call (:mod:`driftkf.imu_allan`):
every gyro and accelerometer axis of a multi-column ``.npy``/``.csv``, of an ``.npz`` with
``gyro``/``accel`` arrays, or of one IMU of a log on its still segment.
"""

import math
import os

import numpy as np

from .._errors import InputError
from .._figures import new_figure, save_png
from .._output import atomic_path, atomic_write_text, check_output
from ..allan import plot_allan, wavelet_variance
from ..imu_allan import (
    ACCEL_UNITS,
    COMBINE,
    TERM_DESCRIPTIONS,
    TERM_UNITS,
    axis_noise,
    column_count,
    field_value,
    imu_noise,
    load_imu_file,
    load_imu_log,
    normalise_accel_unit,
    parse_columns,
    si_units,
)
from ..series import load_series
from ._common import add_series_arguments, print_json, series_from_args
from ._fit_log import is_log_file

NAME = "allan"
HELP = (
    "overlapping Allan deviation with confidence intervals and the IEEE 952 noise "
    "coefficients (Q, N, B, K, R) of one series, or of every gyro and accelerometer "
    "axis of an IMU with a Kalibr imu.yaml"
)


def _imu_arguments(parser):
    g = parser.add_argument_group(
        "whole IMU (a multi-column .npy/.csv, an .npz with gyro/accel arrays, or a log)"
    )
    g.add_argument(
        "--gyro-columns",
        metavar="LIST",
        help="gyro columns, e.g. 0,1,2 or CSV names (default: 3 or 6 columns -> 0,1,2)",
    )
    g.add_argument(
        "--accel-columns",
        metavar="LIST",
        help="accelerometer columns, e.g. 3,4,5 (default: 6 columns -> 3,4,5)",
    )
    g.add_argument(
        "--accel-units",
        metavar="UNIT",
        help=f"accelerometer units ({', '.join(ACCEL_UNITS)}), when the file has none",
    )
    g.add_argument(
        "--sensor",
        choices=("gyro", "accel"),
        default="gyro",
        help="one series (--column): a gyro (default) or an accelerometer axis",
    )
    g.add_argument("--imu", metavar="NAME", help="log input: the IMU (default the first)")
    g.add_argument(
        "--segment",
        default="auto",
        metavar="auto|T0:T1",
        help="log input: still interval in s (default the longest detected)",
    )
    g.add_argument("--kalibr", metavar="FILE", help="write a complete Kalibr imu.yaml")
    g.add_argument("--rostopic", default="/imu0", help="Kalibr rostopic (default /imu0)")
    g.add_argument(
        "--update-rate", type=float, metavar="HZ", help="Kalibr update_rate (default the data's)"
    )
    g.add_argument(
        "--combine",
        choices=COMBINE,
        default="worst",
        help="Kalibr value from the axes: worst (largest, default) or mean (as allan_variance_ros)",
    )
    g.add_argument(
        "--no-gauss-markov",
        action="store_true",
        help="skip the white noise + Gauss-Markov fit giving the K beside the slope line's",
    )


def add_arguments(parser):
    add_series_arguments(
        parser,
        input_help="series file (.npy, .npz, .csv), a multi-column IMU record, or a log "
        "(.bin, .log, .tlog, .ulg: one IMU on its still segment)",
    )
    _imu_arguments(parser)
    parser.add_argument(
        "--taus",
        choices=("octave", "all"),
        default="octave",
        help="cluster times: powers of two (default) or every multiple of 1/fs",
    )
    parser.add_argument(
        "--convention",
        choices=("standard", "avar-r"),
        default="standard",
        help="estimator: standard (all N-2m+1 pairs) or avar-r (as the R avar package)",
    )
    parser.add_argument(
        "--wavelet", action="store_true", help="also compute the Haar wavelet variance"
    )
    parser.add_argument(
        "--robust",
        action="store_true",
        help="robust (biweight) wavelet variance; implies --wavelet",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--plot", metavar="FILE", help="write a log-log PNG with the fitted lines")
    parser.add_argument(
        "--force", action="store_true", help="overwrite the --plot and --kalibr files"
    )


def _fmt(v):
    return "-" if v is None else f"{v:.4g}"


def _whole_imu(args):
    """Whether INPUT is read as a whole IMU (see the module docstring)."""
    if args.gyro_columns or args.accel_columns:
        return True
    if args.column is not None:
        return False
    if is_log_file(args.input):
        return True
    n = column_count(args.input, args.key)
    return n is not None and n > 1


def run(args):
    if args.plot:
        check_output(args.plot, inputs=[args.input], force=args.force)  # before the work
    if args.kalibr:
        check_output(args.kalibr, inputs=[args.input], force=args.force)
    if _whole_imu(args):
        if getattr(args, "average", 1) != 1:
            raise InputError("--average is for one series (--column K), not a whole IMU")
        return run_imu(args)
    if args.kalibr:
        raise InputError("--kalibr needs a whole IMU (several columns or a log), not one series")
    if args.sensor == "accel":
        return run_one_accel(args)
    s = series_from_args(args)
    return _report_one(args, s.values, s.fs, s.source, "gyro")


def _accel_series(args):
    """(values in m/s^2, fs, source) of one accelerometer column."""
    column = args.column
    if column is not None and column.lstrip("-").isdigit():
        column = int(column)
    if os.path.splitext(args.input)[1].lower() == ".npz":
        cols, fs = load_imu_file(
            args.input,
            fs=args.fs,
            accel_units=args.accel_units or args.units,
            gyro_columns=[],
            accel_columns=[0 if column is None else column],
        )
        return cols[0][2], fs, f"{args.input}[accel][{column or 0}]"
    unit = args.accel_units or args.units
    if unit is None:
        raise InputError(
            f"{args.input} does not declare its units; give them with --accel-units (m/s^2, g, mg)"
        )
    factor = ACCEL_UNITS[normalise_accel_unit(unit)]
    # the reader converts rate units; 'rad/s' (factor 1) keeps the file's numbers
    s = load_series(args.input, column=column, key=args.key, fs=args.fs, units="rad/s")
    return s.values * factor, s.fs, s.source


def run_one_accel(args):
    values, fs, source = _accel_series(args)
    return _report_one(args, values, fs, source, "accel")


def _report_one(args, values, fs, source, sensor):
    """The single-series output (text or JSON), for a gyro or an accelerometer axis."""
    axis = axis_noise(
        values,
        fs,
        name=source,
        sensor=sensor,
        taus=args.taus,
        convention=args.convention,
        gauss_markov=not args.no_gauss_markov,
    )
    wv = None
    if args.wavelet or args.robust:
        wv = wavelet_variance(values, fs, robust=args.robust)
    if args.plot:
        plot_allan(
            axis.allan,
            args.plot,
            coefficients=axis.coefficients,
            force=args.force,
            title=f"Allan deviation of {source}",
        )
    if args.json:
        out = {
            "source": source,
            "fs_hz": fs,
            "samples": int(np.size(values)),
            **axis.to_dict(),
        }
        out.pop("name")
        if wv is not None:
            out["wavelet_variance"] = wv.to_dict()
        if args.plot:
            out["plot"] = args.plot
        print_json(out)
        return 0
    _print_one(args, axis, source, wv)
    return 0


def _print_one(args, axis, source, wv):
    av, coef, sensor = axis.allan, axis.coefficients, axis.sensor
    unit = si_units(sensor, "rad/s")
    print(
        f"{source}: {axis.samples} samples at {axis.fs:g} Hz, {unit} "
        f"(overlapping Allan deviation, {args.convention}, "
        f"{100 * (1 - av.alpha):.1f}% chi-square interval)"
    )
    print(f"{'tau_s':>10} {'adev':>12} {'ci_low':>12} {'ci_high':>12} {'edf':>10}  noise")
    for i in range(av.taus.size):
        print(
            f"{av.taus[i]:>10.4g} {av.adev[i]:>12.5g} {math.sqrt(av.ci_low[i]):>12.5g} "
            f"{math.sqrt(av.ci_high[i]):>12.5g} {av.edf[i]:>10.4g}  {av.noise[i]}"
        )
    print(
        f"\nIEEE 952 noise coefficients (slope method; {100 * coef.level:g}% chi-square "
        "intervals; unresolved terms as upper bounds):"
    )
    for name, t in coef.terms.items():
        region = (
            f"tau {t.tau_range[0]:g}..{t.tau_range[1]:g} s ({t.n_points} points)"
            if t.tau_range
            else ""
        )
        if t.resolved:
            est = f"{_fmt(t.value):>10} [{_fmt(t.ci_low)}, {_fmt(t.ci_high)}]"
        else:
            est = f"{'< ' + _fmt(t.upper_bound):>10} (upper bound: {t.note})"
        desc = TERM_DESCRIPTIONS[sensor].get(name, t.description)
        print(f"  {name} {desc:<24} {est} {si_units(sensor, t.units)}  {region}".rstrip())
    print(f"\nin the units of the field ({'gyro' if sensor == 'gyro' else 'accelerometer'}):")
    for name, row in axis.field_units().items():
        print(f"  {name} {row['description']:<24} {_fmt_field(row['field'], row['resolved'])}")
    k_gm = axis.k_gauss_markov
    if k_gm is not None:
        si, field_unit, _ = TERM_UNITS[sensor]["K"]
        print(
            f"  K from Gauss-Markov      {k_gm:.4g} {si} = "
            f"{field_value(sensor, 'K', k_gm):.4g} {field_unit}  ({axis.k_gauss_markov_note})"
        )
    elif not args.no_gauss_markov:
        print(f"  K from Gauss-Markov      -  ({axis.k_gauss_markov_note})")
    for w in axis.warnings:
        print(f"WARNING: {w}")
    if wv is not None:
        print(f"\nHaar wavelet variance ({'robust' if wv.robust else 'classical'}), ({unit})^2:")
        print(f"{'scale_s':>10} {'wv':>12} {'ci_low':>12} {'ci_high':>12}")
        for i in range(wv.levels.size):
            print(
                f"{wv.scales[i]:>10.4g} {wv.variance[i]:>12.5g} {wv.ci_low[i]:>12.5g} "
                f"{wv.ci_high[i]:>12.5g}"
            )
    if args.plot:
        print(f"\nplot written to {args.plot}")


def _fmt_field(d, resolved):
    if resolved:
        return f"{_fmt(d['value'])} [{_fmt(d['ci_low'])}, {_fmt(d['ci_high'])}] {d['units']}"
    return f"< {_fmt(d['upper_bound'])} {d['units']} (upper bound)"


def run_imu(args):
    """Every axis of a whole IMU: the summary (or JSON) and, with --kalibr, imu.yaml."""
    if args.wavelet or args.robust:
        raise InputError("--wavelet/--robust take one series (--column K), not a whole IMU")
    if is_log_file(args.input):
        if args.gyro_columns or args.accel_columns:
            raise InputError("--gyro-columns/--accel-columns are for .npy/.npz/.csv input")
        columns, fs, source = load_imu_log(args.input, segment=args.segment, imu=args.imu)
    else:
        columns, fs = load_imu_file(
            args.input,
            fs=args.fs,
            units=args.units,
            accel_units=args.accel_units,
            gyro_columns=parse_columns(args.gyro_columns, "--gyro-columns"),
            accel_columns=parse_columns(args.accel_columns, "--accel-columns"),
        )
        source = args.input
    result = imu_noise(
        columns,
        fs,
        source=source,
        taus=args.taus,
        convention=args.convention,
        gauss_markov=not args.no_gauss_markov,
    )
    if args.plot:
        _plot_imu(result, args)
    if args.kalibr:
        text = result.kalibr_yaml(
            rostopic=args.rostopic, update_rate=args.update_rate, combine=args.combine
        )
        atomic_write_text(args.kalibr, text, force=args.force, inputs=[args.input])
    if args.json:
        out = result.to_dict()
        if args.kalibr:
            out["kalibr_file"] = args.kalibr
        print_json(out)
        return 0
    print(result.summary_text())
    if args.kalibr:
        print(f"\nKalibr imu.yaml ({args.combine} of the axes) written to {args.kalibr}")
    return 0


def _plot_imu(result, args):
    """One log-log panel per sensor with every axis's Allan deviation (atomic PNG)."""
    sensors = [s for s in ("gyro", "accel") if result.sensor_axes(s)]
    fig, axes = new_figure(
        1, len(sensors), width=6.0 * len(sensors), row_height=4.5, title=result.source
    )
    for ax, sensor in zip(axes[0], sensors, strict=True):
        for a in result.sensor_axes(sensor):
            ax.loglog(a.allan.taus, a.allan.adev, marker=".", label=a.name)
        ax.set_xlabel("cluster time tau (s)")
        ax.set_ylabel(f"Allan deviation ({si_units(sensor, 'rad/s')})")
        ax.set_title("gyroscope" if sensor == "gyro" else "accelerometer")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    with atomic_path(args.plot, force=args.force) as tmp:
        save_png(fig, tmp, dpi=110)

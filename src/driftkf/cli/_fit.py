"""``driftkf fit``: fit a drift model to one gyro series and save it as JSON.

``METHODS`` maps a ``--method`` name to a function ``(args) -> unfitted model``;
other modules add their methods to it (and their options with
``MODEL_ARGUMENTS``, a list of functions ``(parser) -> None``).
"""

from __future__ import annotations

import math

from .._errors import InputError, ModelError
from .._output import check_output, sha256_file
from ..exports import _field_text, noise_densities
from ..imu_allan import axis_noise, column_count, load_imu_file, parse_columns
from ..models import ARIMADrift, WaveletARDrift
from ..models._modelset import ModelSet
from ._common import add_series_arguments, print_json, series_from_args
from ._fit_log import add_log_arguments, is_log_file, run_log_fit, run_pool_fit
from ._noise_methods import NOISE_METHODS

NAME = "fit"
HELP = (
    "fit a drift model (arima, wavelet-ar, gm, gmwm, noise) to one gyro series and save it as JSON"
)


def parse_order(text):
    """``auto`` or ``p,d,q``."""
    if text is None or text == "auto":
        return "auto"
    try:
        p, d, q = (int(v) for v in text.split(","))
    except ValueError:
        raise InputError(
            f"--order must be 'auto' or p,d,q (three integers), got {text!r}"
        ) from None
    return (p, d, q)


def _ar_order(text):
    if text == "auto":
        return "auto"
    try:
        return int(text)
    except ValueError:
        raise InputError(f"--ar-order must be an integer or 'auto', got {text!r}") from None


def build_arima(args):
    return ARIMADrift(
        order=parse_order(args.order),
        max_ar=args.max_ar,
        criterion=args.criterion,
        method=args.ar_method,
        average=getattr(args, "average", 1),
    )


def build_wavelet_ar(args, protocol=None):
    return WaveletARDrift(
        wavelet=args.wavelet,
        level=args.level,
        ar_order=_ar_order(args.ar_order),
        protocol=protocol or args.protocol,
        window=args.window,
        mode=args.mode,
        max_ar=args.max_ar,
        criterion=args.criterion,
        method=args.ar_method,
        average=getattr(args, "average", 1),
    )


#: --method name -> function(args) building an unfitted model.
METHODS = {
    "arima": build_arima,
    "wavelet-ar": build_wavelet_ar,
}


def _arima_and_wavelet_arguments(parser):
    g = parser.add_argument_group("ARIMA (--method arima)")
    g.add_argument(
        "--order",
        default="auto",
        help="'auto' (d by ADF/KPSS, p by the criterion) or p,d,q (default: auto)",
    )
    g = parser.add_argument_group("AR fitting (arima and wavelet-ar)")
    g.add_argument(
        "--max-ar", type=int, default=20, metavar="P", help="largest AR order tried (default 20)"
    )
    g.add_argument("--criterion", choices=["aic", "bic"], default="aic")
    g.add_argument(
        "--ar-method",
        choices=["ols", "yule-walker", "burg"],
        default="ols",
        help="pure-AR estimator (default ols)",
    )
    g = parser.add_argument_group("wavelet-AR (--method wavelet-ar)")
    g.add_argument("--wavelet", default="db3", help="PyWavelets wavelet (default db3)")
    g.add_argument("--level", type=int, default=4, help="decomposition levels (default 4)")
    g.add_argument("--ar-order", default="3", help="AR order per part or 'auto' (default 3)")
    g.add_argument("--window", type=int, help="causal window in steps (default 32 * 2**level)")
    g.add_argument(
        "--mode", default="symmetric", help="PyWavelets extension mode (default symmetric)"
    )


#: Functions adding model options to a parser (fit and evaluate share them).
MODEL_ARGUMENTS = [_arima_and_wavelet_arguments]

# the classical gyro noise models: gm, gmwm, noise
from ._noise_methods import add_noise_arguments  # noqa: E402

METHODS.update(NOISE_METHODS)
MODEL_ARGUMENTS.append(add_noise_arguments)


def add_model_arguments(parser):
    for add in MODEL_ARGUMENTS:
        add(parser)


def add_arguments(parser):
    add_series_arguments(
        parser,
        input_help="series file (.npy, .npz, .csv: one model) or a log "
        "(DataFlash .bin/.log, .tlog, .ulg: one model per gyro channel)",
    )
    # A MAVLink log INPUT fits one model per gyro channel (driftkf.fit_log).

    add_log_arguments(parser)
    parser.add_argument(
        "--method",
        metavar="NAME",
        help="model: " + ", ".join(sorted(METHODS)) + " (required for a series "
        "INPUT; for logs see --pool)",
    )
    parser.add_argument(
        "--protocol",
        choices=["causal", "whole-record"],
        default="causal",
        help="wavelet-ar forecast protocol (default causal)",
    )
    add_model_arguments(parser)
    g = parser.add_argument_group(
        "whole IMU (--method gm|gmwm|noise on a multi-column .npy/.csv or gyro/accel .npz)"
    )
    g.add_argument("--gyro-columns", metavar="LIST", help="gyro columns (default 3/6 cols: 0,1,2)")
    g.add_argument(
        "--accel-columns", metavar="LIST", help="accelerometer columns (default 6 cols: 3,4,5)"
    )
    g.add_argument("--accel-units", metavar="UNIT", help="accelerometer units (m/s^2, g, mg)")
    parser.add_argument("-o", "--output", required=True, help="model JSON file to write")
    parser.add_argument("--force", action="store_true", help="overwrite an existing output")
    parser.add_argument(
        "--json", action="store_true", help="print the model JSON instead of a summary"
    )


def build_model(args):
    if args.method not in METHODS:
        raise InputError(f"unknown --method {args.method!r}; known: {', '.join(sorted(METHODS))}")
    return METHODS[args.method](args)


def run(args):
    # before any fitting: the model file must not replace an input
    check_output(args.output, inputs=[args.input, *(args.more_logs or [])], force=args.force)
    if args.pool or args.more_logs:
        return run_pool_fit(args)
    if is_log_file(args.input):
        return run_log_fit(args)
    if args.method is None:
        raise InputError("--method is required for a series INPUT")
    if _is_whole_imu(args):
        return run_imu_fit(args)
    model = build_model(args)
    # the model averages the raw series itself, so it records its own step average / fs
    series = series_from_args(args, average=1)
    model.fit(series.values, fs=series.fs)
    model.save(args.output, force=args.force)
    if args.json:
        print_json(model.to_dict())
    else:
        print(model.summary())
        field = _field_units_line(model)
        if field:
            print(field)
        print(f"wrote {args.output}")
    return 0


def _field_units_line(model):
    """N and K of a noise model in deg/sqrt(h) and deg/h/sqrt(h) (the export's densities), and
    each Gauss-Markov term's sigma_b in deg/h; "" for other models."""
    try:
        dens = noise_densities(model)
    except ModelError:
        return ""
    text = f"  in the field's units: {_field_text('gyro', dens.N, dens.K)}"
    gms = [t for t in getattr(model, "terms_", [model]) if t.kind == "gauss-markov"]
    for t in gms:
        sigma_b_deg_h = math.degrees(t.sigma_b_) * 3600.0
        text += f"; Gauss-Markov tau {t.tau_:.4g} s, sigma_b {sigma_b_deg_h:.4g} deg/h"
    return text


def _is_whole_imu(args):
    if args.gyro_columns or args.accel_columns:
        return True
    if args.column is not None:
        return False
    n = column_count(args.input, args.key)
    return n is not None and n > 1


def run_imu_fit(args):
    """One noise model per gyro and accelerometer axis, with each axis's Allan N and K
    recorded beside it (``driftkf export`` takes them by default), as a driftkf-models file."""
    if args.method not in NOISE_METHODS:
        raise InputError(
            f"a whole IMU is fitted with --method {'|'.join(NOISE_METHODS)} (noise models "
            f"that export to Kalibr/EKF parameters), not {args.method!r}; or pick one "
            "series with --column K"
        )
    if getattr(args, "average", 1) != 1:
        raise InputError("--average is for one series; a whole IMU is fitted at its own rate")
    columns, fs = load_imu_file(
        args.input,
        fs=args.fs,
        units=args.units,
        accel_units=args.accel_units,
        gyro_columns=parse_columns(args.gyro_columns, "--gyro-columns"),
        accel_columns=parse_columns(args.accel_columns, "--accel-columns"),
    )
    models, sensors, allan = {}, {}, {}
    for name, sensor, values in columns:
        models[name] = build_model(args).fit(values, fs=fs)
        sensors[name] = sensor
        axis = axis_noise(values, fs, name=name, sensor=sensor, gauss_markov=False)
        (n, n_how), (k, k_how) = axis.estimate("N"), axis.estimate("K")
        if n is not None and k is not None:
            allan[name] = {"N": n, "N_how": n_how, "K": k, "K_how": k_how}
    provenance = {
        "source": args.input,
        "sha256": sha256_file(args.input),
        "method": args.method,
        "fs_hz": fs,
        "sensors": sensors,
        "units": {"gyro": "rad/s", "accel": "m/s^2"},
        "allan": allan,
    }
    ModelSet(models, provenance).save(args.output, force=args.force)
    print(f"{args.input}: {len(models)} axes at {fs:g} Hz, method {args.method}")
    for name, m in models.items():
        a = allan.get(name)
        extra = f"  Allan N {a['N']:.4g} ({a['N_how']}), K {a['K']:.4g} ({a['K_how']})" if a else ""
        print(f"  {name:<8} {m.kind:<10}{extra}")
        for w in m.warnings_:
            print(f"    WARNING: {w}")
    print(f"wrote {args.output}")
    return 0

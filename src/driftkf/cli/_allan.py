"""``driftkf allan``: Allan deviation, Haar wavelet variance and IEEE 952 noise coefficients."""

import math

from .._output import check_output
from ..allan import allan_variance, noise_coefficients, plot_allan, wavelet_variance
from ._common import add_series_arguments, print_json, series_from_args

NAME = "allan"
HELP = (
    "overlapping Allan deviation with confidence intervals and the IEEE 952 noise "
    "coefficients (Q, N, B, K, R) of one gyro series"
)


def add_arguments(parser):
    add_series_arguments(parser)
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
    parser.add_argument("--force", action="store_true", help="overwrite the --plot file")


def _fmt(v):
    return "-" if v is None else f"{v:.4g}"


def run(args):
    if args.plot:
        check_output(args.plot, inputs=[args.input], force=args.force)  # before the work
    s = series_from_args(args)
    av = allan_variance(s.values, s.fs, taus=args.taus, convention=args.convention)
    coef = noise_coefficients(av)
    wv = None
    if args.wavelet or args.robust:
        wv = wavelet_variance(s.values, s.fs, robust=args.robust)
    if args.plot:
        plot_allan(
            av,
            args.plot,
            coefficients=coef,
            force=args.force,
            title=f"Allan deviation of {s.source}",
        )
    if args.json:
        out = {
            "source": s.source,
            "fs_hz": s.fs,
            "samples": int(s.values.size),
            "allan": av.to_dict(),
            "coefficients": coef.to_dict(),
        }
        if wv is not None:
            out["wavelet_variance"] = wv.to_dict()
        if args.plot:
            out["plot"] = args.plot
        print_json(out)
        return 0
    print(
        f"{s.source}: {s.values.size} samples at {s.fs:g} Hz, rad/s "
        f"(overlapping Allan deviation, {args.convention}, "
        f"{100 * (1 - av.alpha):.1f}% chi-square interval)"
    )
    print(f"{'tau_s':>10} {'adev_rad_s':>12} {'ci_low':>12} {'ci_high':>12} {'edf':>10}  noise")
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
        print(f"  {name} {t.description:<20} {est} {t.units}  {region}".rstrip())
    if wv is not None:
        print(f"\nHaar wavelet variance ({'robust' if wv.robust else 'classical'}), (rad/s)^2:")
        print(f"{'scale_s':>10} {'wv':>12} {'ci_low':>12} {'ci_high':>12}")
        for i in range(wv.levels.size):
            print(
                f"{wv.scales[i]:>10.4g} {wv.variance[i]:>12.5g} {wv.ci_low[i]:>12.5g} "
                f"{wv.ci_high[i]:>12.5g}"
            )
    if args.plot:
        print(f"\nplot written to {args.plot}")
    return 0

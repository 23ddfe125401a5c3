"""``driftkf correct LOG... -o OUTDIR``: correct the gyro channels of MAVLink logs.

One log: OUTDIR is its output folder. Several logs (or ``--scheduler``):
one sub-folder of OUTDIR per log plus the fleet summary ``fleet.csv`` /
``fleet.json`` (see :mod:`driftkf.fleet`); complete sub-folders are skipped
unless ``--force``.

Exit codes: 0 when every log was corrected (or skipped as complete); 1 when
some logs failed and others were corrected (each failure is reported on
stderr); 2 when no log could be corrected, or on bad arguments.
"""

from __future__ import annotations

import os
import sys

from .._errors import InputError
from .._output import check_output, refuse_input_overlap
from ..correction import (
    FIT_METHODS,
    REFERENCES,
    SOURCES,
    correct_log,
    load_models,
    write_correction,
)
from ..fleet import FleetInterrupted, run_fleet

NAME = "correct"
HELP = (
    "correct the gyro channels of DataFlash/tlog/ULog logs: drift estimate, its std and "
    "corrected gyro per sample, a corrected copy of the log, summary.json and plots"
)


def add_arguments(parser):
    parser.add_argument(
        "logs",
        nargs="+",
        metavar="LOG",
        help="DataFlash .bin/.log, telemetry .tlog or PX4 .ulg (several: run in parallel, "
        "one sub-folder of OUTDIR each)",
    )
    src = parser.add_mutually_exclusive_group()
    src.add_argument(
        "--model",
        metavar="FILE",
        help="drift models (driftkf fit LOG -o FILE; or one driftkf-model for every channel)",
    )
    src.add_argument(
        "--fit",
        choices=FIT_METHODS,
        default="gm",
        help="fit the models on the log itself with this model (default gm: white "
        "noise + Gauss-Markov; noise: GMWM-selected sum; offset: constant "
        "bias + white noise)",
    )
    parser.add_argument(
        "--source",
        choices=SOURCES,
        default="auto",
        help="where --fit takes the parameters from: auto (default: still "
        "segments when long enough for the model, else in flight), still, "
        "segment (--segment), inflight (likelihood of the attitude-mode "
        "filter against ATT/AHR2/ATTITUDE)",
    )
    parser.add_argument(
        "--segment",
        metavar="T0:T1",
        help="fit on this still interval (seconds since the log's start)",
    )
    parser.add_argument(
        "--average",
        type=int,
        default=1,
        metavar="N",
        help="with --fit: block-average N samples (model step N log steps)",
    )
    parser.add_argument(
        "--reference",
        choices=REFERENCES,
        default="auto",
        help="attitude reference: auto (default) picks the mode, none = still "
        "segments only, or a message (ATT, AHR2, ATTITUDE)",
    )
    parser.add_argument(
        "--causal",
        action="store_true",
        help="filtered drift (each sample uses only the past, as on board) "
        "instead of the default RTS-smoothed drift (uses the whole log)",
    )
    parser.add_argument(
        "--temperature",
        choices=("off", "auto", "on"),
        default="off",
        help="thermal term c(T) of the drift from the logged IMU temperature: off (default, "
        "as before), auto (per channel where held-out evidence on the log keeps it; "
        "unusable temperature counts as missing), on (every channel; error without a "
        "usable temperature); summary.json says per channel (docs/temperature.md)",
    )
    parser.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="OUTDIR",
        help="output folder (refused if it exists, unless --force)",
    )
    parser.add_argument("--force", action="store_true", help="replace existing outputs")
    parser.add_argument(
        "--quiet",
        action="store_true",
        help="no progress bar and no report (errors are still printed)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="parallel processes for several logs (default: number of CPUs; "
        "1: one after the other in this process)",
    )
    parser.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run one task per log on a Dask cluster (tcp://host:8786); the "
        "workers must see the same paths (needs driftkf[fleet])",
    )
    parser.add_argument(
        "--retries",
        type=int,
        default=2,
        metavar="K",
        help="with --scheduler: resubmit a task that raised K times (default 2)",
    )
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    parser.add_argument(
        "--no-validate",
        action="store_true",
        help="skip the out-of-sample validation (horizons 10 and 30 s against "
        "raw, offset, ekf) that gives summary.json its headline metrics",
    )


def _fmt(x):
    return "-" if x is None else f"{x:+.3e}"


def _report(result, outdir, written):
    print(f"{result.input}: {result.mode} mode ({result.mode_reason})")
    src = result.source or {}
    if src.get("source"):
        print(f"  models: {src['source']} ({src.get('reason', '')})")
    for imu, axes in result.observability.items():
        print(f"  {imu}: " + "; ".join(f"{ax}: {why}" for ax, why in axes.items()))
    if result.sentence:
        print(f"  {result.sentence}")
    if result.validation is None:
        print(f"  out-of-sample validation: none ({result.validation_reason})")
    else:
        for c in result.validation["comparisons"]:
            if c["best_baseline"]:
                imu = f"{c['imu']} " if c["imu"] else ""
                print(
                    f"  validation {imu}{c['horizon_s']:g} s ({c['metric']}): "
                    f"{c['method']} vs best baseline {c['baseline']}: {c['verdict']}"
                )
    still = result.metrics.get("still", {})
    if still:
        print("  in sample: residual mean on still segments (rad/s), raw -> corrected:")
        for name, m in still.items():
            print(f"    {name:<16} {_fmt(m['raw_mean'])} -> {_fmt(m['corrected_mean'])}")
    between = result.metrics.get("between_imus", {})
    for name, m in between.items():
        print(
            f"  in sample: between IMUs {name} (< {m['cutoff_hz']} Hz) RMS: "
            f"{m['raw_rms']:.3e} -> {m['corrected_rms']:.3e} rad/s"
        )
    for name, th in sorted((c.name, c.thermal) for c in result.channels if c.thermal):
        if th["used"]:
            print(
                f"  thermal {name}: order {th['order']} over {th['t_min_degC']:.1f}.."
                f"{th['t_max_degC']:.1f} degC ({th['reason']})"
            )
        else:
            print(f"  thermal {name}: not used ({th['reason']})")
    for w in result.warnings:
        print(f"  warning: {w}")
    print(f"  wrote {outdir}/: {', '.join(sorted(written.values()))}, summary.json")


def run(args):
    if args.workers is not None and args.workers < 1:
        raise InputError("--workers must be at least 1")
    if args.average < 1:
        raise InputError("--average must be at least 1")
    if args.retries < 0:
        raise InputError("--retries must be at least 0")
    single = len(args.logs) == 1 and args.scheduler is None
    inputs = [*args.logs, args.model]
    # Before any computation: one log's OUTDIR is replaced as a whole (check it all);
    # several logs get sub-folders of OUTDIR, which must hold no input either.
    if single:
        check_output(args.output, inputs=inputs, force=args.force, folder=True)
    else:
        refuse_input_overlap(args.output, inputs)
        if os.path.lexists(args.output) and not os.path.isdir(args.output):
            raise InputError(f"{args.output} is a file; several logs need an output folder")
    models = load_models(args.model) if args.model else None
    if models is not None and (args.segment is not None or args.source != "auto"):
        raise InputError(
            "--source/--segment choose where --fit takes its parameters from; "
            "they do not go with --model"
        )
    kwargs = {
        "models": models,
        "fit": None if models is not None else args.fit,
        "average": args.average,
        "reference": args.reference,
        "causal": args.causal,
        "source": args.source,
        "segment": args.segment,
        "validate": not args.no_validate,
    }
    if args.temperature != "off":  # off: the call (and the fleet's options) as before
        kwargs["temperature"] = args.temperature
    if single:
        result = correct_log(args.logs[0], progress=not args.quiet, **kwargs)
        written = write_correction(result, args.output, force=args.force, plots=not args.no_plots)
        if not args.quiet:
            _report(result, args.output, written)
        return 0
    try:
        report = run_fleet(
            args.logs,
            args.output,
            workers=args.workers,
            scheduler=args.scheduler,
            retries=args.retries,
            force=args.force,
            plots=not args.no_plots,
            progress=not args.quiet,
            **kwargs,
        )
    except FleetInterrupted as stop:  # Ctrl-C, SIGTERM: the summary of what finished is written
        print(f"driftkf correct: {stop}", file=sys.stderr)
        # the shell's code of a command ended by the signal: 128 + its number
        return 143 if stop.report.interrupted_by == "SIGTERM" else 130
    for o in report.outcomes:
        if o["status"] == "failed":
            print(f"driftkf correct: error: {o['input']}: {o['reason']}", file=sys.stderr)
        elif not args.quiet:
            what = f"{o['mode']} mode" if o["status"] == "ok" else "skipped (complete)"
            print(f"{o['input']}: {what} -> {o['outdir']}/")
    counts = report.counts()
    if not args.quiet:
        print(
            f"{counts['ok']} corrected, {counts['skipped']} skipped, {counts['failed']} "
            f"failed of {len(report.outcomes)} logs ({report.backend}, "
            f"{report.seconds:.1f} s); summary in {os.path.join(args.output, 'fleet.csv')}"
        )
    if counts["failed"] == 0:
        return 0
    return 1 if counts["failed"] < len(report.outcomes) else 2

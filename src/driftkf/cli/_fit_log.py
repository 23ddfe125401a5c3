"""``driftkf fit LOG ...``: the log-input branch of ``driftkf fit`` (models by gyro channel).

``cli/_fit.py`` parses the arguments; when INPUT is a MAVLink log (recognised
by content, whatever its extension) it calls :func:`run_log_fit`, which
fits one model per gyro channel on the still segments and writes a
``driftkf-models`` file (see :func:`driftkf.fit_log`).
"""

from __future__ import annotations

import os

from .._errors import InputError, LogError
from ..correction import FIT_METHODS, fit_log
from ..logio import detect_format
from ..pooling import fit_pooled
from ._fit_thermal import add_thermal_arguments, run_thermal_fit

__all__ = ["is_log_file", "add_log_arguments", "run_log_fit", "run_pool_fit"]

LOG_EXTENSIONS = (".bin", ".log", ".tlog")


def is_log_file(path):
    """True when ``path`` is a DataFlash or tlog file (by content; extension as a hint)."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        return os.path.splitext(path)[1].lower() in LOG_EXTENSIONS
    if os.path.splitext(path)[1].lower() in (".npy", ".npz", ".csv", ".txt"):
        return False
    try:
        detect_format(path)
    except LogError:
        return os.path.splitext(path)[1].lower() in LOG_EXTENSIONS
    return True


def add_log_arguments(parser):
    """Options that only apply to a log INPUT."""
    parser.add_argument(
        "--channel",
        action="append",
        metavar="NAME",
        help="log input: gyro channel or sensor to fit, named as 'driftkf "
        "inspect LOG' lists them (IMU[0].GyrX / IMU[0] on logs with an "
        "instance field, IMU.GyrX / IMU2 on old ones); repeatable; "
        "default all",
    )
    parser.add_argument(
        "--segment",
        default="auto",
        metavar="auto|T0:T1",
        help="log input: still interval in seconds (default auto: the longest "
        "detected still segment)",
    )
    parser.add_argument("more_logs", nargs="*", metavar="LOG", help="more logs (with --pool)")
    parser.add_argument(
        "--pool",
        action="store_true",
        help="fleet model: pool the still segments of every LOG given and fit "
        "one white noise + Gauss-Markov model per channel group (GMWM on "
        "the pooled wavelet variance; see docs/fleet.md)",
    )
    add_thermal_arguments(parser)
    parser.add_argument(
        "--group",
        choices=("channel", "axis"),
        default="channel",
        help="with --pool: one model per channel name (IMU[0].GyrX, default) "
        "or per axis over every IMU instance",
    )


def run_log_fit(args):
    """Fit models by channel from the log ``args.input``; write ``args.output``."""
    method = getattr(args, "method", None) or "auto"
    if method == "thermal":
        return run_thermal_fit(args)
    if method not in FIT_METHODS:
        raise InputError(
            f"method {method!r} is not available for log input; use one of {', '.join(FIT_METHODS)}"
        )
    output = getattr(args, "output", None)
    if not output:
        raise InputError("give the output model file with -o FILE")
    models = fit_log(
        args.input,
        method=method,
        channels=getattr(args, "channel", None),
        segment=getattr(args, "segment", "auto"),
        average=getattr(args, "average", 1) or 1,
    )
    models.save(output, force=getattr(args, "force", False))
    prov = models.provenance
    seg = prov["segments"][0]
    print(
        f"{args.input}: {len(models.models)} models fitted on {seg[0]:.2f}-{seg[1]:.2f} s "
        f"({prov['segment_choice']}), method {method}"
    )
    for name, m in models.models.items():
        line = f"  {name:<16} {m.kind:<14} step {m.dt_:g} s"
        sel = prov.get("selection", {}).get(name)
        if sel:
            line += f"  [{sel['reason']}]"
        print(line)
        for w in getattr(m, "warnings_", []):
            print(f"    WARNING: {w}")
    print(f"wrote {output}")
    return 0


def run_pool_fit(args):
    """``driftkf fit LOG... --pool``: one model per channel group from many logs."""
    logs = [args.input, *args.more_logs]
    if not args.pool:
        raise InputError(f"{len(logs)} inputs given: several logs need --pool (a fleet model)")
    if getattr(args, "method", None) not in (None, "gm", "auto"):
        raise InputError(
            f"--pool fits white noise + Gauss-Markov models by GMWM (--method gm); "
            f"{args.method!r} cannot be pooled across logs"
        )
    if getattr(args, "segment", "auto") not in (None, "auto"):
        raise InputError("--pool uses every detected still segment; --segment is for one log")
    models = fit_pooled(
        logs,
        group=args.group,
        average=getattr(args, "average", 1) or 1,
        channels=getattr(args, "channel", None),
    )
    models.save(args.output, force=getattr(args, "force", False))
    prov = models.provenance
    print(f"pooled the still segments of {len(logs)} logs by {args.group}:")
    for key, info in prov["pooled"].items():
        model = models.models[info["channels"][0]]
        params = "; ".join(
            f"{c} {', '.join(f'{k}={v:.3g}' for k, v in p.items())}"
            for c, p in zip(model.gmwm_["components"], model.gmwm_["params"], strict=True)
        )
        print(
            f"  {key:<16} {info['seconds']:8.1f} s from {info['logs']} logs, "
            f"{info['segments']} segments at {info['fs']:.4g} Hz: {params}"
        )
    if prov["logs_without_still"]:
        print(
            f"  no still segment in {len(prov['logs_without_still'])} logs: "
            + ", ".join(os.path.basename(p) for p in prov["logs_without_still"])
        )
    for e in prov["excluded"]:
        print(f"  excluded {e['log']} {e['channel']}: {e['reason']}")
    print(f"wrote {args.output}")
    return 0

"""``driftkf fit LOG ...``: the log-input branch of ``driftkf fit`` (models by gyro channel).

``cli/_fit.py`` parses the arguments; when INPUT is a MAVLink log (recognised
by content, whatever its extension) it calls :func:`run_log_fit`, which
fits one model per gyro channel on the still segments and writes a
``driftkf-models`` file (see :func:`driftkf.fit_log`).
"""

from __future__ import annotations

import os

__all__ = ["is_log_file", "add_log_arguments", "run_log_fit"]

LOG_EXTENSIONS = (".bin", ".log", ".tlog")


def is_log_file(path):
    """True when ``path`` is a DataFlash or tlog file (by content; extension as a hint)."""
    from ..logio import detect_format
    from .._errors import LogError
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
    parser.add_argument("--channel", action="append", metavar="NAME",
                        help="log input: gyro channel (IMU[0].GyrX) or sensor (IMU[0]) to fit; "
                             "repeatable; default all")
    parser.add_argument("--segment", default="auto", metavar="auto|T0:T1",
                        help="log input: still interval in seconds (default auto: the longest "
                             "detected still segment)")


def run_log_fit(args):
    """Fit models by channel from the log ``args.input``; write ``args.output``."""
    from ..correction import FIT_METHODS, fit_log
    from .._errors import InputError

    method = getattr(args, "method", None) or "auto"
    if method not in FIT_METHODS:
        raise InputError(f"method {method!r} is not available for log input; use one of "
                         f"{', '.join(FIT_METHODS)}")
    output = getattr(args, "output", None)
    if not output:
        raise InputError("give the output model file with -o FILE")
    models = fit_log(args.input, method=method, channels=getattr(args, "channel", None),
                     segment=getattr(args, "segment", "auto"),
                     average=getattr(args, "average", 1) or 1)
    models.save(output, force=getattr(args, "force", False))
    prov = models.provenance
    seg = prov["segments"][0]
    print(f"{args.input}: {len(models.models)} models fitted on {seg[0]:.2f}-{seg[1]:.2f} s "
          f"({prov['segment_choice']}), method {method}")
    for name, m in models.models.items():
        line = f"  {name:<16} {m.kind:<14} step {m.dt_:g} s"
        sel = prov.get("selection", {}).get(name)
        if sel:
            line += f"  [{sel['reason']}]"
        print(line)
    print(f"wrote {output}")
    return 0

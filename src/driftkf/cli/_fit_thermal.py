"""``driftkf fit LOG --method thermal``: one thermal gyro curve per IMU (docs/temperature.md)."""

from .._errors import InputError
from .._output import check_output
from ..correction._log_fit import parse_segment
from ..models._thermal import save_thermal
from ..thermal_log import fit_thermal_log

__all__ = ["add_thermal_arguments", "run_thermal_fit"]


def add_thermal_arguments(parser):
    g = parser.add_argument_group("thermal curve (log input, --method thermal)")
    g.add_argument(
        "--thermal-fit",
        choices=("select", "tempcal"),
        default="select",
        help="select: order 0-3 per axis by held-out evidence (default); tempcal: "
        "ArduPilot tempcal_IMU.py's fit (2 s average, order 3 about 35 degC)",
    )
    g.add_argument(
        "--thermal-samples",
        choices=("still", "all"),
        default="still",
        help="fit on the detected still segments (default) or on every sample (a "
        "bench warm-up log); --segment T0:T1 restricts to one interval",
    )


def _segments(args):
    seg = getattr(args, "segment", "auto")
    if seg in (None, "auto"):
        return getattr(args, "thermal_samples", "still")
    return [parse_segment(seg)]


def run_thermal_fit(args):
    """Fit and save ``{IMU: ThermalDrift}`` of the log ``args.input`` to ``args.output``."""
    output = getattr(args, "output", None)
    if not output:
        raise InputError("give the output model file with -o FILE")
    check_output(output, inputs=[args.input], force=getattr(args, "force", False))
    models, prov = fit_thermal_log(args.input, method=args.thermal_fit, segments=_segments(args))
    save_thermal(
        output, models, force=getattr(args, "force", False), source=prov, inputs=[args.input]
    )
    print(f"{args.input}: thermal curves ({args.thermal_fit}) on {prov['choice']}")
    for k, m in models.items():
        s = m.summary()
        line = (
            f"  {prov['imus'][str(k)]:<10} order {s['order']}  range {m.t_min_:.1f}.."
            f"{m.t_max_:.1f} degC"
        )
        if "heldout_rms_rad_s" in s:
            h = s["heldout_rms_rad_s"]
            line += (
                "  held-out rms offset "
                + "/".join(f"{v * 1e3:.2f}" for v in h["constant"])
                + " -> curve "
                + "/".join(f"{v * 1e3:.2f}" for v in h["chosen"])
                + " mrad/s"
            )
        if m.is_constant:
            line += "  [declined: no axis gains from a thermal term]"
        print(line)
    for name, why in prov["skipped"].items():
        print(f"  skipped {name}: {why}")
    for name, old in prov["tcal_undone"].items():
        print(
            f"  {name}: {old['parameters']} were enabled in the log: their correction was "
            f"added back before fitting (the curve replaces them)"
        )
    print(f"wrote {output}")
    return 0

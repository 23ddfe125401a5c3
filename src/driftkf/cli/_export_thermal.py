"""``driftkf export THERMAL.json --format ardupilot-tcal|px4-tc``: thermal curves as parameters."""

from .._output import atomic_write_text, check_output
from .._tcal_exports import TCAL_FORMATS, export_thermal
from ..models._thermal import load_thermal

__all__ = ["TCAL_FORMATS", "run_thermal_export"]


def run_thermal_export(args):
    """Write the INS_TCALn_* / TC_G* text of a thermal model file (``fit --method thermal``)."""
    if args.output:
        check_output(args.output, inputs=[args.model], force=args.force)
    text = export_thermal(load_thermal(args.model), args.format)
    if args.output:
        atomic_write_text(args.output, text, force=args.force, inputs=[args.model])
        print(f"wrote {args.output} ({args.format})")
    else:
        print(text, end="")
    return 0

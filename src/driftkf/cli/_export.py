"""``driftkf export``: a fitted noise model as Kalibr, ArduPilot EKF3 or PX4 EKF2 parameters."""

from .._output import atomic_write_text, check_output
from ..exports import DEFAULT_GM_SPLIT_S, EXPORT_FORMATS, export_model
from ..models import load_model
from ._export_thermal import TCAL_FORMATS, run_thermal_export

NAME = "export"
HELP = (
    "write a fitted noise model's gyro noise density and bias random walk in the "
    "conventions of Kalibr, ArduPilot EKF3 or PX4 EKF2"
)


def add_arguments(parser):
    parser.add_argument("model", metavar="MODEL.json", help="model saved by driftkf fit")
    parser.add_argument(
        "--format",
        required=True,
        choices=EXPORT_FORMATS + TCAL_FORMATS,
        help="kalibr (imu.yaml entries), ardupilot (.parm), px4 (param set), json",
    )
    parser.add_argument("-o", "--output", metavar="FILE", help="write here instead of stdout")
    parser.add_argument("--force", action="store_true", help="overwrite the output file")
    parser.add_argument(
        "--ekf-dt",
        type=float,
        metavar="S",
        help="autopilot EKF prediction step in s (default: ArduPilot 0.012, PX4 0.010)",
    )
    parser.add_argument(
        "--update-rate",
        type=float,
        metavar="HZ",
        help="IMU rate for Kalibr's update_rate (default: the fit data's rate)",
    )
    parser.add_argument(
        "--gm-split",
        type=float,
        default=DEFAULT_GM_SPLIT_S,
        metavar="S",
        help="Gauss-Markov terms with tau <= S count as white noise, longer "
        f"ones as random walk (default {DEFAULT_GM_SPLIT_S:g} s)",
    )
    parser.add_argument(
        "--allow-zero",
        action="store_true",
        help="write a zero bias noise (K = 0) instead of refusing it (an autopilot "
        "given it freezes its gyro bias estimate)",
    )


def run(args):
    if args.format in TCAL_FORMATS:
        return run_thermal_export(args)
    if args.output:
        check_output(args.output, inputs=[args.model], force=args.force)
    model = load_model(args.model)
    text = export_model(
        model,
        args.format,
        ekf_dt=args.ekf_dt,
        update_rate=args.update_rate,
        gm_split_s=args.gm_split,
        allow_zero=args.allow_zero,
    )
    if args.output:
        atomic_write_text(args.output, text, force=args.force, inputs=[args.model])
        print(f"wrote {args.output} ({args.format})")
    else:
        print(text, end="")
    return 0

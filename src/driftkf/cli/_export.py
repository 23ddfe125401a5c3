"""``driftkf export``: a fitted noise model as Kalibr, ArduPilot EKF3 or PX4 EKF2 parameters.

MODEL.json is one model (``driftkf fit SERIES``) or a ``driftkf-models`` file (``driftkf fit
LOG``, or ``driftkf fit IMU --method noise`` on a whole IMU): one channel with ``--channel``,
all of them combined with ``--combine worst|mean``, or all per channel as JSON.
"""

from .._errors import InputError
from .._output import atomic_write_text, check_output
from ..exports import (
    COMBINE,
    DEFAULT_GM_SPLIT_S,
    EXPORT_FORMATS,
    K_SOURCES,
    export_model,
    export_model_set,
)
from ..models._base import model_from_dict, read_json
from ..models._modelset import MODELSET_FORMAT, ModelSet
from ._export_thermal import TCAL_FORMATS, run_thermal_export

NAME = "export"
HELP = (
    "write a fitted noise model's gyro noise density and bias random walk in the "
    "conventions of Kalibr, ArduPilot EKF3 or PX4 EKF2"
)


def add_arguments(parser):
    parser.add_argument(
        "model",
        metavar="MODEL.json",
        help="model or driftkf-models file saved by driftkf fit (a series, a log, an IMU)",
    )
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
    parser.add_argument("--rostopic", default="/imu0", help="Kalibr rostopic (default /imu0)")
    g = parser.add_argument_group("driftkf-models files (several channels)")
    g.add_argument(
        "--channel",
        action="append",
        metavar="NAME",
        help="export this channel (repeatable; default all)",
    )
    g.add_argument(
        "--combine",
        choices=COMBINE,
        help="one parameter set per sensor from the channels: worst (largest N and K) or mean",
    )
    g.add_argument(
        "--densities",
        choices=K_SOURCES,
        default="auto",
        help="N and K from the Allan curve recorded by a whole-IMU fit, from the model, or "
        "auto (Allan where recorded; default)",
    )


def run(args):
    if args.format in TCAL_FORMATS:
        return run_thermal_export(args)
    if args.output:
        check_output(args.output, inputs=[args.model], force=args.force)
    opts = {
        "ekf_dt": args.ekf_dt,
        "update_rate": args.update_rate,
        "gm_split_s": args.gm_split,
        "allow_zero": args.allow_zero,
        "rostopic": args.rostopic,
    }
    d = read_json(args.model)
    if isinstance(d, dict) and d.get("format") == MODELSET_FORMAT:
        text = export_model_set(
            ModelSet.from_dict(d),
            args.format,
            channels=args.channel,
            combine=args.combine,
            k_source=args.densities,
            **opts,
        )
    else:
        if args.channel or args.combine:
            raise InputError(f"{args.model} holds one model: --channel/--combine need a model set")
        text = export_model(model_from_dict(d), args.format, **opts)
    if args.output:
        atomic_write_text(args.output, text, force=args.force, inputs=[args.model])
        print(f"wrote {args.output} ({args.format})")
    else:
        print(text, end="")
    return 0

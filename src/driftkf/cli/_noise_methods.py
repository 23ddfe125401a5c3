"""``driftkf fit --method gm | noise | gmwm``: the classical gyro noise models.

Registered into :data:`driftkf.cli._fit.METHODS` (and their options into
``MODEL_ARGUMENTS``) by ``cli/_fit.py``:

- ``gm``: white noise + one Gauss-Markov process + constant bias, by GMWM
  (the classical model of the autopilots' EKFs; the same model ``driftkf fit
  LOG --method gm`` fits per channel). The bare AR(1) is
  :class:`driftkf.GaussMarkov` in the API: fitted alone on raw 100 Hz gyro data
  it is usually refused, because white noise hides the correlation;
- ``gmwm``: a sum of the ``--components`` fitted by GMWM (``--robust`` for
  data with outliers);
- ``noise``: the sum chosen among the default candidates by the GMWM-BIC
  criterion, then fitted by GMWM.
"""

from __future__ import annotations

from ..models import NoiseSum

__all__ = ["NOISE_METHODS", "add_noise_arguments", "build_noise_method"]


def _common(args):
    return {"bias": getattr(args, "bias", "fit"), "average": getattr(args, "average", 1)}


def build_gm(args):
    return build_gmwm(args, components="wn+gm")


def build_gmwm(args, components=None):
    return NoiseSum(
        components=components or getattr(args, "components", "wn+rw+gm"),
        robust=getattr(args, "robust", False),
        eff=getattr(args, "eff", 0.6),
        levels=getattr(args, "wv_levels", None),
        min_scale_s=getattr(args, "wv_min_scale", None),
        **_common(args),
    )


def build_noise(args):
    return build_gmwm(args, components="auto")


#: --method name -> function(args) building an unfitted noise model.
NOISE_METHODS = {"gm": build_gm, "gmwm": build_gmwm, "noise": build_noise}


def build_noise_method(name, args):
    """The unfitted model of noise method ``name`` (``gm``, ``gmwm``, ``noise``)."""
    return NOISE_METHODS[name](args)


def add_noise_arguments(parser):
    g = parser.add_argument_group("noise models (--method gm, gmwm, noise)")
    g.add_argument(
        "--components",
        default="wn+rw+gm",
        help="GMWM sum, e.g. wn+rw+2*gm (terms: wn, rw, gm, ramp, qn; default wn+rw+gm)",
    )
    g.add_argument(
        "--robust",
        action="store_true",
        help="fit on the robust wavelet variance (data with outliers)",
    )
    g.add_argument(
        "--eff",
        type=float,
        default=0.6,
        help="efficiency of the robust wavelet variance (default 0.6)",
    )
    g.add_argument(
        "--wv-levels",
        type=int,
        metavar="J",
        help="Haar levels used by GMWM (default floor(log2 n) - 1)",
    )
    g.add_argument(
        "--wv-min-scale",
        type=float,
        metavar="S",
        help="fit only the wavelet scales of S seconds or more (default all; 0.5 "
        "leaves out a MEMS gyro's internal filter and quantisation)",
    )
    g.add_argument(
        "--bias",
        choices=("fit", "none"),
        default="fit",
        help="constant bias state at the fitted mean (default) or zero mean",
    )

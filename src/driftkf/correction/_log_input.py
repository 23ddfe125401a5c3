"""What log correction needs from a log, gathered from :func:`driftkf.logio.read_log`.

- the gyro sensors to correct (dead ones and batch-sampled ``ISBD`` bursts
  are left alone, with a warning saying so);
- the still segments (:func:`driftkf.logio.detect_still_segments`);
- the attitude references by message (``ATT``, ``AHR2``, ``ATTITUDE``, ULog
  ``vehicle_attitude``), in rad;
- the autopilot's own gyro-bias estimates by EKF core (``XKF1``/``NKF1``/
  ``EKF1`` GX/GY/GZ, rad/s; tlog ``AHRS.omegaI``, whose sign is opposite:
  DCM adds ``omegaI`` to the gyro, so the bias it estimates is ``-omegaI``; ULog
  ``estimator_sensor_bias.gyro_bias``, else ``estimator_states``/``estimator_status``
  ``states[10:13]``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from .._errors import LogError
from ..logio import detect_still_segments, read_log

__all__ = ["LogInput", "load_log_input", "union_segments", "imu_for_core"]

_ATT_COLUMNS = {
    "ATT": ("Roll", "Pitch", "Yaw"),
    "AHR2": ("Roll", "Pitch", "Yaw"),
    "ATTITUDE": ("roll", "pitch", "yaw"),
    "vehicle_attitude": ("roll", "pitch", "yaw"),
}
#: PX4 ULog topics carrying the estimator's gyro bias (rad/s), newest first, and their fields
_ULOG_BIAS = (
    ("estimator_sensor_bias", ("gyro_bias[0]", "gyro_bias[1]", "gyro_bias[2]")),
    ("estimator_states", ("states[10]", "states[11]", "states[12]")),
    ("estimator_status", ("states[10]", "states[11]", "states[12]")),
)


@dataclass
class LogInput:
    path: str
    format: str
    imus: list
    still_segments: list
    attitude: dict
    bias: dict
    warnings: list = field(default_factory=list)
    skipped_imus: dict = field(default_factory=dict)
    data: object = None

    @property
    def time_span(self) -> tuple[float, float]:
        t0 = min(c.t0 for imu in self.imus for c in imu.gyro)
        t1 = max(c.t1 for imu in self.imus for c in imu.gyro)
        return t0, t1


def _attitude_refs(refs):
    out = {}
    for name, cols in _ATT_COLUMNS.items():
        chans = [refs.get(f"{name}.{c}") for c in cols]
        if any(c is None or len(c) < 2 for c in chans):
            continue
        out[name] = {
            "t": chans[0].times,
            "roll": chans[0].values,
            "pitch": chans[1].values,
            "yaw": chans[2].values,
        }
    return out


_CORE = re.compile(r"^(XKF1|NKF1|EKF1)(?:\[(\d+)\])?\.GX$")


def _bias_refs(refs):
    out = {}
    for name in refs:
        m = _CORE.match(name)
        if m is None:
            continue
        prefix = name[:-3]
        core = int(m.group(2) or 0)
        chans = [refs.get(f"{prefix}.{c}") for c in ("GX", "GY", "GZ")]
        if any(c is None for c in chans) or core in out:
            continue
        out[core] = {
            "t": chans[0].times,
            "values": np.stack([c.values for c in chans], axis=1),
            "source": prefix,
        }
    for topic, fields in _ULOG_BIAS:
        chans = [refs.get(f"{topic}.{f}") for f in fields]
        if 0 not in out and all(c is not None for c in chans):
            out[0] = {
                "t": chans[0].times,
                "values": np.stack([c.values for c in chans], axis=1),
                "source": topic,
            }
    if 0 not in out and all(f"AHRS.omegaI{a}" in refs for a in "xyz"):
        chans = [refs[f"AHRS.omegaI{a}"] for a in "xyz"]
        out[0] = {
            "t": chans[0].times,
            "values": -np.stack([c.values for c in chans], axis=1),
            "source": "AHRS.omegaI (sign flipped: bias = -omegaI)",
        }
    return out


def union_segments(segments) -> list[tuple[float, float]]:
    """Sorted, non-overlapping union of intervals."""
    out: list = []
    for a, b in sorted((float(a), float(b)) for a, b in segments):
        if out and a <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return out


#: A sensor whose gyro stream has fewer samples than this fraction of the log's
#: longest one is not a sensor but a few records made by damage (garbage with a
#: valid-looking header decodes as a 1-5 sample IMU2/IMU3): skipped and reported.
#: Real sensors of one log have equal counts (the shared logs: within 0.3 %).
PHANTOM_FRACTION = 0.01

#: Seconds cut from both ends of each detected still segment: the detector's
#: sliding window can reach into the motion just before or after it, and one
#: sample of take-off or touch-down taken as "drift" spoils the estimate.
STILL_EDGE_GUARD = 1.0


def _still_segments(log):
    segs = union_segments(detect_still_segments(log))
    out = []
    for a, b in segs:
        a2, b2 = a + STILL_EDGE_GUARD, b - STILL_EDGE_GUARD
        if b2 > a2:
            out.append((a2, b2))
    return out


def load_log_input(path: str) -> LogInput:
    """Read ``path`` and gather what correction needs (see the module docstring).

    Raises
    ------
    LogError
        Nothing to correct: no gyro sensor with live samples.
    """
    log = read_log(path)
    warnings = list(log.warnings)
    imus, skipped = [], {}
    longest = max(
        (min(len(c) for c in imu.gyro) for imu in log.imus if not imu.name.startswith("ISBD")),
        default=0,
    )
    for imu in log.imus:
        n = min(len(c) for c in imu.gyro)
        if imu.name.startswith("ISBD"):
            skipped[imu.name] = (
                "batch-sampled bursts (ISBH/ISBD) are not corrected: they are "
                "short raw snapshots for vibration analysis"
            )
        elif n < 2:
            skipped[imu.name] = f"too short to correct: {n} sample"
        elif n < PHANTOM_FRACTION * longest:
            skipped[imu.name] = (
                f"too short to correct: {n} samples against {longest} of the "
                f"log's longest gyro stream (a few records that damage or "
                f"garbage made look like a sensor)"
            )
        elif imu.dead:
            skipped[imu.name] = "dead sensor (all gyro samples zero or constant)"
        else:
            imus.append(imu)
    for name, why in skipped.items():
        warnings.append(f"{name} not corrected: {why}")
    if not imus:
        raise LogError(f"{path}: no gyro sensor with usable samples to correct")
    return LogInput(
        path=log.path,
        format=log.format,
        imus=imus,
        still_segments=_still_segments(log),
        attitude=_attitude_refs(log.references),
        bias=_bias_refs(log.references),
        warnings=warnings,
        skipped_imus=skipped,
        data=log,
    )


def imu_for_core(imus: list[str], core: int) -> str | None:
    """The IMU an EKF core's bias refers to (core k uses IMU k by ArduPilot's default)."""
    for name in imus:
        if name.endswith(f"[{core}]"):
            return name
    if core == 0 and imus:
        return imus[0]
    if 0 < core < len(imus) and not any("[" in n for n in imus):
        return imus[core]
    return None

"""The corrected copy of a log: the correction's side of :mod:`driftkf.logio._corrected`.

:func:`round_to_stored` is the stage of :func:`driftkf.correct_log` between the estimate
and the metrics: the corrected gyro as the copy of the log stores it (the column's own
type: float32 for ``IMU.GyrX``, a scaled integer for older columns, the field's type in a
tlog or ULog), and each channel's drift set to ``raw - stored`` exactly, so the drift
reported is the one applied. :func:`write_corrected_log` writes that copy; the formats
themselves live in :mod:`driftkf.logio`.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from ..logio._corrected import CorrectedCopy, plan_corrected_copy, write_corrected_copy

__all__ = ["round_to_stored", "write_corrected_log"]


def _scale(log, c) -> float:
    """Channel values are logged value * scale; the log's columns hold logged units."""
    ch = log.data.channels.get(c.name) if log is not None else None
    return float(getattr(ch, "scale", 1.0) or 1.0)


def _corrected_channels(channels) -> list:
    """The channels the copy changes: observable ones read from a log column."""
    return [c for c in channels if c.observable and c.rows is not None]


def _columns(channels, log):
    """(column key, rows, corrected values in logged units) per corrected channel, one at a
    time (a generator: each channel's values are made when read)."""
    for c in _corrected_channels(channels):
        yield tuple(c.source), c.rows, c.corrected / _scale(log, c)


def _applied_drift(c, stored: np.ndarray, scale: float, unstored_is_logged: bool) -> np.ndarray:
    """raw - (value stored in the copy), for one channel."""
    stored = np.asarray(stored, dtype=np.float64) * scale
    if unstored_is_logged:  # tlog: a packet left as logged carries no correction
        ok = np.isfinite(stored)
        drift = np.zeros_like(c.raw)
        drift[ok] = c.raw[ok] - stored[ok]
        return drift
    # A non-finite logged value stays non-finite in the copy; its drift stays the estimate.
    with np.errstate(invalid="ignore"):  # inf - inf where the raw value is inf
        return np.where(np.isfinite(c.raw), c.raw - stored, c.drift)


def round_to_stored(path: str, channels: list, log) -> tuple[list, CorrectedCopy]:
    """The channels with the corrected gyro rounded as the log's copy stores it.

    Parameters
    ----------
    path : str
        The log.
    channels : list of ChannelCorrection
        The estimate.
    log : LogInput
        What the correction read from ``path``.

    Returns
    -------
    channels : list of ChannelCorrection
        New channels (the given ones are not changed): ``drift`` is ``raw - stored``.
        Unchanged when there is no copy (``copy.name`` is None: a tlog
        whose packets do not match the reader's).
    copy : CorrectedCopy
        What :func:`write_corrected_log` writes; ``copy.note`` says what it leaves out.
    """
    # channel by channel (binary DataFlash: ``stored`` is made as it is read, from the
    # generator's values), so one channel's corrected and stored values exist at a time
    copy, stored = plan_corrected_copy(path, log.data, _columns(channels, log))
    if copy.name is None:
        return list(channels), copy
    rounded = {}
    for c, s in zip(_corrected_channels(channels), stored, strict=True):
        drift = _applied_drift(c, s, _scale(log, c), copy.unstored_is_logged)
        rounded[id(c)] = dataclasses.replace(c, drift=drift)
    return [rounded.get(id(c), c) for c in channels], copy


def write_corrected_log(result, outdir: str | os.PathLike) -> str | None:
    """Write the corrected copy of ``result``'s log into ``outdir``; its file name or None."""
    if result.copy is None:
        return None
    return write_corrected_copy(
        result.copy, result.log.data, _columns(result.channels, result.log), outdir
    )

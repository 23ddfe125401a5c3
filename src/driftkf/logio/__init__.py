"""Flight log I/O: ArduPilot DataFlash (.bin/.log), MAVLink telemetry (.tlog) and PX4 ULog
(.ulg) gyro channels.

- :func:`read_log` -- a log -> :class:`LogData` (IMUs with gyro/accel/temperature channels,
  attitude and gyro-bias references, parameters, armed intervals, warnings);
  :func:`read_log_bytes` the same from a log's bytes in memory;
- :class:`Channel` -- one logged quantity with its times, values, units and timing flags;
- :func:`detect_still_segments` -- stationary intervals from gyro/accel variance and arming;
- :func:`rewrite_dataflash` -- a copy of a DataFlash log with some columns replaced in place;
- :func:`decode_dataflash` -- the fast DataFlash decoder behind it all;
- :func:`decode_dataflash_text` -- the same per-type arrays from a text DataFlash log (.log);
- :func:`write_dataflash` -- write IMU/ATT/PARM messages as a DataFlash ``.bin`` (simulated logs);
- :func:`decode_ulog` / :func:`rewrite_ulog` -- a ULog's topics as structured arrays (through
  pyulog), and a copy with some fields replaced.
"""

from ._channels import Channel, ImuChannels, resample, timing_flags
from ._dataflash import DataFlashLog, decode_dataflash, rewrite_dataflash
from ._dataflash_text import DataFlashTextLog, decode_dataflash_text
from ._reader import LogData, detect_format, read_log, read_log_bytes
from ._still import detect_still_segments
from ._ulog import ULogFile, decode_ulog, rewrite_ulog
from ._writer import write_dataflash

__all__ = [
    "read_log",
    "read_log_bytes",
    "LogData",
    "Channel",
    "ImuChannels",
    "resample",
    "timing_flags",
    "detect_still_segments",
    "rewrite_dataflash",
    "decode_dataflash",
    "DataFlashLog",
    "detect_format",
    "write_dataflash",
    "decode_dataflash_text",
    "DataFlashTextLog",
    "decode_ulog",
    "rewrite_ulog",
    "ULogFile",
]

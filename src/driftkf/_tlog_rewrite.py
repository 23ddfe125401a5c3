"""Corrected copy of a telemetry log (.tlog): placeholder until re-encoding lands."""

__all__ = ["rewrite_tlog_gyro"]


def rewrite_tlog_gyro(result, dst):
    return "tlog: no corrected copy written (re-encoding of MAVLink packets not available yet)"

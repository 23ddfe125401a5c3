"""MAVLink log I/O: ArduPilot DataFlash (.bin/.log) and telemetry (.tlog) gyro channels."""

__all__ = []

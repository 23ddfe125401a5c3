"""The little YAML driftkf writes by hand (Kalibr's imu.yaml): no YAML library is a dependency."""

__all__ = ["yaml_float", "yaml_string"]


def yaml_float(value: float) -> str:
    """A float as YAML 1.1 reads it back as a float: PyYAML reads ``1e-05`` as a string, so
    the mantissa carries a decimal point (``1.000000000e-05``), 10 significant digits."""
    return f"{float(value):.9e}"


def yaml_string(text: str) -> str:
    """A single-quoted YAML scalar (a quote inside is doubled)."""
    return "'" + str(text).replace("'", "''") + "'"

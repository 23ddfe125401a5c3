"""Still (stationary) segments of a log: placeholder filled in below."""
__all__ = ["detect_still_segments"]


def detect_still_segments(*args, **kwargs):
    raise NotImplementedError

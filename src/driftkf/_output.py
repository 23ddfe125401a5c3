"""Writing outputs atomically, and never over an existing one without ``force``."""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import tempfile

import numpy as np

from ._errors import OutputExistsError

__all__ = ["atomic_write_text", "atomic_write_bytes", "atomic_path", "atomic_dir", "json_ready"]


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _refuse_existing(path, force):
    if os.path.lexists(path) and not force:
        raise OutputExistsError(f"{path} exists; pass --force (force=True) to overwrite it")


@contextlib.contextmanager
def atomic_path(path, *, force=False):
    """Yield a temporary file name beside ``path``; rename it to ``path`` on success.

    On an exception the temporary file is removed and ``path`` is untouched.
    """
    path = os.fspath(path)
    _refuse_existing(path, force)
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-" + os.path.basename(path) + "-", dir=directory)
    os.close(fd)
    # mkstemp makes the file private (0600); an output gets the mode open() would give it.
    os.chmod(tmp, 0o666 & ~_umask())
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def atomic_write_bytes(path, data, *, force=False):
    with atomic_path(path, force=force) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)


def atomic_write_text(path, text, *, force=False):
    atomic_write_bytes(path, text.encode("utf-8"), force=force)


@contextlib.contextmanager
def atomic_dir(path, *, force=False):
    """Yield a temporary directory beside ``path``; it becomes ``path`` on success.

    An existing ``path`` is refused unless ``force``; with ``force`` it is
    replaced only once the new one is complete, so a reader never sees a
    half-written directory under the final name.
    """
    path = os.fspath(path).rstrip("/") or "/"
    _refuse_existing(path, force)
    parent = os.path.dirname(os.path.abspath(path))
    os.makedirs(parent, exist_ok=True)
    tmp = tempfile.mkdtemp(prefix=".tmp-" + os.path.basename(path) + "-", dir=parent)
    os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp's 0700, as os.mkdir would have made it
    try:
        yield tmp
        if os.path.lexists(path):
            old = tempfile.mkdtemp(prefix=".old-" + os.path.basename(path) + "-", dir=parent)
            os.rmdir(old)
            os.replace(path, old)
            os.replace(tmp, path)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            shutil.rmtree(tmp, ignore_errors=True)


def json_ready(obj):
    """Copy of ``obj`` that strict JSON takes: numpy values become Python ones, and a
    non-finite float (a metric with no sample) becomes ``None`` (null)."""
    if isinstance(obj, dict):
        return {str(k): json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_ready(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_ready(obj.tolist())
    if isinstance(obj, np.generic):
        return json_ready(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj

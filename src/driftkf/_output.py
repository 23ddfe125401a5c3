"""Writing outputs atomically, and never in a way that destroys data.

The rules every command and API writer follows (docs/user_guide.md, "Outputs"):

- an output is written under a temporary name beside it (``.tmp-<name>-XXXXXXXX``)
  and renamed when complete, so a reader never sees half of it;
- an existing output is refused unless ``force``;
- an output equal to an input, or an output folder containing an input, is
  refused even with ``force`` (paths compared after resolving symbolic links,
  ``..`` and relative paths; the same file under two names counts too);
- ``force`` replaces a *folder* only when driftkf wrote it: the folder carries
  driftkf's manifest :data:`MANIFEST_NAME` listing every file it holds with
  its size, and holds nothing else. A folder without the manifest, with a
  file or sub-folder the manifest does not list, or with a file whose size
  changed, is refused naming the reason. ``force`` never replaces a file by
  a folder or a folder by a file;
- an output whose parent path is a file is refused;
- :func:`check_output` makes every one of these checks without touching
  anything, so a command runs it before any computation;
- temporaries left by a killed run (``.tmp-<name>-*`` / ``.old-<name>-*``
  beside the output) are removed by the next write of the same output; a
  temporary that a running writer still holds (an advisory lock) is left alone.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import re
import shutil
import stat
import tempfile
from collections.abc import Iterable, Iterator
from typing import Any

import numpy as np

from ._errors import InputError, OutputExistsError, UnsafeOutputError
from ._version import __version__

try:  # advisory locks tell a live temporary from a dead run's (POSIX)
    import fcntl
except ImportError:  # pragma: no cover - Windows: an open file cannot be removed anyway
    fcntl = None  # type: ignore[assignment]

#: A file-system path argument.
StrPath = str | os.PathLike[str]

__all__ = [
    "atomic_write_text",
    "atomic_write_bytes",
    "atomic_path",
    "atomic_dir",
    "json_ready",
    "sha256_file",
    "check_output",
    "refuse_input_overlap",
    "remove_stale_temporaries",
    "MANIFEST_NAME",
    "MANIFEST_FORMAT",
]

#: driftkf's marker in every output folder it writes: the files it wrote and their sizes.
MANIFEST_NAME = ".driftkf-manifest.json"
MANIFEST_FORMAT = "driftkf-output"
MANIFEST_VERSION = 1

# tempfile's random suffix: 8 characters of [a-z0-9_]
_TEMP_RE = r"[a-z0-9_]{8}"


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


# ------------------------------------------------------------------------------- the checks


def _same(a, b):
    """True when the paths ``a`` and ``b`` name the same file (links, ``..``, hard links)."""
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def _inside(path, folder):
    """True when ``path`` resolves to something inside ``folder`` (resolved too)."""
    p, f = os.path.realpath(path), os.path.realpath(folder)
    return p != f and p.startswith(f.rstrip(os.sep) + os.sep)


def _check_parent(path):
    """The nearest existing ancestor of ``path`` must be a folder."""
    parent = os.path.dirname(os.path.abspath(path))
    while parent and not os.path.lexists(parent):
        up = os.path.dirname(parent)
        if up == parent:
            break
        parent = up
    if parent and not os.path.isdir(parent):
        raise InputError(f"cannot write {path}: {parent} is a file, not a folder")


def refuse_input_overlap(path: StrPath, inputs: Iterable[StrPath] = ()) -> None:
    """Refuse an output ``path`` that is one of ``inputs`` or a folder holding one.

    Also refuses an output whose parent path is a file. Touches nothing.

    Raises
    ------
    UnsafeOutputError
        ``path`` names an input (symbolic links, relative paths and hard
        links resolved), or an input lies inside ``path``.
    InputError
        ``path`` is empty, or an ancestor of it is a file.
    """
    path = os.fspath(path)
    if not path:
        raise InputError("the output path is empty")
    for inp in inputs:
        if inp is None:
            continue
        inp = os.fspath(inp)
        if _same(path, inp):
            raise UnsafeOutputError(
                f"output {path} is the input {inp}; refusing to overwrite "
                "an input (even with --force)"
            )
        if _inside(inp, path):
            raise UnsafeOutputError(
                f"output {path} contains the input {inp}; refusing to "
                "replace a folder holding an input (even with --force)"
            )
    _check_parent(path)


def _read_manifest(folder):
    """(files: {relative path: size}, folders: set) of the manifest in ``folder``.

    Returns the reason as a string when there is no manifest or it is damaged.
    """
    try:
        with open(os.path.join(folder, MANIFEST_NAME), encoding="utf-8") as fh:
            manifest = json.load(fh)
    except FileNotFoundError:
        return (
            f"has no driftkf manifest ({MANIFEST_NAME}), so driftkf did not write it "
            "(or an older driftkf did)"
        )
    except (OSError, ValueError, RecursionError):
        manifest = None
    damaged = f"has a damaged driftkf manifest ({MANIFEST_NAME})"
    if not isinstance(manifest, dict) or manifest.get("format") != MANIFEST_FORMAT:
        return damaged
    files, folders = manifest.get("files"), manifest.get("folders", [])
    if (
        not isinstance(files, dict)
        or not isinstance(folders, list)
        or not all(isinstance(f, str) for f in folders)
    ):
        return damaged
    return files, set(folders)


def _manifest_problem(folder):
    """Why ``folder`` is not a folder driftkf wrote and left unchanged; None when it is."""
    manifest = _read_manifest(folder)
    if isinstance(manifest, str):
        return manifest
    files, folders = manifest
    for root, dirs, names in os.walk(folder):
        for name in dirs + names:
            full = os.path.join(root, name)
            rel = os.path.relpath(full, folder).replace(os.sep, "/")
            if rel == MANIFEST_NAME:
                continue
            try:
                st = os.lstat(full)
            except OSError:  # gone meanwhile: nothing of it to lose
                continue
            if stat.S_ISLNK(st.st_mode):
                return f"holds the link {rel}, which driftkf did not write"
            if stat.S_ISDIR(st.st_mode):
                if rel not in folders:
                    return f"holds the folder {rel}, which driftkf did not write"
            elif rel not in files:
                return f"holds {rel}, which driftkf did not write"
            elif files[rel] != st.st_size:
                return (
                    f"holds {rel}, changed since driftkf wrote it ({st.st_size} bytes, "
                    f"{files[rel]} in the manifest)"
                )
    return None


def check_output(
    path: StrPath, *, inputs: Iterable[StrPath] = (), force: bool = False, folder: bool = False
) -> StrPath:
    """Check that writing the output ``path`` can destroy nothing; return ``path``.

    Makes every check of the module docstring without writing anything: run
    it before the work that produces the output.

    Parameters
    ----------
    path : str or path-like
        The output file, or folder with ``folder=True``.
    inputs : sequence of str or path-like
        The files the output is computed from (never overwritten).
    force : bool
        Replace an existing output (a folder only if driftkf wrote it).
    folder : bool
        The output is a folder.

    Returns
    -------
    str
        ``path`` as a string (a folder without its trailing separator).

    Raises
    ------
    OutputExistsError
        ``path`` exists and ``force`` is false.
    UnsafeOutputError
        (an OutputExistsError) ``path`` is or contains an input, or ``force``
        would replace a folder driftkf did not write, or change a file into a
        folder or a folder into a file.
    InputError
        ``path`` is empty or its parent is a file.
    """
    path = os.fspath(path)
    if folder:
        path = path.rstrip("/" + os.sep) or os.sep
    refuse_input_overlap(path, inputs)
    if not os.path.lexists(path):
        return path
    if not force:
        raise OutputExistsError(f"{path} exists; pass --force (force=True) to replace it")
    is_dir = os.path.isdir(path) and not os.path.islink(path)
    if folder:
        if not is_dir:
            raise UnsafeOutputError(
                f"{path} is not a folder; --force replaces only an output folder driftkf wrote"
            )
        problem = _manifest_problem(path)
        if problem:
            raise UnsafeOutputError(
                f"--force refused: {path} {problem}; remove it yourself if nothing in it is needed"
            )
    elif is_dir:
        raise UnsafeOutputError(f"{path} is a folder; --force does not replace a folder by a file")
    elif _special_file(path):
        # renaming a finished file over /dev/stdout (a link to a device) or a named pipe would
        # replace the device node or pipe itself, not write to it
        raise UnsafeOutputError(
            f"{path} is not a regular file (a device, pipe or socket); --force replaces only "
            "files and folders driftkf wrote"
        )
    return path


def _special_file(path):
    """``path`` (or what its symbolic link points to) exists and is not a file or folder."""
    try:
        mode = os.stat(path).st_mode
    except OSError:  # a dangling link: replacing it destroys nothing but the link
        return False
    return not (stat.S_ISREG(mode) or stat.S_ISDIR(mode))


# ------------------------------------------------------------------------ leftovers, locks


def _lock(fd):
    """Hold an advisory lock on ``fd`` while the temporary is being written."""
    if fcntl is not None:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)


def _abandoned(path):
    """True when no live writer holds the temporary ``path`` (its writer died)."""
    if fcntl is None:  # pragma: no cover
        return True
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return False  # a running writer holds it
    finally:
        os.close(fd)
    return True


def remove_stale_temporaries(path: StrPath) -> list[str]:
    """Remove what a killed writer of ``path`` left beside it; return the names removed.

    Only ``.tmp-<name>-XXXXXXXX`` and ``.old-<name>-XXXXXXXX`` (the names
    this module makes for ``path``) in the folder of ``path`` are touched,
    and only when no running writer holds them.
    """
    parent, name = os.path.split(os.path.abspath(os.fspath(path)))
    pattern = re.compile(r"^\.(tmp|old)-" + re.escape(name) + "-" + _TEMP_RE + "$")
    try:
        entries = os.listdir(parent)
    except OSError:
        return []
    removed = []
    for entry in sorted(entries):
        full = os.path.join(parent, entry)
        if not pattern.match(entry) or not _abandoned(full):
            continue
        if os.path.isdir(full) and not os.path.islink(full):
            shutil.rmtree(full, ignore_errors=True)
        else:
            with contextlib.suppress(OSError):
                os.unlink(full)
        removed.append(entry)
    return removed


# -------------------------------------------------------------------------------- writers


@contextlib.contextmanager
def atomic_path(
    path: StrPath, *, force: bool = False, inputs: Iterable[StrPath] = ()
) -> Iterator[str]:
    """Yield a temporary file name beside ``path``; rename it to ``path`` on success.

    The checks of :func:`check_output` come first. On an exception the
    temporary file is removed and ``path`` is untouched.
    """
    path = check_output(path, inputs=inputs, force=force)
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    remove_stale_temporaries(path)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-" + os.path.basename(path) + "-", dir=directory)
    try:
        _lock(fd)
        # mkstemp makes the file private (0600); an output gets the mode open() would give it.
        os.chmod(tmp, 0o666 & ~_umask())
        yield tmp
        check_output(path, inputs=inputs, force=force)  # nothing appeared meanwhile
        os.replace(tmp, path)
    finally:
        os.close(fd)
        if os.path.exists(tmp):
            os.unlink(tmp)


def atomic_write_bytes(
    path: StrPath, data: bytes, *, force: bool = False, inputs: Iterable[StrPath] = ()
) -> None:
    with atomic_path(path, force=force, inputs=inputs) as tmp, open(tmp, "wb") as fh:
        fh.write(data)


def atomic_write_text(
    path: StrPath, text: str, *, force: bool = False, inputs: Iterable[StrPath] = ()
) -> None:
    atomic_write_bytes(path, text.encode("utf-8"), force=force, inputs=inputs)


def _write_manifest(folder):
    """Write driftkf's manifest into ``folder``: every file (with its size) and sub-folder."""
    files, folders = {}, []
    for root, dirs, names in os.walk(folder):
        for d in dirs:
            folders.append(os.path.relpath(os.path.join(root, d), folder).replace(os.sep, "/"))
        for n in names:
            full = os.path.join(root, n)
            rel = os.path.relpath(full, folder).replace(os.sep, "/")
            if rel != MANIFEST_NAME and not os.path.islink(full):
                files[rel] = os.lstat(full).st_size
    # no time stamp: the same outputs give the same manifest bytes
    manifest = {
        "format": MANIFEST_FORMAT,
        "version": MANIFEST_VERSION,
        "written_by": f"driftkf {__version__}",
        "note": "driftkf --force replaces this folder only while it holds exactly these files",
        "files": dict(sorted(files.items())),
        "folders": sorted(folders),
    }
    with open(os.path.join(folder, MANIFEST_NAME), "w", encoding="utf-8") as fh:
        json.dump(manifest, fh, indent=1)
        fh.write("\n")


@contextlib.contextmanager
def atomic_dir(
    path: StrPath, *, force: bool = False, inputs: Iterable[StrPath] = ()
) -> Iterator[str]:
    """Yield a temporary directory beside ``path``; it becomes ``path`` on success.

    The checks of :func:`check_output` (``folder=True``) come first, and
    again just before an existing ``path`` is replaced. The finished folder
    gets driftkf's manifest :data:`MANIFEST_NAME`. With ``force`` an
    existing driftkf folder is replaced only once the new one is complete, so
    a reader never sees a half-written directory under the final name.
    """
    path = check_output(path, inputs=inputs, force=force, folder=True)
    parent = os.path.dirname(os.path.abspath(path))
    os.makedirs(parent, exist_ok=True)
    remove_stale_temporaries(path)
    tmp = tempfile.mkdtemp(prefix=".tmp-" + os.path.basename(path) + "-", dir=parent)
    fd = os.open(tmp, os.O_RDONLY)
    try:
        _lock(fd)
        os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp's 0700, as os.mkdir would have made it
        yield tmp
        _write_manifest(tmp)
        if os.path.lexists(path):
            check_output(path, inputs=inputs, force=force, folder=True)
            old = tempfile.mkdtemp(prefix=".old-" + os.path.basename(path) + "-", dir=parent)
            os.rmdir(old)
            os.replace(path, old)
            os.replace(tmp, path)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, path)
    finally:
        os.close(fd)
        if os.path.exists(tmp):
            shutil.rmtree(tmp, ignore_errors=True)


def json_ready(obj: Any) -> Any:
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


def sha256_file(path: StrPath, *, chunk: int = 1 << 20) -> str:
    """Hex SHA-256 of a file, read in chunks (bounded memory)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while True:
            block = fh.read(chunk)
            if not block:
                break
            h.update(block)
    return h.hexdigest()

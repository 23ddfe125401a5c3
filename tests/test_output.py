"""Atomic outputs: never half-written, never over an existing file without force."""

import os

import pytest

from driftkf import OutputExistsError
from driftkf._output import MANIFEST_NAME, atomic_dir, atomic_write_text


def test_refuses_existing_file_without_force(tmp_path):
    p = tmp_path / "a.txt"
    atomic_write_text(p, "one")
    with pytest.raises(OutputExistsError):
        atomic_write_text(p, "two")
    atomic_write_text(p, "two", force=True)
    assert p.read_text() == "two"


def test_failed_write_leaves_nothing(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(RuntimeError), atomic_dir(out) as tmp:
        (open(os.path.join(tmp, "x"), "w")).close()
        raise RuntimeError("boom")
    assert os.listdir(tmp_path) == []


def test_dir_replaced_only_when_complete(tmp_path):
    out = tmp_path / "out"
    with atomic_dir(out) as tmp:
        open(os.path.join(tmp, "old"), "w").close()
    with pytest.raises(OutputExistsError), atomic_dir(out):
        pass
    with atomic_dir(out, force=True) as tmp:
        open(os.path.join(tmp, "new"), "w").close()
    assert sorted(os.listdir(out)) == sorted([MANIFEST_NAME, "new"])
    assert sorted(os.listdir(tmp_path)) == ["out"]


def test_manifest_lists_what_was_written(tmp_path):
    import json

    out = tmp_path / "out"
    with atomic_dir(out) as tmp:
        os.mkdir(os.path.join(tmp, "sub"))
        with open(os.path.join(tmp, "sub", "a.txt"), "w") as fh:
            fh.write("abc")
        with open(os.path.join(tmp, "b.bin"), "wb") as fh:
            fh.write(b"\0" * 10)
    m = json.loads((out / MANIFEST_NAME).read_text())
    assert m["format"] == "driftkf-output"
    assert m["files"] == {"b.bin": 10, "sub/a.txt": 3} and m["folders"] == ["sub"]


def test_outputs_get_the_usual_modes_not_mkstemps_private_ones(tmp_path):
    old = os.umask(0o022)
    try:
        atomic_write_text(tmp_path / "a.txt", "x")
        with atomic_dir(tmp_path / "d") as tmp:
            open(os.path.join(tmp, "f"), "w").close()
    finally:
        os.umask(old)
    assert (os.stat(tmp_path / "a.txt").st_mode & 0o777) == 0o644
    assert (os.stat(tmp_path / "d").st_mode & 0o777) == 0o755

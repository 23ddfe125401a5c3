"""Shared fixtures: the real-data folder, and a CLI runner."""

import os
import pathlib

import pytest

REPO = pathlib.Path(__file__).resolve().parent.parent


def real_data_dir():
    """``$DRIFTKF_REAL_DATA`` or ``../shared/data`` beside the repository."""
    return pathlib.Path(os.environ.get("DRIFTKF_REAL_DATA", REPO.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def real_data():
    """Path of the real-data folder; skips the test with a reason when it is absent."""
    path = real_data_dir()
    if not path.is_dir():
        pytest.skip(f"real data not found at {path} (set DRIFTKF_REAL_DATA)")
    return path


@pytest.fixture
def run_cli(capsys):
    """Run ``driftkf ARGS...`` in-process; returns (exit code, stdout, stderr)."""
    from driftkf.cli import main

    def run(*args):
        try:
            code = main([str(a) for a in args])
        except SystemExit as exc:  # argparse usage errors
            code = exc.code
        out, err = capsys.readouterr()
        return code, out, err

    return run

"""Prove that a refactoring left ``driftkf correct``'s outputs unchanged.

Two steps, run by the same command before and after a change::

    python benchmarks/check_outputs_equal.py snapshot /tmp/before            # on the old commit
    python benchmarks/check_outputs_equal.py snapshot /tmp/after             # on the new one
    python benchmarks/check_outputs_equal.py compare /tmp/before /tmp/after

``snapshot`` runs ``driftkf correct`` (no plots) on ``logs/demo.bin`` and on every log of
``$DRIFTKF_REAL_DATA`` (default ``../shared/data``: ``logs/*`` and ``ulog/*.ulg``), once per
configuration (default smoothed, ``--causal``, ``--fit arima``), one sub-folder each.
``compare`` checks, log by log:

- every number in ``summary.json``, ``corrected.csv``, ``corrected.parquet`` and ``fleet.csv``
  equal to ``--rtol`` (default 1e-12) relative, or 1e-300 absolute for exact zeros;
- every non-numeric value of ``summary.json`` identical, except the input paths (the two runs
  may come from different checkouts: compared by file name) and the timings;
- the corrected copy of the log byte for byte (a stored float32 may flip in its last bit only
  if a value moved by more than the tolerance, so a difference is reported, not excused).

The exit code is 0 when everything is equal, 1 otherwise, with one line per difference.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = {"default": [], "causal": ["--causal"], "arima": ["--fit", "arima"]}
# values that differ between two runs of the same code: where it ran and how long it took
PATH_KEYS = {"input", "log"}
TIMING_KEYS = {"seconds", "elapsed_s", "wall_s"}
# the directories in front of a log's file name, and the hash that tells apart two logs of one
# name, depend on the checkout the run came from
_LOG_DIRS = re.compile(r"[^\s'\"]*/(?=[^/\s'\"]+\.(?:bin|BIN|log|tlog|ulg)\b)")
_NAME_HASH = re.compile(r"-[0-9a-f]{8}$")


def _portable(text: str) -> str:
    """``text`` without the directories of the log paths it names."""
    return _LOG_DIRS.sub("", text)


def _logs() -> list[Path]:
    data = Path(os.environ.get("DRIFTKF_REAL_DATA", ROOT.parent / "shared" / "data"))
    logs = [ROOT / "logs" / "demo.bin"]
    logs += sorted(p for p in (data / "logs").glob("*") if p.is_file())
    logs += sorted((data / "ulog").glob("*.ulg"))
    return logs


def snapshot(out: Path, configs: list[str]) -> None:
    """Run ``driftkf correct`` on every log, once per configuration."""
    logs = [str(p) for p in _logs()]
    for name in configs:
        cmd = [
            sys.executable,
            "-m",
            "driftkf",
            "correct",
            *logs,
            "-o",
            str(out / name),
            "--no-plots",
            "--quiet",
            "--force",
            *CONFIGS[name],
        ]
        # logs the method cannot correct exit non-zero with their reason; the others are written
        proc = subprocess.run(cmd, capture_output=True, text=True)
        (out / f"{name}.stderr").write_text(proc.stderr)
        print(f"{name}: exit {proc.returncode}, {len(list((out / name).glob('*/')))} folders")


def _close(a: float, b: float, rtol: float) -> bool:
    if math.isnan(a) and math.isnan(b):
        return True
    return a == b or abs(a - b) <= rtol * max(abs(a), abs(b))


def _compare_json(a, b, where: str, rtol: float, out: list[str]) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        if a.keys() != b.keys():
            out.append(f"{where}: keys differ: {sorted(set(a) ^ set(b))}")
        for key in a.keys() & b.keys():
            if key in TIMING_KEYS:
                continue
            if key in PATH_KEYS and isinstance(a[key], str) and isinstance(b[key], str):
                if Path(a[key]).name != Path(b[key]).name:
                    out.append(f"{where}/{key}: {a[key]!r} != {b[key]!r}")
                continue
            _compare_json(a[key], b[key], f"{where}/{key}", rtol, out)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append(f"{where}: length {len(a)} != {len(b)}")
        for i, (x, y) in enumerate(zip(a, b, strict=False)):  # a length mismatch is reported above
            _compare_json(x, y, f"{where}[{i}]", rtol, out)
    elif (
        isinstance(a, (int, float))
        and isinstance(b, (int, float))
        and not (isinstance(a, bool) or isinstance(b, bool))
    ):
        if not _close(float(a), float(b), rtol):
            out.append(f"{where}: {a!r} != {b!r}")
    elif isinstance(a, str) and isinstance(b, str):
        if _portable(a) != _portable(b):
            out.append(f"{where}: {a!r} != {b!r}")
    elif a != b:
        out.append(f"{where}: {a!r} != {b!r}")


def _compare_table(
    a: dict[str, np.ndarray], b: dict[str, np.ndarray], where: str, rtol: float, out: list[str]
) -> None:
    if list(a) != list(b):
        out.append(f"{where}: columns differ")
        return
    for col in a:
        x, y = a[col], b[col]
        if x.shape != y.shape:
            out.append(f"{where}:{col}: {x.shape} rows != {y.shape}")
        elif x.dtype.kind in "fiu" and y.dtype.kind in "fiu":
            x, y = x.astype(np.float64), y.astype(np.float64)
            same = (x == y) | (np.isnan(x) & np.isnan(y))
            same |= np.abs(x - y) <= rtol * np.maximum(np.abs(x), np.abs(y))
            if not same.all():
                i = int(np.flatnonzero(~same)[0])
                out.append(
                    f"{where}:{col}: {int((~same).sum())} values differ, first at row "
                    f"{i}: {x[i]!r} != {y[i]!r}"
                )
        elif x.dtype.kind in "US" and y.dtype.kind in "US":
            if [_NAME_HASH.sub("", _portable(v)) for v in x] != [
                _NAME_HASH.sub("", _portable(v)) for v in y
            ]:
                out.append(f"{where}:{col}: values differ")
        elif not np.array_equal(x, y):
            out.append(f"{where}:{col}: values differ")


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    cols = {}
    for j, name in enumerate(rows[0]):
        values = [r[j] for r in rows[1:]]
        try:
            cols[name] = np.array([float(v) if v else np.nan for v in values])
        except ValueError:
            cols[name] = np.array(values)
    return cols


def _read_parquet(path: Path) -> dict[str, np.ndarray]:
    table = pq.read_table(path)
    return {name: table.column(name).to_numpy(zero_copy_only=False) for name in table.column_names}


def compare_folder(a: Path, b: Path, rtol: float) -> list[str]:
    """Differences between two output folders of one log."""
    out: list[str] = []
    names_a = {p.name for p in a.iterdir()}
    names_b = {p.name for p in b.iterdir()}
    if names_a != names_b:
        out.append(f"{a.name}: files differ: {sorted(names_a ^ names_b)}")
    for name in sorted(names_a & names_b):
        pa, pb = a / name, b / name
        if name == "summary.json":
            _compare_json(json.loads(pa.read_text()), json.loads(pb.read_text()), a.name, rtol, out)
        elif name.endswith(".csv"):
            ta, tb = _read_csv(pa), _read_csv(pb)
            for key in TIMING_KEYS:
                ta.pop(key, None)
                tb.pop(key, None)
            _compare_table(ta, tb, f"{a.name}/{name}", rtol, out)
        elif name.endswith(".parquet"):
            _compare_table(_read_parquet(pa), _read_parquet(pb), f"{a.name}/{name}", rtol, out)
        elif name.startswith("corrected.") and pa.read_bytes() != pb.read_bytes():
            out.append(f"{a.name}/{name}: bytes differ")
    return out


def compare(before: Path, after: Path, rtol: float) -> int:
    """Compare every configuration and log folder; print the differences."""
    problems: list[str] = []
    checked = 0
    for config in sorted(p for p in before.iterdir() if p.is_dir()):
        other = after / config.name
        if not other.is_dir():
            problems.append(f"{config.name}: missing in {after}")
            continue
        theirs = {_NAME_HASH.sub("", p.name): p for p in other.iterdir() if p.is_dir()}
        for folder in sorted(p for p in config.iterdir() if p.is_dir()):
            match = theirs.get(_NAME_HASH.sub("", folder.name))
            if match is None:
                problems.append(f"{config.name}/{folder.name}: missing in {after}")
                continue
            problems += [f"{config.name}/{d}" for d in compare_folder(folder, match, rtol)]
            checked += 1
        for table in ("fleet.csv",):
            if (config / table).exists():
                ta, tb = _read_csv(config / table), _read_csv(other / table)
                for key in TIMING_KEYS | {"log"}:
                    ta.pop(key, None)
                    tb.pop(key, None)
                _compare_table(ta, tb, f"{config.name}/{table}", rtol, problems)
    for line in problems:
        print(line)
    print(
        f"{checked} output folders compared at rtol={rtol:g}: "
        f"{'equal' if not problems else f'{len(problems)} differences'}"
    )
    return 1 if problems else 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    snap = sub.add_parser("snapshot", help="run driftkf correct on every log")
    snap.add_argument("out", type=Path)
    snap.add_argument(
        "--config",
        action="append",
        choices=sorted(CONFIGS),
        help="configurations to run (default: all)",
    )
    comp = sub.add_parser("compare", help="compare two snapshots")
    comp.add_argument("before", type=Path)
    comp.add_argument("after", type=Path)
    comp.add_argument("--rtol", type=float, default=1e-12)
    args = parser.parse_args()
    if args.command == "snapshot":
        snapshot(args.out, args.config or list(CONFIGS))
        return 0
    return compare(args.before, args.after, args.rtol)


if __name__ == "__main__":
    sys.exit(main())

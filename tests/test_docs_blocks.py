"""Every code block of README.md and docs/*.md runs verbatim from the repository root.

The pages are found when the tests run, so a new page is covered without a change here.
The rule (docs/contributing.md): a block runs as written, with the shipped files, from the
repository root. A block that needs what a fresh clone lacks says so on its first line:

- ``# docs-test: needs ../shared/data`` -- runs where the real data is (the ``real_data``
  fixture's folder, reached as ``../shared/data`` from the root);
- ``# docs-test: slow (REASON)`` -- runs with ``DRIFTKF_DOCS_SLOW=1`` only (benchmarks);
- ``# docs-test: not run (REASON)`` -- never run here (the install itself, which CI runs; a
  Dask cluster; a synopsis with placeholders).

``sh``/``console``/``bash`` blocks run in ``bash -e`` (a ``console`` block's ``$ `` prompt is
stripped and its output lines are ignored), ``python`` blocks in one namespace per page, in
page order. The root is a scratch folder whose entries link to the repository's, so outputs
(``out/``, ``models.json``) never land in the checkout; ``driftkf`` and ``python`` run this
interpreter with this checkout's ``src`` first on the path.
"""

import functools
import os
import re
import subprocess
import sys

import pytest

from conftest import REPO, real_data_dir

PAGES = sorted([REPO / "README.md"] + list((REPO / "docs").glob("*.md")))
FENCE = re.compile(r"^```([A-Za-z0-9_+-]*)[^\n]*\n(.*?)^```[ \t]*$", re.S | re.M)
MARKER = re.compile(r"^\s*#\s*docs-test:\s*(needs ../shared/data|slow|not run)\b(.*)$")
SHELLS = {"sh", "bash", "shell", "console"}
RUNNABLE = SHELLS | {"python"}


def blocks(page):
    """(language, code, marker or None) of every fenced block of ``page``.

    README.md's first two ``sh`` blocks are the set-up commands that ``.ci/run`` reads line
    by line and runs on a fresh clone (the install, then the test suite itself): they carry
    no marker (a comment line would become CI's command) and count as ``not run`` here.
    """
    out = []
    setup_left = 2 if page.name == "README.md" else 0
    for m in FENCE.finditer(page.read_text(encoding="utf-8")):
        lang, code = m.group(1).lower(), m.group(2)
        first = code.lstrip("\n").split("\n", 1)[0]
        mark = MARKER.match(first)
        mark = mark.group(1) if mark else None
        if lang == "sh" and setup_left:
            setup_left -= 1
            mark = "not run"
        out.append((lang, code, mark))
    return out


def test_readme_setup_commands_are_what_ci_runs():
    """.ci/run takes the first line of each of README's first two sh blocks: each block must
    be exactly one command, the install + main job, then the test suite."""
    text = (REPO / "README.md").read_text(encoding="utf-8")
    setup = [m.group(2) for m in FENCE.finditer(text) if m.group(1) == "sh"][:2]
    assert len(setup) == 2
    lines = [code.strip("\n").split("\n") for code in setup]
    assert [len(x) for x in lines] == [1, 1], lines
    install, tests = lines[0][0], lines[1][0]
    assert "pip install -e ." in install and "driftkf correct logs/demo.bin" in install
    assert "pytest" in tests and not tests.lstrip().startswith("#")


def _console_commands(code):
    """The commands of a console transcript: lines after ``$ `` (and their ``\\`` lines)."""
    cmds, cont = [], False
    for line in code.splitlines():
        if line.startswith("$ ") or cont:
            cmd = line[2:] if line.startswith("$ ") and not cont else line
            cmds.append(cmd)
            cont = cmd.rstrip().endswith("\\")
        elif line.lstrip().startswith("#"):
            cmds.append(line)
    return "\n".join(cmds) + "\n"


@functools.lru_cache(maxsize=1)
def _tracked_top_level():
    """Top-level names git tracks in the checkout (every entry but the usual outputs when
    the checkout is not a git repository)."""
    try:
        names = subprocess.run(
            ["git", "-C", str(REPO), "ls-files"], capture_output=True, text=True, check=True
        ).stdout.split()
    except (OSError, subprocess.CalledProcessError):
        return {e.name for e in REPO.iterdir()} - {".git", ".venv", "out", "build", "dist"}
    return {n.split("/", 1)[0] for n in names}


@pytest.fixture
def root(tmp_path):
    """A scratch repository root: links to the checkout's entries, ``../shared/data``, and
    ``driftkf``/``python`` commands on PATH that run this checkout's code."""
    repo = tmp_path / "root" / "repo"
    repo.mkdir(parents=True)
    for entry in REPO.iterdir():
        # only what a fresh clone has: outputs of earlier runs (out/ from the README's first
        # command, .venv) would make a block's "-o out/" meet an existing folder
        if entry.name in _tracked_top_level():
            (repo / entry.name).symlink_to(entry)
    data = real_data_dir()
    if data.is_dir():
        (tmp_path / "root" / "shared").mkdir()
        (tmp_path / "root" / "shared" / "data").symlink_to(data.resolve())
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    for name, args in (("driftkf", "-m driftkf"), ("python", ""), ("python3", "")):
        shim = bin_dir / name
        shim.write_text(f'#!/bin/sh\nexec "{sys.executable}" {args} "$@"\n')
        shim.chmod(0o755)
    env = dict(
        os.environ,
        PATH=f"{bin_dir}{os.pathsep}{os.environ.get('PATH', '')}",
        PYTHONPATH=os.pathsep.join([str(REPO / "src"), os.environ.get("PYTHONPATH", "")]),
        MPLBACKEND="Agg",
    )
    return repo, env


def _skip_reason(mark):
    if mark == "not run":
        return "marked not run"
    if mark == "slow" and os.environ.get("DRIFTKF_DOCS_SLOW") != "1":
        return "slow: set DRIFTKF_DOCS_SLOW=1"
    if mark == "needs ../shared/data" and not real_data_dir().is_dir():
        return f"real data not found at {real_data_dir()}"
    return None


@pytest.mark.parametrize("page", PAGES, ids=[str(p.relative_to(REPO)) for p in PAGES])
def test_code_blocks_run_verbatim(page, root, monkeypatch):
    repo, env = root
    found = blocks(page)
    unknown = [
        lang
        for lang, _, _ in found
        if lang and lang not in RUNNABLE | {"text", "toml", "json", "yaml", "ini", "csv"}
    ]
    assert not unknown, f"{page.name}: a block language this test does not know: {unknown}"
    ran, skipped = 0, []
    namespace = {"__name__": f"docs_{page.stem}"}
    monkeypatch.chdir(repo)
    for i, (lang, code, mark) in enumerate(found):
        if lang not in RUNNABLE:
            continue
        reason = _skip_reason(mark)
        if reason:
            skipped.append(f"block {i + 1}: {reason}")
            continue
        if lang == "python":
            exec(compile(code, f"{page.name} block {i + 1}", "exec"), namespace)
        else:
            script = _console_commands(code) if lang == "console" else code
            proc = subprocess.run(
                ["bash", "-e", "-o", "pipefail", "-c", script],
                cwd=repo,
                env=env,
                capture_output=True,
                text=True,
                timeout=1800,
            )
            assert proc.returncode == 0, (
                f"{page.name} block {i + 1} failed "
                f"({proc.returncode}):\n{script}\n{proc.stderr[-2000:]}"
            )
        ran += 1
    if ran == 0 and skipped:
        pytest.skip("; ".join(skipped))


def test_marker_rule_is_documented():
    text = (REPO / "docs" / "contributing.md").read_text(encoding="utf-8")
    for mark in ("needs ../shared/data", "slow", "not run"):
        assert f"# docs-test: {mark}" in text


def test_every_marker_is_one_of_the_three():
    for page in PAGES:
        for line in page.read_text(encoding="utf-8").splitlines():
            if "docs-test:" in line and "`" not in line:
                assert MARKER.match(line), f"{page.name}: unknown marker {line!r}"

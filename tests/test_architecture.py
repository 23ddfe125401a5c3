"""The package's import structure, read from the source (AST), not by importing it.

- No import circle: the graph of module-level imports between the modules of ``driftkf``
  (a package counts as its ``__init__``) has no cycle. A circle makes the import order
  decide which names exist when a module runs, and hides which module depends on which.
- No function-local import of a driftkf module (it is how circles get hidden), and none of a
  third-party or standard module except the allow-list below: optional dependencies, which
  must stay importable-when-absent, and heavy libraries deferred so that ``import driftkf``
  and ``driftkf --help`` stay fast.
"""

from __future__ import annotations

import ast
import pathlib
import sys

import pytest

import driftkf

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: the tomli backport (a dependency there)
    import tomli as tomllib

PACKAGE = pathlib.Path(__file__).resolve().parents[1] / "src" / "driftkf"

#: Top-level names of modules that may be imported inside a function, and why.
DEFERRED_OK = {
    "dask": "optional (driftkf[fleet])",
    "distributed": "optional (driftkf[fleet])",
    "allantools": "optional (benchmarks and a cross-check)",
    "pyarrow": "imported where used so that a missing pyarrow is one error line "
    "(tests/test_parquet_outputs.py)",
    "statsmodels": "heavy: 0.7 s CPU more for every `import driftkf` if imported at the top",
    "matplotlib": "heavy: only the commands that draw load it",
    "pymavlink": "loaded by the tlog reader only",
}


def _module_name(path):
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _modules():
    return {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _targets(node, module, is_package, modules):
    """Full names of the modules an import statement loads."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    if node.level == 0:
        base = node.module or ""
    else:
        pkg = module.split(".") if is_package else module.split(".")[:-1]
        pkg = pkg[: len(pkg) - (node.level - 1)]
        base = ".".join(pkg + ([node.module] if node.module else []))
    out = []
    for alias in node.names:
        sub = f"{base}.{alias.name}"
        out.append(sub if sub in modules else base)
    return out


def _loaded(target, importer):
    """The modules whose code importing ``target`` from ``importer`` needs: the target itself
    (a name taken from a package, ``from . import x``, needs that package's ``__init__``) and
    the packages above it, whose ``__init__`` runs first -- except the importer's own
    packages, which are already being imported when it runs."""
    parts = target.split(".")
    own = {".".join(importer.split(".")[:k]) for k in range(1, importer.count(".") + 2)}
    above = {".".join(parts[:k]) for k in range(1, len(parts))}
    return sorted(((above - own) | {target}) - {importer})


def _module_level_statements(tree):
    """Statements run when the module is imported: the body and the bodies of top-level
    ``if`` / ``try`` blocks (``if TYPE_CHECKING``, optional-import fallbacks)."""
    stack = list(tree.body)
    while stack:
        node = stack.pop()
        yield node
        if isinstance(node, ast.If):
            stack.extend(node.body + node.orelse)
        elif isinstance(node, ast.Try):
            stack.extend(node.body + node.orelse + node.finalbody)
            for handler in node.handlers:
                stack.extend(handler.body)


def _scan():
    """(graph of module-level imports inside driftkf, list of function-local imports)."""
    modules = _modules()
    graph = {m: set() for m in modules}
    local = []
    for module, path in modules.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        is_package = path.name == "__init__.py"
        top = {id(n) for n in _module_level_statements(tree)}
        for node in ast.walk(tree):
            if not isinstance(node, (ast.Import, ast.ImportFrom)):
                continue
            targets = _targets(node, module, is_package, modules)
            if id(node) in top:
                graph[module].update(
                    dep for t in targets for dep in _loaded(t, module) if dep in modules
                )
            else:
                rel = path.relative_to(PACKAGE).as_posix()
                local.extend((rel, node.lineno, t) for t in targets)
    return graph, local


def _cycles(graph):
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on_stack, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    limit = sys.getrecursionlimit()
    sys.setrecursionlimit(max(limit, 10 * len(graph) + 100))
    try:
        for v in sorted(graph):
            if v not in index:
                visit(v)
    finally:
        sys.setrecursionlimit(limit)
    return out


def test_no_import_cycle():
    graph, _ = _scan()
    cycles = _cycles(graph)
    detail = [
        f"{c}: " + "; ".join(f"{m} -> {sorted(graph[m] & set(c))}" for m in c) for c in cycles
    ]
    assert not cycles, "import circles:\n" + "\n".join(detail)


def test_no_function_local_import():
    _, local = _scan()
    bad = [
        f"{path}:{line} imports {target}"
        for path, line, target in local
        if target.split(".")[0] not in DEFERRED_OK
    ]
    assert not bad, "function-local imports:\n" + "\n".join(bad)


def test_cycle_finder_finds_a_cycle():
    """The checks above can fail: a made-up graph with a circle through three modules."""
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _cycles(graph) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


@pytest.mark.parametrize(
    "source, module, expected",
    [
        ("from . import _output", "driftkf.fleet", ["driftkf._output"]),
        ("from ..models import _base", "driftkf.correction._x", ["driftkf.models._base"]),
        ("from .._errors import InputError", "driftkf.cli._fit", ["driftkf._errors"]),
    ],
)
def test_relative_imports_resolve(source, module, expected):
    node = ast.parse(source).body[0]
    assert _targets(node, module, False, _modules()) == expected


def test_importing_a_submodule_runs_its_packages():
    assert _loaded("driftkf.correction._log_fit", "driftkf.pooling") == [
        "driftkf.correction",
        "driftkf.correction._log_fit",
    ]
    assert _loaded("driftkf._errors", "driftkf.models._base") == ["driftkf._errors"]
    # `from . import __version__` in driftkf/_output.py needs driftkf/__init__.py: a circle
    assert _loaded("driftkf", "driftkf._output") == ["driftkf"]


def test_local_import_scan_sees_imports_in_functions():
    tree = ast.parse("import os\ndef f():\n    import json\n")
    top = {id(n) for n in _module_level_statements(tree)}
    kinds = [(n.names[0].name, id(n) in top) for n in ast.walk(tree) if isinstance(n, ast.Import)]
    assert sorted(kinds) == [("json", False), ("os", True)]


def test_figures_only_through_the_figure_helper():
    """Every figure is made by driftkf._figures (a Figure with its own Agg canvas): no module
    imports pyplot or switches the backend, which would change a user's matplotlib session."""
    offenders = []
    for path in sorted(PACKAGE.rglob("*.py")):
        text = path.read_text(encoding="utf-8")
        for node in ast.walk(ast.parse(text)):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [node.module or ""] + [f"{node.module}.{a.name}" for a in node.names]
            if any(n == "matplotlib.pyplot" for n in names):
                offenders.append(f"{path.relative_to(PACKAGE)}:{node.lineno} imports pyplot")
            if (
                isinstance(node, ast.Call)
                and isinstance(node.func, ast.Attribute)
                and node.func.attr == "use"
                and isinstance(node.func.value, ast.Name)
                and node.func.value.id in {"matplotlib", "mpl"}
            ):
                offenders.append(f"{path.relative_to(PACKAGE)}:{node.lineno} switches the backend")
    assert not offenders, "\n".join(offenders)


def test_version_is_read_without_importing_the_package():
    """pip builds in an environment without numpy: setuptools must find the version by parsing
    the file pyproject names (a literal assignment), not by importing ``driftkf``."""
    root = PACKAGE.parent.parent
    attr = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]["dynamic"]
    module, name = attr["version"]["attr"].rsplit(".", 1)
    path = root / "src" / (module.replace(".", "/") + ".py")
    literals = {
        t.id: node.value.value
        for node in ast.parse(path.read_text()).body
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Constant)
        for t in node.targets
        if isinstance(t, ast.Name)
    }
    assert literals.get(name) == driftkf.__version__

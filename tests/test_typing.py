"""The public API is annotated: every function and public method named in ``__all__`` of the
modules below has a type for each parameter and for its return, so that mypy (run by .ci/run
with the configuration in pyproject.toml) checks those signatures and their bodies.

The modules are those of issue 14's typing step; statespace, augment, kalman, correction and
fleet are annotated in their own changes and join the list when they are.
"""

import importlib
import inspect

import pytest

MODULES = [
    "driftkf._errors",
    "driftkf._output",
    "driftkf.allan",
    "driftkf.attitude",
    "driftkf.evaluation",
    "driftkf.exports",
    "driftkf.logio",
    "driftkf.models",
    "driftkf.pooling",
    "driftkf.report",
    "driftkf.scenarios",
    "driftkf.series",
    "driftkf.simulation",
    "driftkf.thermal_log",
]


def _own_functions(obj, package="driftkf"):
    """(name, function) of a public function, or of a class's own public methods, properties,
    class and static methods (and ``__init__``), defined in ``package``."""
    if inspect.isfunction(obj):
        return [(obj.__qualname__, obj)]
    if not inspect.isclass(obj):
        return []  # constants, tuples of names
    out = []
    for name, member in vars(obj).items():
        if name.startswith("_") and name != "__init__":
            continue
        func = member.fget if isinstance(member, property) else getattr(member, "__func__", member)
        if inspect.isfunction(func) and func.__module__.startswith(package):
            out.append((f"{obj.__qualname__}.{name}", func))
    return out


def _unannotated(func):
    """Names of the parameters of ``func`` without a type (``return`` when it has none)."""
    sig = inspect.signature(func)
    missing = [
        p.name
        for p in sig.parameters.values()
        if p.name not in ("self", "cls") and p.annotation is inspect.Parameter.empty
    ]
    if sig.return_annotation is inspect.Signature.empty:
        missing.append("return")
    return missing


def _public(module_name):
    module = importlib.import_module(module_name)
    seen, out = set(), []
    for name in module.__all__:
        for qualname, func in _own_functions(getattr(module, name)):
            if id(func) not in seen:  # a name re-exported twice is checked once
                seen.add(id(func))
                out.append((qualname, func))
    return out


@pytest.mark.parametrize("module_name", MODULES)
def test_public_api_is_annotated(module_name):
    functions = _public(module_name)
    if not functions:  # only exception types (driftkf._errors): nothing to annotate
        module = importlib.import_module(module_name)
        assert all(issubclass(getattr(module, n), Exception) for n in module.__all__)
    missing = {q: m for q, f in functions if (m := _unannotated(f))}
    assert not missing, f"{module_name}: parameters or returns without a type: {missing}"


def test_the_check_sees_a_missing_annotation():
    # the helpers find what they must: an unannotated parameter, a missing return type
    def half(x: float, y) -> float:
        return x / 2

    def whole(x: float):
        return x

    assert _unannotated(half) == ["y"]
    assert _unannotated(whole) == ["return"]


def test_the_check_sees_class_members():
    class Model:
        def __init__(self, order: int) -> None:
            self.order = order

        @property
        def size(self):
            return self.order

        @classmethod
        def build(cls, order: int) -> "Model":
            return cls(order)

        def _private(self, x):
            return x

    found = {
        q.rsplit(".", 1)[1]: _unannotated(f) for q, f in _own_functions(Model, Model.__module__)
    }
    assert found == {"__init__": [], "size": ["return"], "build": []}
    assert _own_functions(Model) == []  # not driftkf's

"""The Examples in the installed package's docstrings run and show what they say,
and every public function and class has one."""
import doctest
import importlib
import inspect
import pkgutil

import numpy as np
import pytest

import fantrack

# Every module of the package but the compiled kernel and the script entry point.
MODULES = sorted(m.name for m in pkgutil.iter_modules(fantrack.__path__)
                 if m.name not in ("_ncc", "__main__"))


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run(name, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)            # examples that write files leave nothing behind
    module = importlib.import_module(f"fantrack.{name}")
    result = doctest.testmod(module, extraglobs={"np": np}, report=True,
                             optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples failed"


def _public(module):
    for name in getattr(module, "__all__", ()):
        obj = getattr(module, name)
        if (inspect.isfunction(obj) or inspect.isclass(obj)) and obj.__module__ == module.__name__:
            yield name, obj


def test_every_public_function_and_class_has_an_example():
    missing, count = [], 0
    for name in (m for m in MODULES if not m.startswith("_")):   # private modules: no API
        module = importlib.import_module(f"fantrack.{name}")
        for item, obj in _public(module):
            count += 1
            if "Examples\n" not in inspect.getdoc(obj) or ">>>" not in inspect.getdoc(obj):
                missing.append(f"{name}.{item}")
    assert count > 60 and not missing, missing

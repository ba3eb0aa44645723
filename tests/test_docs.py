"""The Examples in the installed package's docstrings run and show what they say,
and every public function and class has one."""
import doctest
import importlib
import inspect
import pkgutil

import numpy as np
import pytest

import fantrack
from optional import needed
from test_installed import KERNEL_UNITS

# Every module of the package and its subpackages but the compiled kernel's
# units and the script entry point, named from ``fantrack.`` on ("tracking.tracker").
MODULES = sorted(m.name.removeprefix("fantrack.")
                 for m in pkgutil.walk_packages(fantrack.__path__, "fantrack.")
                 if m.name.rsplit(".", 1)[-1] not in KERNEL_UNITS + ("__main__",))


#: Modules whose examples use a library of the interop extra.
EXAMPLES_NEED = {"io.ecosystem": ("pynwb", "ndx_pose")}


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run(name, tmp_path, monkeypatch):
    for library in EXAMPLES_NEED.get(name, ()):
        needed(library)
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
    for name in (m for m in MODULES if not m.rsplit(".", 1)[-1].startswith("_")):  # private: no API
        module = importlib.import_module(f"fantrack.{name}")
        for item, obj in _public(module):
            count += 1
            doc = inspect.getdoc(obj) or ""
            if "Examples\n" not in doc or ">>>" not in doc:
                missing.append(f"{name}.{item}")
    assert count > 60 and not missing, missing

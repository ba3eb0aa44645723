"""Libraries some tests need beyond the `test` extra: the interoperability
checks' (the `interop` extra: sleap-io, movement, pynwb, ndx-pose, Dask).
Without them those tests are skipped, unless FANTRACK_INTEROP=1 (as CI sets
it, installing the extra): then a missing one fails the test."""
import importlib
import os

import pytest

#: Whether the interoperability libraries must be there.
REQUIRED = os.environ.get("FANTRACK_INTEROP") == "1"


def needed(module):
    """Import ``module`` for a test: skipped where it is missing, failed where
    it must be there (REQUIRED)."""
    if REQUIRED:
        return importlib.import_module(module)
    return pytest.importorskip(module, reason=f"{module} is in the interop extra: "
                                              f"pip install \".[test,interop]\"")

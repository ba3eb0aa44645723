"""Which instruction set the kernel's NCC cross sums use.

The sums of a template against a row of adjacent candidate windows are C, one
file per instruction set (``csrc/simd``: SSE2 everywhere on x86-64, AVX2,
AVX-512; a baseline elsewhere), chosen at import for the CPU. Each vector lane
holds one candidate and sums it in the one order the scalar code does, so
every path gives the same bits: the choice changes speed, never a result.
The video reader's stretch of limited-range luma follows the same choice
(AVX2 32 pixels at once, the baseline 16; the same integer arithmetic).

The environment variable ``FANTRACK_SIMD`` (a name from :func:`paths`) picks
one for a process; :func:`use_path` picks one from then on.
"""
import os
import warnings

from fantrack import _runtime

__all__ = ["path", "paths", "use_path", "describe"]

#: The environment variable read at import.
ENVIRONMENT = "FANTRACK_SIMD"


def path():
    """The path in use: 'avx2', 'avx512' or 'sse2' on x86-64, 'baseline' elsewhere.

    Examples
    --------
    >>> path() in paths()
    True
    """
    return _runtime.simd_path()


def paths():
    """The paths this CPU runs, in order of preference (the default first,
    the baseline last): a tuple of names.

    Examples
    --------
    >>> paths()[-1] in ("sse2", "baseline")
    True
    """
    return _runtime.simd_paths()


def use_path(name):
    """Use the named path (one of :func:`paths`) from now on, in every thread.

    Not to be called while a frame step runs in another thread. Returns the
    name of the path used before.

    Raises
    ------
    TypeError
        When ``name`` is not a string.
    ValueError
        When this CPU has no path of that name.

    Examples
    --------
    >>> before = use_path(paths()[-1])      # the baseline: slower, the same bits
    >>> path() == paths()[-1]
    True
    >>> _ = use_path(before)
    """
    if not isinstance(name, str):
        raise TypeError(f"use_path: name={name!r} must be a str, one of {', '.join(paths())}")
    return _runtime.use_simd_path(name)


def describe():
    """One line for ``fantrack --version``: the path in use and the others.

    Examples
    --------
    >>> describe().startswith("NCC cross sums: ")
    True
    """
    others = [p for p in paths() if p != path()]
    return f"NCC cross sums: {path()}" + (f" (also here: {', '.join(others)})" if others else "")


def _from_environment():
    name = os.environ.get(ENVIRONMENT, "").strip()
    if not name:
        return
    if name not in paths():
        # A wrong name must not stop the import: say so and keep the default.
        warnings.warn(f"{ENVIRONMENT}={name!r} is not a path this CPU runs (one of "
                      f"{', '.join(paths())}); using {path()}", RuntimeWarning, stacklevel=2)
        return
    use_path(name)


_from_environment()

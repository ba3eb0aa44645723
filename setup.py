"""Declares the compiled kernel; all other metadata lives in pyproject.toml.

The kernel reads arrays through typed memoryviews (the buffer protocol) and
uses no NumPy C API, so it builds without NumPy headers and works with any
NumPy the package supports.
"""
from Cython.Build import cythonize
from setuptools import Extension, setup

# -g0: no debug info, a wheel a third of the size. No contraction of a * b + c
# into one rounding: every path gives the same bits.
COMPILE = ["-O3", "-g0", "-fopenmp", "-ffp-contract=off"]


def kernel_unit(name, *c_sources):
    """One unit of the kernel: csrc/fantrack/<name>.pyx as fantrack.<name>."""
    return Extension(f"fantrack.{name}", sources=[f"csrc/fantrack/{name}.pyx", *c_sources],
                     include_dirs=["csrc"], extra_compile_args=COMPILE,
                     extra_link_args=["-fopenmp"])


extensions = [
    # Threads, the luma stretch, and the NCC cross sums: one C file per
    # instruction set (each sets its own target; no -march here, so the wheel
    # runs on any x86-64), chosen at import by csrc/simd/dispatch.c.
    kernel_unit("_runtime", "csrc/simd/dispatch.c", "csrc/simd/cross_base.c",
                "csrc/simd/cross_avx2.c", "csrc/simd/cross_avx512.c"),
    kernel_unit("_checks"),     # what every entry point checks before it releases the GIL
    kernel_unit("_ncc"),        # NCC and windows
    kernel_unit("_config"),     # a step's settings and scratch space
    kernel_unit("_search"),     # a point's fan and anchor searches
    kernel_unit("_peaks"),      # separate maxima of a wide search's NCC maps
    kernel_unit("_wide"),       # a wide search's coarse peaks refined, in one call
    kernel_unit("_step"),       # the frame step of many points
    kernel_unit("_lean"),       # a tracker's common frame in one call
    kernel_unit("_frames"),     # a run of common frames in one call
]

setup(ext_modules=cythonize(extensions, include_path=["csrc"],
                            compiler_directives={"language_level": "3"}))

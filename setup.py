"""Declares the compiled kernel; all other metadata lives in pyproject.toml.

The kernel reads arrays through typed memoryviews (the buffer protocol) and
uses no NumPy C API, so it builds without NumPy headers and works with any
NumPy the package supports.
"""
from Cython.Build import cythonize
from setuptools import Extension, setup

extensions = [
    Extension(
        "fantrack._ncc",
        # The cross sums: one C file per instruction set (each sets its own
        # target; no -march here, so the wheel runs on any x86-64), chosen at
        # import by csrc/simd/dispatch.c.
        sources=["csrc/_ncc.pyx", "csrc/simd/dispatch.c", "csrc/simd/cross_base.c",
                 "csrc/simd/cross_avx2.c", "csrc/simd/cross_avx512.c"],
        include_dirs=["csrc"],
        # -g0: no debug info, a wheel a third of the size. No contraction of
        # a * b + c into one rounding: every path gives the same bits.
        extra_compile_args=["-O3", "-g0", "-fopenmp", "-ffp-contract=off"],
        extra_link_args=["-fopenmp"],
    )
]

setup(ext_modules=cythonize(extensions, compiler_directives={"language_level": "3"}))

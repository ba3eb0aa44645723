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
        sources=["csrc/_ncc.pyx"],
        # -g0: no debug info, a wheel a third of the size.
        extra_compile_args=["-O3", "-g0", "-fopenmp"],
        extra_link_args=["-fopenmp"],
    )
]

setup(ext_modules=cythonize(extensions, compiler_directives={"language_level": "3"}))

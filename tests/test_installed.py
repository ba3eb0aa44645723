"""The suite must exercise the installed package, not the source tree."""
import pathlib

import fantrack


def test_imported_from_installed_package(repo_root):
    where = pathlib.Path(fantrack.__file__).resolve()
    assert repo_root / "src" not in where.parents, f"fantrack imported from the source tree: {where}"


#: The kernel's units, each a compiled extension module (csrc/fantrack/*.pyx).
KERNEL_UNITS = ("_runtime", "_checks", "_ncc", "_config", "_search", "_peaks", "_wide", "_step",
                "_lean", "_frames")


def test_compiled_kernel_is_extension_modules():
    import importlib
    for unit in KERNEL_UNITS:
        module = importlib.import_module(f"fantrack.{unit}")
        assert pathlib.Path(module.__file__).suffix in (".so", ".pyd"), module.__file__


def test_every_kernel_unit_is_built(repo_root):
    """setup.py builds every .pyx of csrc/fantrack, and nothing else is one."""
    sources = {p.stem for p in (repo_root / "csrc" / "fantrack").glob("*.pyx")}
    assert sources == set(KERNEL_UNITS)
